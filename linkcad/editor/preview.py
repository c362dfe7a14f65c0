"""What the editor shows of a graph: the linkage built from it and the suggestions."""

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Preview:
    """The linkage built from the editor's current graph.

    Attributes
    ----------
    linkage : linkcad.linkage.Linkage or None
        None when the graph cannot make one yet (``error`` says why).
    nodes : (k,) int
        Editor node index of each of the linkage's graph nodes.
    error : str or None
    notes : list of str
    alpha : float or None
        Earliest collision (None: none down to alpha_min).
    bars : (int, int) or None
        The colliding bars.
    kind : str or None
        What meets first, as ``design`` reports it: ``bars`` (zero-thickness
        bars) or, with hardware, ``joints``, ``joint-bar`` or ``bar-bar``.
    ratio : float or None
        Contraction ratio V(alpha*) / V(alpha_max).
    seconds : float
        Time from graph to evaluated linkage.
    """

    linkage: object = None
    nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    error: str | None = None
    notes: list = field(default_factory=list)
    alpha: float | None = None
    bars: tuple | None = None
    kind: str | None = None
    ratio: float | None = None
    seconds: float = 0.0


@dataclass
class Suggestion:
    """A set of edges that would connect a node, with the linkage it gives."""

    edges: list
    preview: Preview
