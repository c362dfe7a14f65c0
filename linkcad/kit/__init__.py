"""The fabrication kit: parts, solids, clearance proof, STEP/STL, BOM.

- :mod:`~linkcad.kit.parts`: the parts model (unique parts, placed instances, poses).
- :mod:`~linkcad.kit.solids`: B-rep solids (build123d) and clearance meshes.
- :mod:`~linkcad.kit.envelope`: conservative capsules and the range they claim.
- :mod:`~linkcad.kit.clearance`: the exact check of the solids (manifold3d).
- :mod:`~linkcad.kit.build`: :func:`build_kit`, the whole stage.
- :mod:`~linkcad.kit.export`: STEP/STL, assembly, plates and ``parts.json``
  (``linkcad.parts/1``: writer and reader).
- :mod:`~linkcad.kit.bom`: bill of materials, labels, assembly steps.
"""
