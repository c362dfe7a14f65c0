"""Choosing a graph by how its kit folds with the hardware (issue: graphs the hardware can build).

With hardware, a built-in shape keeps its own graph where that graph's kit
folds at the size (:func:`linkcad.optimize.objective.folded_at`), else takes
the shape's other graph that folds furthest
(:func:`linkcad.graph.shapes.builtin_alternatives`), else the automatic graph
(:data:`NODE_COUNTS` nodes, keeping the angle the hubs need at every node) that
folds furthest; a mesh gets that automatic graph. ``linkcad.api`` re-exports
these.
"""

import numpy as np

from linkcad.errors import LinkcadError


def graph_for(mesh, builtin, graph=None, nodes=None, max_valence=4, hw=None, fallback=True):
    """(graph, where it came from): ``graph`` (a LinkageGraph or a graph.json path), else
    an automatic graph of ``nodes`` nodes when asked for (on a built-in shape too), else
    the built-in shape's, else an automatic graph; with hardware ``hw``
    the automatic graph keeps the angles between edges at a node its hubs need
    (:func:`linkcad.linkage.hubs.hub_min_angle`).

    With hardware and ``fallback``, a built-in graph whose kit would not fold at the
    mesh's size gives way to the shape's other graph or the automatic graph that does
    (:func:`builtin_or_automatic`).
    """
    from linkcad.graph.autograph import propose_graph
    from linkcad.graph.model import LinkageGraph, read_graph
    from linkcad.linkage.hubs import hub_min_angle

    if isinstance(graph, LinkageGraph):
        return graph, "graph"
    if graph is not None:
        return read_graph(graph), str(graph)
    if builtin is not None and nodes is None:
        if hw is None or not fallback:
            return builtin, "built-in graph"
        return builtin_or_automatic(mesh, builtin, hw, max_valence)
    if hw is None or nodes is not None:
        return propose_graph(mesh, nodes=nodes, max_valence=max_valence,
                             min_angle=None if hw is None else hub_min_angle(hw)), \
            "automatic graph"
    return coarsest_needed(mesh, hw, max_valence)[0], "automatic graph"


def builtin_or_automatic(mesh, builtin, hw, max_valence=4):
    """(graph, source): the built-in graph when its kit folds at the mesh's size with
    ``hw``, else the shape's other graph that folds furthest (:func:`_best_alternative`),
    else the automatic graph that folds further (when one folds at all)."""
    from linkcad.linkage.design import design_linkage
    from linkcad.optimize.objective import FOLDS_BELOW, folded_at

    try:
        link, _ = design_linkage(mesh, builtin, None, max_valence=max_valence,
                                 source="built-in graph")
        own = folded_at(link, hw)
    except LinkcadError:
        own = None
    if own is not None and own < FOLDS_BELOW:
        return builtin, "built-in graph"
    from linkcad.errors import warn

    size = float(np.ptp(mesh.vertices, axis=0).max())
    why = "its joints block it" if own is None else f"to {own:.3f}"
    alt = _best_alternative(mesh, builtin, hw, max_valence, size)
    if alt is not None:
        ratio, label, graph = alt
        warn(f"the built-in graph's kit would not fold at {size:.0f} mm with {hw.name} "
             f"hardware ({why}); using {label} ({len(graph.nodes)} nodes), whose kit folds "
             f"to {ratio:.3f} (--graph or --fit-size keep the built-in one)")
        return graph, "built-in graph"
    auto, ratio = coarsest_needed(mesh, hw, max_valence)
    if ratio is None or (own is not None and ratio >= own):
        return builtin, "built-in graph"
    warn(f"the built-in graph's kit would not fold at {size:.0f} mm with {hw.name} hardware "
         f"({why}); using an automatic graph of {len(auto.nodes)} nodes that folds to "
         f"{ratio:.3f} (--graph or --fit-size keep the built-in one)")
    return auto, "automatic graph"


def _best_alternative(mesh, builtin, hw, max_valence, size):
    """(ratio, label, graph) of the built-in shape's other graph whose kit folds furthest
    (:func:`linkcad.graph.shapes.builtin_alternatives`), or None when none folds."""
    from linkcad.graph.shapes import builtin_alternatives
    from linkcad.linkage.design import design_linkage
    from linkcad.optimize.objective import FOLDS_BELOW, folded_at

    best = None
    for label, graph in builtin_alternatives(builtin.meta.get("shape"), size):
        try:
            link, graph = design_linkage(mesh, graph, None, max_valence=max_valence,
                                         source=label)
            r = folded_at(link, hw)
        except LinkcadError:
            continue
        if r is not None and r < FOLDS_BELOW and (best is None or r < best[0]):
            best = (r, label, graph)
    return best


#: Node counts an automatic graph tries with hardware, finest first.
NODE_COUNTS = (30, 24, 19, 15, 12, 10, 8)
#: How much less an automatic graph may fold than the one that folds furthest, to be finer.
FOLD_SLACK = 0.03


def _buildable(link, hw):
    """Whether the hubs of a linkage can be stacked and no unit is blocked by its joints
    at every angle (then a kit folds at some size)."""
    from linkcad.linkage.mechanics import fits
    from linkcad.linkage.nodes import hub_gaps, node_units
    from linkcad.linkage.stagger import staggered_min_angle

    gaps = np.degrees(hub_gaps(link, node_units(link)))
    return bool(gaps.min() >= staggered_min_angle(hw) and fits(link, hw))


def automatic_candidates(mesh, hw, max_valence=4, counts=NODE_COUNTS):
    """(graph, zero-thickness linkage) of each automatic graph of ``counts`` nodes
    (default :data:`NODE_COUNTS`) that can be made on the mesh, in that order, keeping
    the angle the hubs of ``hw`` need at every node."""
    from linkcad.graph.autograph import propose_graph
    from linkcad.linkage.design import design_linkage
    from linkcad.linkage.hubs import hub_min_angle

    angle = hub_min_angle(hw)
    for k in counts:
        try:
            g = propose_graph(mesh, nodes=k, max_valence=max_valence,
                              min_angle=angle)
            link, g = design_linkage(mesh, g, None, max_valence=max_valence,
                                     source="automatic graph")
        except LinkcadError:
            continue
        yield g, link


#: Coarser automatic graphs than the design's that ``build --optimize`` anneals beside it,
#: from a budget of this many seconds, for this share of it (then the chosen one the rest).
SCREEN_COARSER = 2
SCREEN_MIN_BUDGET = 120.0
SCREEN_SHARE = 0.35


def coarser_graphs(mesh, hw, graph, max_valence=4, n=SCREEN_COARSER):
    """Up to ``n`` automatic graphs of fewer nodes than ``graph`` (of :data:`NODE_COUNTS`)
    whose kits can be built at some size, finest first.

    The annealer, not the designed ratio, tells which of them folds furthest: at
    400 mm with M3, spot's 8-node graph designs to 0.831 and its 10-node one to
    0.771, but 45 s of annealing take them to 0.474 and 0.581 (seed 1; 0.415 and
    0.578 with seed 2): fewer units with longer arms leave the nodes more room.
    """
    counts = tuple(k for k in NODE_COUNTS if k < len(graph.nodes))
    out = []
    for g, link in automatic_candidates(mesh, hw, max_valence, counts):
        if len(g.nodes) < len(graph.nodes) and _buildable(link, hw):
            out.append(g)
            if len(out) == n:
                break
    return out


def coarsest_needed(mesh, hw, max_valence=4):
    """(graph, ratio): the automatic graph (of :data:`NODE_COUNTS` nodes) whose kit folds
    furthest at the mesh's size with ``hw`` (the finest within :data:`FOLD_SLACK` of it)
    and the ratio it folds to; when none folds, (the one closest to folding, None): see
    :func:`graph_choice`."""
    graph, ratio, _ = graph_choice(mesh, hw, max_valence)
    return graph, ratio


#: Up to this scale a graph's kit is near enough to folding for ``build``'s annealing to
#: make it fold (the octopus thickened 12 mm: its 19-node graph folds from 1.34x and
#: anneals to 0.835, its 24-node one from 2.09x and anneals to nothing; thickened 18 mm,
#: its 30-node graph from 1.35x anneals to 0.77).
RESCUE_SCALE = 1.4


def graph_choice(mesh, hw, max_valence=4):
    """(graph, ratio, scale) of the automatic graph a kit at the mesh's size gets.

    The graph whose kit folds furthest (the finest within :data:`FOLD_SLACK` of it),
    its ratio and scale 1.0; when none folds, the one whose hubs stack and whose units
    the joints do not block that folds at the smallest scale up to :data:`RESCUE_SCALE`
    (``build`` anneals it; ratio None), else the finest such one (scale None: the design
    says at which size it folds), else the finest that can be made, (None, None).
    """
    from linkcad.graph.autograph import propose_graph
    from linkcad.linkage.hubs import hub_min_angle
    from linkcad.optimize.objective import FOLDS_BELOW, folded_at, folding_scale

    first, buildable, folding = None, [], []
    for g, link in automatic_candidates(mesh, hw, max_valence):
        first = first or g
        if _buildable(link, hw):
            buildable.append((g, link))  # (a kit at some larger size)
        r = folded_at(link, hw)
        if r is not None and r < FOLDS_BELOW:
            folding.append((r, g))
    if folding:  # the finest within FOLD_SLACK of the one that folds furthest
        best = min(r for r, _ in folding)
        return next((g, r, 1.0) for r, g in folding if r <= best + FOLD_SLACK)
    near = None
    for g, link in buildable:
        k = folding_scale(link, hw, upper=RESCUE_SCALE, refine=3)
        if k is not None and (near is None or k < near[1]):
            near = (g, k)
    if near is not None:
        return near[0], None, near[1]
    if buildable:
        return buildable[0][0], None, None
    if first is None:
        return propose_graph(mesh, max_valence=max_valence, min_angle=hub_min_angle(hw)), \
            None, None
    return first, None, None


def thicken_steps(hw):
    """The offsets (mm) a mesh whose graphs do not fold is thickened by in turn: 1-6 joint
    diameters (7-42 mm with M3; :func:`thickened_graph` stops below an eighth of the
    mesh's size). A flat shape needs the most: a 400 x 240 x 48 mm leaf's graphs come
    within :data:`RESCUE_SCALE` of folding from 35 mm (10 nodes, from 1.25x, which
    ``build`` anneals to 0.57); at 28 mm they need 1.8x."""
    return tuple(2.0 * hw.joint_radius * k for k in (1, 2, 3, 4, 5, 6))


def thickened_graph(mesh, hw, max_valence=4, source="mesh"):
    """(mesh, graph, thicken): the automatic graph for a mesh, on the mesh thickened
    (:func:`linkcad.surface.thicken.thickened`) by the least of :func:`thicken_steps`
    where the mesh's own graphs are not within :data:`RESCUE_SCALE` of folding and the
    thickened one's are (thicken None: the mesh as it is)."""
    from linkcad.errors import warn
    from linkcad.surface.thicken import thickened

    graph, ratio, scale = graph_choice(mesh, hw, max_valence)
    if scale is not None:
        return mesh, graph, None
    size = float(np.ptp(mesh.vertices, axis=0).max())
    for r in thicken_steps(hw):
        if not r < size / 8:
            break
        try:
            fat = thickened(mesh, r, source=source)
        except LinkcadError:
            return mesh, graph, None  # an open surface: the design says which size folds
        g, ratio, k = graph_choice(fat, hw, max_valence)
        if k is not None:
            how = f"folds to {ratio:.3f}" if ratio is not None else \
                f"folds from {k:.2f}x this size (build anneals it to fold here)"
            warn(f"no automatic graph's kit folds at {size:.0f} mm with {hw.name} hardware "
                 f"(its limbs are too thin for the joints); designing on the surface offset "
                 f"outwards by {r:g} mm, whose {len(g.nodes)}-node graph {how} "
                 f"(--thicken 0 keeps the surface; --size larger keeps its limbs)",
                 source=source)
            return fat, g, r
    return mesh, graph, None
