"""linkcad: deployable 3D scissor linkages from any shape, and the kit to build them.

The pipeline follows Zheng, Sun and Chen, "Deployable 3D Linkages with
Collision Avoidance" (SCA 2016): mesh + graph -> tracks -> linkage ->
repositioned (5.2) -> bent (5.3) -> parts -> kit. The stages are the
subpackages, lowest first: :mod:`~linkcad.surface`, :mod:`~linkcad.graph`,
:mod:`~linkcad.linkage`, :mod:`~linkcad.collision`, :mod:`~linkcad.optimize`,
:mod:`~linkcad.deform`, :mod:`~linkcad.kit`, then :mod:`~linkcad.report`,
:mod:`~linkcad.editor`, :mod:`~linkcad.bench` and :mod:`~linkcad.cli` on top;
:mod:`linkcad.files` and :mod:`linkcad.presets` sit below them all.

The API (:mod:`linkcad.api`): ``design``, ``folding_size``, ``reposition``,
``bend``, ``build_kit``, ``write_kit``, ``load_design``, ``shapes``.
"""

__version__ = "0.1.0"

from linkcad.api import (  # noqa: F401
    Design, bend, build_kit, design, folding_size, load_design, reposition, shapes, write_kit)
from linkcad.errors import LinkcadError, LinkcadWarning  # noqa: F401

__all__ = ["Design", "LinkcadError", "LinkcadWarning", "bend", "build_kit", "design",
           "folding_size", "load_design", "reposition", "shapes", "write_kit"]
