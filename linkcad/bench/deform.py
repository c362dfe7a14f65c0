"""``linkcad bench deform``: straight thick bars vs bent bars (paper 5.3).

Rows: the built-in shapes and the shared meshes (automatic graphs), designed
with M3 hardware at 400 mm (shared meshes 450 mm); the paper compares its
*repositioned* linkages, so run ``linkcad optimize`` first for that
comparison; this bench measures the stage itself on designs.
"""

import time
from pathlib import Path

import numpy as np

DEFORM_SUITE = (("cube", 400.0), ("sphere", 400.0), ("ellipsoid", 400.0), ("torus", 400.0),
                ("bunny", 450.0), ("bird", 450.0), ("whale", 450.0))
HEADER = (f"{'shape':10} {'units':>5} {'straight a':>10} {'ratio':>7} {'bent a':>8} "
          f"{'ratio':>7} {'bent/str':>8} {'max dev':>7} {'s':>6}  stop")


def _suite(shapes, meshes):
    """(name, size mm, mesh, graph) of the suite's shapes that are present."""
    from linkcad.graph.autograph import propose_graph
    from linkcad.graph.shapes import SHAPES, builtin_shape
    from linkcad.surface.mesh import load_mesh, prepare_mesh

    for name, size in DEFORM_SUITE:
        if shapes and name not in shapes:
            continue
        if name in SHAPES:
            yield (name, size, *builtin_shape(name, size=size))
            continue
        path = Path(meshes) / f"{name}.obj"
        if not path.is_file():
            print(f"{name:10} skipped: {path} is absent", flush=True)
            continue
        mesh = prepare_mesh(load_mesh(path), size=size)
        yield name, size, mesh, propose_graph(mesh)


def bench_deform(shapes=None, meshes="../shared/meshes", steps=90):
    from linkcad.linkage.design import design_linkage
    from linkcad.presets import load_hardware

    hw = load_hardware("m3")
    rows = []
    for name, size, mesh, graph in _suite(shapes, meshes):
        lk = design_linkage(mesh, graph, hw)[0]
        res, row = _bend(lk, hw, steps)
        r_s, r_b, secs = row["straight_ratio"], row["deformed_ratio"], row["seconds"]
        row = {"shape": name, "size_mm": size, **row}
        rows.append(row)
        print(f"{name:10} {row['units']:5d} {res.straight_alpha:10.4f} {r_s:7.3f} "
              f"{res.alpha:8.4f} {r_b:7.3f} {r_b / r_s:8.3f} {row['max_deviation_mm']:7.2f} "
              f"{secs:6.1f}  {res.stop}{_planes(row)}", flush=True)
    return rows


def _planes(row):
    return "" if row["layers"] else " [bent on the unit planes: the kit cannot stack it]"


def _bend(lk, hw, steps, time_budget=300.0):
    """Deform one linkage within the issue's 5 minutes; (result, the row's measurements)."""
    from linkcad.deform import energies, solve
    from linkcad.deform import model as rods

    t0 = time.perf_counter()
    offset, _, why = rods.layers_or_planes(lk, hw)
    ch, res = solve.deform(lk, hw, steps=steps, time_budget=time_budget, bar_offset=offset)
    secs = time.perf_counter() - t0
    r_s, r_b = solve.contraction_ratios(ch, lk, res)
    return res, {"units": int(lk.n_units), "layers": why is None, "straight_alpha": res.straight_alpha,
                 "straight_ratio": r_s, "deformed_alpha": res.alpha, "deformed_ratio": r_b,
                 "deformed_over_straight": r_b / r_s,
                 "max_deviation_mm": float(energies.deviation(ch, res.X).max()), "seconds": secs,
                 "stop": res.stop}


REPOSITIONED_HEADER = (f"{'shape':10} {'units':>5} {'size':>6} {'ccd ratio':>9} {'straight':>8} "
                       f"{'bent':>7} {'bent/ccd':>8} {'bent/str':>8} {'max dev':>7} {'s':>6}  stop")


def bench_deform_repositioned(folder, steps=90, shapes=None):
    """Bend the bars of the optimiser bench's repositioned linkages (paper Table 1).

    ``folder/SHAPE/linkage.json`` come from ``linkcad bench optimize`` (ideal
    joints, 200 mm). Each is scaled to the size at which M3 hardware leaves
    it a range of motion (x1.05), given that range, and bent. Reported: the
    zero-thickness CCD ratio of the repositioned linkage in that range, the
    straight thick-bar ratio and the bent one.
    """
    from linkcad.linkage.mechanics import alpha_range, min_scale
    from linkcad.linkage.model import read_linkage
    from linkcad.optimize.objective import evaluate
    from linkcad.presets import load_hardware

    hw = load_hardware("m3")
    rows = []
    for path in sorted(Path(folder).glob("*/linkage.json")):
        name = path.parent.name
        if shapes and name not in shapes:
            continue
        lk = read_linkage(path)
        k = min_scale(lk, hw)
        if k is None:
            print(f"{name:10} skipped: M3 hardware does not fit at any scale", flush=True)
            continue
        lk = lk.scaled(max(k * 1.05, 1.0))
        lk.alpha_range = np.array(alpha_range(lk, hw))
        evaluate(lk)
        r_ccd = lk.extra["contraction_ratio"]
        res, row = _bend(lk, hw, steps)
        r_s, r_b, secs = row["straight_ratio"], row["deformed_ratio"], row["seconds"]
        row = {"shape": name, "size_mm": round(lk.size, 1), "ccd_ratio": r_ccd,
               "deformed_over_ccd": r_b / r_ccd, **row}
        rows.append(row)
        print(f"{name:10} {row['units']:5d} {row['size_mm']:6.0f} {r_ccd:9.3f} {r_s:8.3f} "
              f"{r_b:7.3f} {r_b / r_ccd:8.3f} {r_b / r_s:8.3f} {row['max_deviation_mm']:7.2f} "
              f"{secs:6.1f}  {res.stop}{_planes(row)}", flush=True)
    if rows:
        q = np.array([r["deformed_over_ccd"] for r in rows])
        print(f"median bent/ccd {np.median(q):.3f}, bent/straight "
              f"{np.median([r['deformed_over_straight'] for r in rows]):.3f}")
    return rows


OPTIMIZED_MIN_DIHEDRAL = 30.0  # deg: room for the kit's hubs at a node

OPTIMIZED_HEADER = (f"{'shape':10} {'units':>5} {'orig':>6} {'repos':>6} {'ends':>16} "
                    f"{'joint a':>7} {'straight':>8} {'bent':>6} {'bent/rep':>8} {'max dev':>7} "
                    f"{'s':>6}  stop")


def bench_deform_optimized(time_budget, seed=0, workers=2, shapes=None,
                           meshes="../shared/meshes", steps=90,
                           min_dihedral=OPTIMIZED_MIN_DIHEDRAL, save=None):
    """The maker's pipeline: design with M3, reposition with that hardware, bend.

    Each suite shape is designed at the suite size, repositioned for
    ``time_budget`` s with the hardware's mechanical range (and units at a
    node at least ``min_dihedral`` apart, so the kit can stack their hubs),
    then bent. Reported per shape: the original and repositioned ratios
    (as the optimiser scores them: zero-thickness bars, and joints that
    overlap or meet a bar, within the range), what ends the repositioned
    motion (the collision's kind, or the range's alpha_min), the alpha where two endpoint
    joints of a unit meet (:func:`linkcad.linkage.mechanics.joint_limit`: how far a
    bent bar could go), and the straight thick and bent ratios.
    """
    from linkcad.bench.suite import reposition
    from linkcad.files import write_json
    from linkcad.linkage.design import design_linkage
    from linkcad.linkage.mechanics import joint_limit
    from linkcad.optimize import runner as chains
    from linkcad.optimize.anneal import final_linkage
    from linkcad.optimize.problem import Limits
    from linkcad.presets import load_hardware

    hw = load_hardware("m3")
    rows = []
    for name, size, mesh, graph in _suite(shapes, meshes):
        lk, graph = design_linkage(mesh, graph, hw)
        problem, state, t_opt = reposition(mesh, graph, lk, hw, time_budget, seed, workers,
                                           Limits(min_dihedral_deg=min_dihedral))
        best = chains.best_chain(state)
        l0, l1 = final_linkage(problem, best["original"]), final_linkage(problem, best["best"])
        if save is not None:
            write_json(Path(save) / name / "linkage.json", l1.to_dict())
        col = l1.extra["collision"]  # final_linkage's CCD (bars, joints, a joint on a bar)
        ends = f"{col['kind']} {col['alpha']:.4f}" if col["alpha"] is not None else \
            f"range {l1.alpha_range[0]:.4f}"
        r0, r1 = l0.extra["contraction_ratio"], l1.extra["contraction_ratio"]
        res, row = _bend(l1, hw, steps)
        r_b = row["deformed_ratio"]
        row = {"shape": name, "size_mm": size, "original_ratio": r0, "repositioned_ratio": r1,
               "repositioned_ends": ends, "joint_limit_alpha": joint_limit(l1, hw),
               "optimize_s": round(t_opt, 1), "deformed_over_repositioned": r_b / r1, **row}
        rows.append(row)
        print(f"{name:10} {row['units']:5d} {r0:6.3f} {r1:6.3f} {ends:>16} "
              f"{row['joint_limit_alpha']:7.4f} {row['straight_ratio']:8.3f} {r_b:6.3f} "
              f"{r_b / r1:8.3f} {row['max_deviation_mm']:7.2f} {row['seconds']:6.1f}  "
              f"{res.stop}{_planes(row)}", flush=True)
    if rows:
        print(f"median bent/repositioned "
              f"{np.median([r['deformed_over_repositioned'] for r in rows]):.3f}")
    return rows
