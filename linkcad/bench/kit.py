"""``linkcad bench kit``: time the fabrication stage and its clearance proof.

Rows: the built-in cube (200 mm) and sphere (400 mm: at 200 mm its bars
collide with M3 hardware) and the CCD suite's torus 10x5 (190 scissor units,
700 mm: at 500 mm its parts meet expanded), M3 hardware. The exact check runs
over 32 alphas of the claimed range (or of the model's range when the capsules claim nothing) on
``workers`` processes. "stage s" is the whole kit stage as ``linkcad kit``
runs it (:func:`linkcad.kit.build.build_kit`: layers, solids, the check over
32 alphas and the walk below the claim), what a user waits for before the
files are written. "pairs" counts the body pairs intersected, "swept" the mates
proven at every alpha by their swept ring instead (:mod:`linkcad.kit.swept`).
"""

import time

KIT_SUITE = (("cube", 200.0), ("sphere", 400.0), ("torus 10x5", 700.0))
HEADER = (f"{'linkage':12} {'units':>5} {'parts':>6} {'model s':>8} {'solids s':>8} "
          f"{'claim s':>8} {'check s':>8} {'pairs':>7} {'swept':>6} {'ms/pair':>8} {'ok':>3} "
          f"{'alpha range':>17} {'stage s':>8}")


def _linkage(name, size):
    from linkcad.bench.suite import CCD_SUITE
    from linkcad.graph.shapes import builtin_shape, prepared, torus_grid
    from linkcad.linkage.design import design_linkage
    from linkcad.presets import load_hardware

    grids = dict(CCD_SUITE)
    if grids.get(name) is not None:
        mesh, graph = prepared(*torus_grid(1.0, 0.4, *grids[name]), size=size, source="torus")
    else:
        mesh, graph = builtin_shape(name, size=size)
    return design_linkage(mesh, graph, load_hardware("m3"))[0]


def bench_kit(shapes=None, samples=32, workers=2):
    from linkcad.kit.build import build_kit, model_floor
    from linkcad.kit.clearance import check
    from linkcad.kit.envelope import envelope_range, theta_grid
    from linkcad.kit.make import make_parts
    from linkcad.kit.parts import build_model
    from linkcad.linkage.layers import stacking
    from linkcad.presets import load_hardware

    hw = load_hardware("m3")
    rows = []
    suite = [(n, s) for n, s in KIT_SUITE if not shapes or n in shapes]
    for name, size in suite:
        lk = _linkage(name, size)
        t0 = time.perf_counter()
        model = build_model(lk, stacking(lk, hw), hw)
        t1 = time.perf_counter()
        meshes = make_parts(model.parts, hw, workers)[1]
        t2 = time.perf_counter()
        lo = model_floor(lk)
        claim, _ = envelope_range(model, lk, hw, lo)
        t3 = time.perf_counter()
        rng = claim if claim is not None else (lo, model.alpha_max)
        rep = check(model, lk, meshes, theta_grid(rng[0], rng[1], samples), hw.clearance,
                    workers=workers)
        t4 = time.perf_counter()
        kit = build_kit(lk, hw, samples=samples, workers=workers)
        stage = time.perf_counter() - t4
        row = {"linkage": name, "size_mm": size, "units": int(lk.n_units), "instances": len(model.instances),
               "model_s": t1 - t0, "solids_s": t2 - t1, "claim_s": t3 - t2,
               "check_s": rep.seconds, "pairs": rep.pairs_checked, "pairs_swept": rep.pairs_swept,
               "ms_per_pair": 1e3 * rep.seconds / max(rep.pairs_checked, 1), "ok": rep.ok,
               "claim": None if claim is None else [float(x) for x in claim],
               "checked_range": [float(x) for x in rng], "samples": samples,
               "workers": workers, "stage_s": stage, "stage_ok": not kit.flagged}
        rows.append(row)
        print(format_row(row), flush=True)
    return rows


def format_row(r):
    rng = "claim: none" if r["claim"] is None else f"[{r['claim'][0]:.3f},{r['claim'][1]:.3f}]"
    return (f"{r['linkage']:12} {r['units']:5d} {r['instances']:6d} {r['model_s']:8.2f} "
            f"{r['solids_s']:8.2f} {r['claim_s']:8.2f} {r['check_s']:8.1f} {r['pairs']:7d} "
            f"{r.get('pairs_swept', 0):6d} "
            f"{r['ms_per_pair']:8.3f} {'yes' if r['ok'] else 'NO':>3} {rng:>17} "
            f"{r.get('stage_s', float('nan')):8.1f}")
