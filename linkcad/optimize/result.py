"""The optimiser's result (paper 5.2): the best state, rebuilt and recorded.

What ``linkcad optimize`` and :func:`linkcad.reposition` write: the best
sample's linkage at design precision, with the design it started from
scored the same way (``original_contraction_ratio``, ``original_collision``)
and the run's record (``optimize`` in ``linkage.json``); and the graph with
the moved nodes and lengths (``original_nodes``, ``original_L`` keep the
start).
"""

from linkcad.optimize import runner
from linkcad.optimize.anneal import final_linkage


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
    link = final_linkage(problem, best["best"])
    design_link = final_linkage(problem, best["original"])
    tot = runner.totals(state)
    link.extra.update({k: v for k, v in linkage.extra.items()
                       if k in ("hardware", "summary")})
    link.extra["summary"] = dict(linkage.extra.get("summary", {}),
                                 alpha_range=[float(a) for a in link.alpha_range])
    link.extra.update({
        "original_contraction_ratio": design_link.extra["contraction_ratio"],
        "original_collision": design_link.extra["collision"],
        "optimize": {"seed": state["seed"], "chains": len(state["chains"]),
                     "samples_per_chain": state["schedule"]["samples"],
                     "objective": state["schedule"]["objective"], "stats": tot,
                     "elapsed_s": round(state["elapsed_s"], 2), "interrupted": interrupted,
                     "complete": runner.finished(state)},
    })
    gdict = dict(graph_raw)
    gdict.update({"nodes": best["best"]["P"], "L": best["best"]["L"],
                  "original_nodes": graph.nodes.tolist(),
                  "original_L": [float(x) for x in linkage.L[:len(graph.nodes)]]})
    return link, design_link, gdict
