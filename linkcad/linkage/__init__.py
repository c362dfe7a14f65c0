"""Tracks and the 3D Hoberman linkage (paper 3-4), its motion and its mechanics.

- :mod:`~linkcad.graph.tracks`: tracks (p, n, L): expanding directions, coplanarity.
- :mod:`~linkcad.linkage.model`: :class:`Linkage`, its construction and ``linkage.json``
  (``linkcad.linkage/1``); :mod:`~linkcad.linkage.kernels`, its compiled twin.
- :mod:`~linkcad.linkage.motion`: the bars' rigid motion as the linkage folds.
- :mod:`~linkcad.linkage.mechanics`: the range real joints allow (paper Fig. 10);
  :mod:`~linkcad.linkage.mechanics_kernels`, its compiled twin.
- :mod:`~linkcad.linkage.nodes`: the units round each graph node, their gaps and arms.
- :mod:`~linkcad.linkage.layers`: joints and the layer stacking rule (paper Fig. 11);
  :mod:`~linkcad.linkage.cranks`: a bar's crank from its hub layer to its body layer;
  :mod:`~linkcad.linkage.hubs`: the hubs' 2D clearance and offset table.
- :mod:`~linkcad.linkage.design`: mesh + graph -> linkage, the design stage.
"""
