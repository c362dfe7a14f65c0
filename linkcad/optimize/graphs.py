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
    from linkcad.linkage.hubs import hub_min_angle
    from linkcad.graph.model import LinkageGraph, read_graph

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


def automatic_candidates(mesh, hw, max_valence=4):
    """(graph, zero-thickness linkage) of each automatic graph of :data:`NODE_COUNTS`
    nodes that can be made on the mesh, finest first, keeping the angle the hubs of
    ``hw`` need at every node."""
    from linkcad.graph.autograph import propose_graph
    from linkcad.linkage.design import design_linkage
    from linkcad.linkage.hubs import hub_min_angle

    angle = hub_min_angle(hw)
    for k in NODE_COUNTS:
        try:
            g = propose_graph(mesh, nodes=min(k, len(mesh.vertices)), max_valence=max_valence,
                              min_angle=angle)
            link, g = design_linkage(mesh, g, None, max_valence=max_valence,
                                     source="automatic graph")
        except LinkcadError:
            continue
        yield g, link


def coarsest_needed(mesh, hw, max_valence=4):
    """(graph, ratio): the automatic graph (of :data:`NODE_COUNTS` nodes) whose kit folds
    furthest at the mesh's size with ``hw`` (the finest within :data:`FOLD_SLACK` of it)
    and the ratio it folds to; when none folds, (the finest whose hubs can be stacked and
    whose units the joints do not block (the design then says at which size it folds),
    else the finest that can be made, None)."""
    from linkcad.graph.autograph import propose_graph
    from linkcad.linkage.hubs import hub_min_angle
    from linkcad.optimize.objective import FOLDS_BELOW, folded_at

    first, buildable, folding = None, None, []
    for g, link in automatic_candidates(mesh, hw, max_valence):
        first = first or g
        if buildable is None and _buildable(link, hw):
            buildable = g  # (a kit at some larger size)
        r = folded_at(link, hw)
        if r is not None and r < FOLDS_BELOW:
            folding.append((r, g))
    if folding:  # the finest within FOLD_SLACK of the one that folds furthest
        best = min(r for r, _ in folding)
        return next((g, r) for r, g in folding if r <= best + FOLD_SLACK)
    first = buildable or first
    if first is None:
        return propose_graph(mesh, max_valence=max_valence, min_angle=hub_min_angle(hw)), None
    return first, None
