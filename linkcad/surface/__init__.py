"""The surface: mesh loading and repair, exact closest points, saliency, built-in shapes.

- :mod:`~linkcad.surface.mesh`: load, repair, centre and scale a mesh; project points on it.
- :mod:`~linkcad.surface.proximity`: exact closest points (the optimiser's surface checks).
- :mod:`~linkcad.surface.saliency`: mesh saliency (paper 5.2: salient nodes move less).
- :mod:`~linkcad.graph.shapes`: the built-in shapes with their graphs.
"""
