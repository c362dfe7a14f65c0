"""Continuous collision detection (paper 5.1): zero-thickness bars and thick parts.

- :mod:`~linkcad.collision.ccd`: the closed-form pair solve (numpy reference) and its
  tolerances; :mod:`~linkcad.collision.ccd_kernels`, its compiled twin.
- :mod:`~linkcad.collision.detector`: :class:`CollisionDetector`, the incremental search
  (``earliest_collision``); :mod:`~linkcad.collision.sweep_kernels`, its broad phase.
- :mod:`~linkcad.collision.broadphase`: alpha grids, swept boxes, box pairs.
- :mod:`~linkcad.collision.joint_ccd`: joints and bars with thickness on their layers.
- :mod:`~linkcad.collision.distance`: exact segment and point distances.
"""
