"""The linkage graph on the surface (paper 4): nodes, edges, track lengths.

- :mod:`~linkcad.graph.model`: :class:`LinkageGraph`, ``graph.json`` (``linkcad.graph/1``)
  and its validation.
- :mod:`~linkcad.graph.autograph`: the automatic graph for a mesh.
- :mod:`~linkcad.graph.symmetry`: mirror symmetry (node pairing, detection).
"""
