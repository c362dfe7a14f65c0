"""linkcad: deployable 3D scissor linkages from any shape.

The pipeline follows Zheng, Sun and Chen, "Deployable 3D Linkages with
Collision Avoidance" (SCA 2016): mesh + graph -> tracks -> linkage.
Stage modules are pure (no CLI, no file I/O); :mod:`linkcad.files` reads and
writes the documented stage files and :mod:`linkcad.cli` composes them.
"""

__version__ = "0.1.0"

from .errors import LinkcadError, LinkcadWarning  # noqa: F401
