"""What the editor shows of a graph: the linkage built from it and the suggestions."""

import time
import warnings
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
    narrow : dict int -> float
        Editor nodes narrower than the hubs build: their narrowest angle, deg.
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
    narrow: dict = field(default_factory=dict)
    seconds: float = 0.0


@dataclass
class Suggestion:
    """A set of edges that would connect a node, with the linkage it gives."""

    edges: list
    preview: Preview


def build_preview(editor, nodes, edges, L):
    """Design and evaluate the linkage of a graph as ``design`` scores it (no state change).

    Parameters
    ----------
    editor : linkcad.editor.model.EditorModel
        Its mesh, hardware, valence limit, surface normals and track lengths.
    nodes : (n, 3) float, mm
    edges : (m, 2) int
    L : (n,) float, mm (NaN: the default length)

    Returns
    -------
    Preview
        With a note for every node narrower than the hubs build
        (:meth:`~linkcad.editor.model.EditorModel.narrow_nodes`).
    """
    from linkcad.editor.rules import used_nodes
    from linkcad.errors import LinkcadError
    from linkcad.graph.model import LinkageGraph
    from linkcad.linkage.design import design_linkage
    from linkcad.optimize.objective import scored

    t0 = time.perf_counter()
    out = Preview()
    used, sub_edges = used_nodes(len(nodes), edges)
    if len(used) < 2:
        out.error = "add at least one edge to see a linkage"
        return out
    if len(used) < len(nodes):
        lone = int(np.setdiff1d(np.arange(len(nodes)), used)[0])
        out.notes.append(f"{len(nodes) - len(used)} node(s) without edges are left out "
                         f"(node {lone})")
    g = LinkageGraph(nodes[used], sub_edges, editor.filled_lengths(nodes, edges, L)[used])
    if g.components().max() > 0:
        out.notes.append(f"the graph has {g.components().max() + 1} components; "
                         "each folds on its own")
    try:
        out.narrow = editor.narrow_nodes(nodes, edges)
        for k, ang in sorted(out.narrow.items()):
            out.notes.append(f"node {k}: units {ang:.1f} deg apart around its track, below the "
                             f"{editor.hub_limit:.0f} deg the hubs need (red): no kit")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            link, _ = design_linkage(editor.mesh, g, editor.hardware,
                                     max_valence=editor.max_valence, allow_components=True,
                                     source="graph", normals=editor.normals(g.nodes),
                                     suggest_size=False)
        # as 'design' scores it: with hardware the thick parts on their layers count
        alpha, bars, ratio = scored(link, editor.hardware)
    except LinkcadError as exc:
        out.error = str(exc)
        out.seconds = time.perf_counter() - t0
        return out
    out.linkage, out.nodes = link, used
    out.alpha, out.bars, out.ratio = alpha, bars, ratio
    out.kind = link.extra["collision"]["kind"]
    out.seconds = time.perf_counter() - t0
    return out
