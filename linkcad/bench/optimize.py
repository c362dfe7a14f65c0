"""``linkcad bench optimize``: annealing on the built-ins and the shared meshes."""

from pathlib import Path

import numpy as np

from linkcad.bench.suite import reposition

# the paper's Table 1 graph sizes for the shared meshes
OPTIMIZE_SUITE = (("cube", None), ("sphere", None), ("ellipsoid", None), ("torus", None),
                  ("bunny", 27), ("bird", 35), ("whale", 32), ("bob", 58), ("octopus", 71),
                  ("beanbag", 59))


def bench_optimize(time_budget=300.0, seed=0, shapes=None, meshes="../shared/meshes",
                   save=None, workers=1, objective="ratio"):
    """Reposition every suite shape for ``time_budget`` s (ideal joints); one row each.

    ``workers`` independent chains run in as many local processes; the best
    chain counts, and evaluations per second are reported in all and per chain.

    With ``save`` (a folder), each shape's original and repositioned linkage.json
    are written to ``save/SHAPE/`` (``linkcad bench deform --repositioned`` reads them).
    """

    from linkcad.graph.autograph import propose_graph
    from linkcad.graph.shapes import SHAPES, builtin_shape
    from linkcad.linkage.design import design_linkage
    from linkcad.optimize import runner as chains
    from linkcad.optimize.anneal import final_linkage
    from linkcad.surface.mesh import load_mesh, prepare_mesh

    rows = []
    for name, nodes in OPTIMIZE_SUITE:
        if shapes and name not in shapes:
            continue
        if name in SHAPES:
            mesh, graph = builtin_shape(name)
        else:
            path = Path(meshes) / f"{name}.obj"
            if not path.is_file():
                print(f"{name}: skipped ({path} not found)", flush=True)
                continue
            mesh = prepare_mesh(load_mesh(str(path)), 200.0, source=str(path))
            graph = propose_graph(mesh, nodes=nodes)
        link, graph = design_linkage(mesh, graph, None)
        problem, state, elapsed = reposition(mesh, graph, link, None, time_budget, seed, workers,
                                             objective=objective)
        best = chains.best_chain(state)
        l0, l1 = final_linkage(problem, best["original"]), final_linkage(problem, best["best"])
        r0, r1 = l0.extra["contraction_ratio"], l1.extra["contraction_ratio"]
        if save is not None:
            from linkcad.files import write_json

            write_json(Path(save) / name / "original.json", l0.to_dict())
            write_json(Path(save) / name / "linkage.json", l1.to_dict())
        tot = chains.totals(state)
        row = {"shape": name, "nodes": len(graph.nodes), "edges": len(graph.edges),
               "scissor_units": link.n_units, "joints": link.n_joints,
               "original_ratio": r0, "repositioned_ratio": r1,
               "repositioned_over_original": r1 / r0, "time_s": round(elapsed, 1),
               "evaluations": tot["evaluations"],
               "evaluations_per_s": round(tot["evaluations"] / elapsed, 1),
               "evaluations_per_s_per_chain": round(tot["evaluations"] / elapsed / workers, 1)}
        rows.append(row)
        print(f"{name:<10} {row['nodes']:5d} {row['edges']:5d} {row['scissor_units']:5d} "
              f"{row['joints']:6d} {r0:8.4f} {r1:8.4f} {r1 / r0:7.3f} {elapsed:7.1f} "
              f"{row['evaluations']:7d} {row['evaluations_per_s']:7.1f}", flush=True)
    if rows:
        q = np.array([r["repositioned_over_original"] for r in rows])
        print(f"median repositioned/original {np.median(q):.3f}, worst {q.max():.3f}")
    return rows


OPTIMIZE_HEADER = (f"{'shape':<10} {'nodes':>5} {'edges':>5} {'units':>5} {'joints':>6} "
                   f"{'orig':>8} {'repos':>8} {'ratio':>7} {'time s':>7} {'evals':>7} "
                   f"{'eval/s':>7}")
