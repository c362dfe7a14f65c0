"""The optimiser's result (paper 5.2): the best state, rebuilt, re-verified and recorded.

What ``linkcad optimize`` and :func:`linkcad.reposition` write: each chain's
best sample rebuilt at design precision and restacked as the kit stacks it,
then scored by the measure the user reads (with hardware the kit's parts'
bounding-box ratio, ``kit_contraction_ratio``; else the contraction ratio);
the lowest, if it beats the start scored the same way, else the start itself
(``optimize.kept_start``: the optimiser never makes a design worse). With it
the start's scores (``original_contraction_ratio``, ``original_collision``)
and the run's record (``optimize`` in ``linkage.json``); and the graph with
the chosen nodes and lengths (``original_nodes``, ``original_L`` keep the
start).
"""

from linkcad.optimize import runner
from linkcad.optimize.anneal import final_linkage
from linkcad.optimize.objective import folded

#: What decides the written result with hardware: the kit's parts' bounding-box ratio.
MEASURE = "kit_contraction_ratio"


def repositioned(problem, state, linkage, graph, graph_raw, interrupted=False):
    """(optimised linkage, rescored start linkage, graph dict) of an annealing run.

    Parameters
    ----------
    problem : linkcad.optimize.problem.Problem
    state : dict
        The run (:func:`linkcad.optimize.runner.new_run`), finished or not.
    linkage : linkcad.linkage.model.Linkage
        The design the run started from.
    graph : linkcad.graph.model.LinkageGraph
        Its graph; ``graph_raw`` is its ``graph.json`` document.
    interrupted : bool
        Recorded in ``optimize.interrupted``.
    """
    best = runner.best_chain(state)
    design_link = final_linkage(problem, best["original"])
    # every chain's best, rescored at design precision on the kit's layers; the one the
    # user's measure (the kit's parts' box with hardware) puts lowest, if it beats the start
    tried = [(folded(link), k, link, chain["best"]) for k, chain in enumerate(state["chains"])
             for link in [final_linkage(problem, chain["best"])]]
    score, k, link, packed = min(tried, key=lambda x: (x[0], x[1]))
    start = folded(design_link)
    kept = not score < start - 1e-12
    if kept:
        link, packed = final_linkage(problem, best["original"]), best["original"]
    tot = runner.totals(state)
    link.extra.update({k: v for k, v in linkage.extra.items()
                       if k in ("hardware", "summary", "graph_screen")})
    link.extra["summary"] = dict(linkage.extra.get("summary", {}),
                                 alpha_range=[float(a) for a in link.alpha_range])
    link.extra.update({
        "original_contraction_ratio": design_link.extra["contraction_ratio"],
        "original_kit_contraction_ratio": design_link.extra.get("kit_contraction_ratio"),
        "original_collision": design_link.extra["collision"],
        "optimize": {"seed": state["seed"], "chains": len(state["chains"]),
                     "samples_per_chain": state["schedule"]["samples"],
                     "objective": state["schedule"]["objective"], "stats": tot,
                     "elapsed_s": round(state["elapsed_s"], 2), "interrupted": interrupted,
                     "complete": runner.finished(state),
                     "measure": MEASURE if problem.hardware is not None else "contraction_ratio",
                     "kept_start": kept,
                     "best_found": score},
    })
    gdict = dict(graph_raw)
    gdict.update({"nodes": packed["P"], "L": packed["L"],
                  "original_nodes": graph.nodes.tolist(),
                  "original_L": [float(x) for x in linkage.L[:len(graph.nodes)]]})
    return link, design_link, gdict
