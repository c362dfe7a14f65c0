"""Benchmarks that print figures and ratios (``linkcad bench ccd``).

Not timed tests: they measure this machine and write their table as JSON.
"""

import time
from pathlib import Path

import numpy as np

# (label, torus grid or None for the cube): 24 to ~380 scissor units; then the
# shared meshes with automatic graphs of the paper's sizes (150-212 units)
CCD_SUITE = (("cube", None), ("torus 4x3", (4, 3)), ("torus 6x4", (6, 4)),
             ("torus 10x5", (10, 5)), ("torus 14x7", (14, 7)))
CCD_MESHES = (("octopus", 71), ("bob", 58), ("beanbag", 59))


def _median_ms(fn, repeat):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1000 * float(np.median(ts))


def _suite_surface(spec, size, meshes):
    """(mesh, graph) of a benchmark entry at a size.

    ``spec``: None for the cube, a built-in shape name, (mesh name, nodes) for
    a shared mesh with an automatic graph, or a torus grid (nu, nv).
    """
    from .autograph import propose_graph
    from .mesh import load_mesh, prepare_mesh
    from .shapes import _torus, builtin_shape, prepared

    if spec is None or isinstance(spec, str):
        return builtin_shape(spec or "cube", size)
    if isinstance(spec[0], str):
        mesh = prepare_mesh(load_mesh(Path(meshes) / f"{spec[0]}.obj"), size=size)
        return mesh, propose_graph(mesh, nodes=spec[1])
    return prepared(*_torus(1.0, 0.4, *spec), size=size, source="torus")


def fitted_surface(spec, hw, margin=1.05, meshes="../shared/meshes"):
    """(mesh, graph) at 200 mm, or at ``margin`` x the size ``hw`` needs when larger."""
    from .design import design_linkage
    from .mechanics import min_scale

    size = 200.0
    for _ in range(2):  # design, then redesign at the size the joints need
        mesh, graph = _suite_surface(spec, size, meshes)
        if hw is None:
            break
        k = min_scale(design_linkage(mesh, graph, None)[0], hw)
        if k is None or k <= 1.0:
            break
        size *= k * margin
    return mesh, graph


def suite_linkage(grid, hardware="m3", meshes="../shared/meshes"):
    """A linkage of the CCD suite at the smallest size its hardware fits (x1.05).

    ``grid``: a torus grid, None for the cube, or (mesh name, nodes) for a
    shared mesh with an automatic graph. ``hardware=None``: ideal joints at
    200 mm, alpha range [0, 1].

    Returns
    -------
    linkage, graph, mesh
    """
    from .design import design_linkage
    from .presets import load_hardware

    hw = None if hardware is None else load_hardware(hardware)
    mesh, graph = fitted_surface(grid, hw, 1.05, meshes)
    link, graph = design_linkage(mesh, graph, hw)
    return link, graph, mesh


def node_move(graph, link, node, step, rings=(1, 2, 3, 4, 6, None)):
    """Move one node and re-solve the tracks near it only; a new linkage.

    The expanding directions of nodes within ``r`` hops are re-solved, the
    rest kept bit for bit, widening r until the tracks are coplanar again.

    Returns
    -------
    linkage : Linkage
    hops : int or None
        The ring that sufficed (None: all nodes).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path

    from .linkage import build_linkage
    from .tracks import resolve_near

    P = graph.nodes.copy()
    P[node] += step
    E, N = graph.edges, len(P)
    adj = coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(N, N))
    hops = shortest_path(adj, unweighted=True, directed=False, indices=node)
    n, r, _ = resolve_near(P, E, link.n[:N], hops, 1e-10 * link.size, rings)
    new = build_linkage(P, E, n, link.L[:N], center=link.center)
    new.alpha_range = link.alpha_range.copy()
    return new, r


def peer_earliest(link, steps):
    """ipctk Tight-Inclusion edge-edge CCD over linearised alpha sub-steps.

    Same counting pairs and the same swept-box broad phase per sub-step; the
    arms move linearly within each sub-step (chords of their true arcs).
    Returns the collision alpha (or None) and the number of CCD queries.
    """
    try:
        import ipctk
    except ImportError:
        from .errors import LinkcadError
        raise LinkcadError("the CCD peer needs ipctk", item="bench ccd",
                           fix="pip install 'linkcad[bench]'") from None
    from .broadphase import alpha_grid
    from .ccd import _positions, arm_coordinates, arm_keys

    edge, joint = arm_keys(link)
    hx, ex, ey = arm_coordinates(link)
    lo, hi = link.alpha_range
    # start just below alpha = 1, where the two endpoints of every track coincide
    grid = alpha_grid(lo, min(hi, 1 - 1e-9), steps)
    narrow = ipctk.TightInclusionCCD()
    queries = 0
    A = len(hx)
    iu, ju = np.triu_indices(A, 1)
    count = (edge[iu] != edge[ju]) & (joint[iu] != joint[ju])
    iu, ju = iu[count], ju[count]
    H0, E0 = _positions(hx, ex, ey, np.full(A, grid[0]))
    for k in range(steps):
        H1, E1 = _positions(hx, ex, ey, np.full(A, grid[k + 1]))
        pts = np.stack([H0, E0, H1, E1])
        bl, bh = pts.min(axis=0), pts.max(axis=0)
        near = np.all((bl[iu] <= bh[ju]) & (bl[ju] <= bh[iu]), axis=1)
        best = None
        for i, j in zip(iu[near], ju[near]):
            queries += 1
            hit, toi = narrow.edge_edge_ccd(H0[i], E0[i], H0[j], E0[j],
                                            H1[i], E1[i], H1[j], E1[j])
            if hit:
                a = grid[k] + toi * (grid[k + 1] - grid[k])
                best = a if best is None else max(best, a)
        if best is not None and best < hi:
            return float(best), queries
        H0, E0 = H1, E1
    return None, queries


MOVE_REPEATS = 3


def bench_ccd(repeat=20, peer_steps=400, peer=True, meshes="../shared/meshes"):
    """Full, incremental and peer CCD on the suite; one row per linkage.

    Full: median of ``repeat`` searches. Incremental: ``repeat`` random moves,
    each timed ``MOVE_REPEATS`` times from a fresh detector (the best counts),
    then the median over the moves.
    """
    from .ccd import CollisionDetector

    rows = []
    rng = np.random.default_rng(0)
    suite = list(CCD_SUITE)
    for name, nodes in CCD_MESHES:
        if (Path(meshes) / f"{name}.obj").is_file():
            suite.append((name, (name, nodes)))
        else:
            print(f"{name}: skipped, {Path(meshes) / (name + '.obj')} is absent", flush=True)
    for (label, grid), hw in [(s, h) for h in ("m3", None) for s in suite]:
        link, graph, _ = suite_linkage(grid, hw, meshes)
        CollisionDetector(link).earliest()  # compile the kernels
        full = _median_ms(lambda: CollisionDetector(link).earliest(), repeat)
        alpha, _ = CollisionDetector(link).earliest()

        # one track length changed: exact, the directions do not depend on L
        from .linkage import build_linkage
        N = len(graph.nodes)
        lmoves = []
        for _ in range(repeat):
            L = link.L[:N].copy()
            L[rng.integers(N)] *= rng.uniform(0.95, 1.05)
            new = build_linkage(graph.nodes, graph.edges, link.n[:N], L, center=link.center)
            new.alpha_range = link.alpha_range.copy()
            lmoves.append(new)
        nmoves, rings = [], []
        scale = 0.01 * link.size
        for _ in range(repeat):
            new, r = node_move(graph, link, int(rng.integers(N)), rng.normal(size=3) * scale)
            nmoves.append(new)
            rings.append(-1 if r is None else r)
        inc = {}
        for kind, moves in (("L", lmoves), ("node", nmoves)):
            ts, arms_moved, agree = [], [], True
            for new in moves:
                best = np.inf
                for _ in range(MOVE_REPEATS):  # best of a few: one timing is noisy
                    det = CollisionDetector(link)
                    det.earliest()
                    old = det.hx.copy()
                    t = time.perf_counter()
                    det.update(new)
                    got = det.earliest()
                    best = min(best, time.perf_counter() - t)
                ts.append(best)
                arms_moved.append(int(np.any(old != det.hx, axis=1).sum()))
                agree &= got == CollisionDetector(new).earliest()
            inc[kind] = (1000 * float(np.median(ts)), int(np.median(arms_moved)), agree)
        row = {"linkage": label, "hardware": hw or "ideal", "scissor_units": link.n_units, "arms": 2 * link.n_bars,
               "alpha_range": [round(float(a), 6) for a in link.alpha_range],
               "collision_alpha": alpha, "full_ms": round(full, 3),
               "incremental_L_ms": round(inc["L"][0], 3), "arms_moved_L": inc["L"][1],
               "incremental_node_ms": round(inc["node"][0], 3),
               "arms_moved_node": inc["node"][1], "node_move_rings": int(np.median(rings)),
               "incremental_equals_full": bool(inc["L"][2] and inc["node"][2])}
        if peer:
            t = time.perf_counter()
            pa, queries = peer_earliest(link, peer_steps)
            pms = 1000 * (time.perf_counter() - t)
            row.update({"peer_ms": round(pms, 1), "peer_queries": queries,
                        "peer_over_full": round(pms / full, 1), "peer_alpha": pa,
                        "alpha_difference": None if pa is None or alpha is None
                        else abs(pa - alpha)})
        rows.append(row)
        print(_format_row(row), flush=True)
    return rows


HEADER = (f"{'linkage':<11} {'joints':<6} {'units':>5} {'arms':>5} {'alpha*':>8} {'full ms':>8} "
          f"{'incr L':>7} {'incr node':>9} {'peer ms':>9} {'peer/full':>9} {'|d alpha|':>9}")


def _format_row(r):
    a = "none" if r["collision_alpha"] is None else f"{r['collision_alpha']:.5f}"
    peer = (f"{r['peer_ms']:9.1f} {r['peer_over_full']:9.1f} "
            f"{r['alpha_difference'] if r['alpha_difference'] is not None else float('nan'):9.1e}"
            if "peer_ms" in r else f"{'-':>9} {'-':>9} {'-':>9}")
    return (f"{r['linkage']:<11} {r['hardware']:<6} {r['scissor_units']:5d} {r['arms']:5d} {a:>8} "
            f"{r['full_ms']:8.2f} {r['incremental_L_ms']:7.2f} {r['incremental_node_ms']:9.2f} "
            + peer)


def run(what, out, repeat=20, peer=True, time_budget=300.0, seed=0, shapes=None,
        repositioned=None, workers=1, optimize=None, objective="volume"):
    """Run a benchmark, print its table and write ``out/WHAT.json``."""
    from pathlib import Path

    from .files import write_json

    if what == "ccd":
        print(HEADER, flush=True)
        rows = bench_ccd(repeat, peer=peer)
        extra = {"repeat": repeat, "move_repeats": MOVE_REPEATS}
    elif what == "deform" and repositioned:
        from .bench_deform import REPOSITIONED_HEADER, bench_deform_repositioned

        print(REPOSITIONED_HEADER, flush=True)
        rows = bench_deform_repositioned(repositioned, shapes=shapes)
        extra = {"hardware": "m3", "steps": 90, "repositioned": str(repositioned)}
        what = "deform_repositioned"
    elif what == "deform" and optimize:
        from .bench_deform import OPTIMIZED_HEADER, OPTIMIZED_MIN_DIHEDRAL, bench_deform_optimized

        print(OPTIMIZED_HEADER, flush=True)
        rows = bench_deform_optimized(optimize, seed, workers, shapes,
                                      save=Path(out) / "deform_optimized")
        extra = {"hardware": "m3", "steps": 90, "optimize_s": optimize, "seed": seed,
                 "workers": workers, "min_dihedral_deg": OPTIMIZED_MIN_DIHEDRAL}
        what = "deform_optimized"
    elif what == "deform":
        from .bench_deform import HEADER as DEFORM_HEADER, bench_deform

        print(DEFORM_HEADER, flush=True)
        rows = bench_deform(shapes)
        extra = {"hardware": "m3", "steps": 90}
    elif what == "edit":
        from .bench_edit import HEADER as EDIT_HEADER, bench_edit

        print(EDIT_HEADER, flush=True)
        rows = bench_edit(shapes)
        extra = {"hardware": "m3", "target_ms": 100}
    elif what == "kit":
        from .bench_kit import HEADER as KIT_HEADER, bench_kit

        print(KIT_HEADER, flush=True)
        rows = bench_kit(shapes)
        extra = {"samples": 32, "workers": 2, "hardware": "m3"}
    else:
        print(OPTIMIZE_HEADER, flush=True)
        rows = bench_optimize(time_budget, seed, shapes, save=Path(out) / "optimize",
                              workers=workers, objective=objective)
        extra = {"time_budget_s": time_budget, "seed": seed, "joints": "ideal",
                 "objective": objective,
                 "workers": workers, "chains": workers}
    out = Path(out)
    write_json(out / f"{what}.json", {"benchmark": what, **extra, "machine": _machine(),
                                       "rows": rows})
    print(f"wrote {out / (what + '.json')}")
    return 0


def _machine():
    import os
    import platform

    return {"cpus": os.cpu_count(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine()}


# the paper's Table 1 graph sizes for the shared meshes
OPTIMIZE_SUITE = (("cube", None), ("sphere", None), ("ellipsoid", None), ("torus", None),
                  ("bunny", 27), ("bird", 35), ("whale", 32), ("bob", 58), ("octopus", 71),
                  ("beanbag", 59))


def reposition(mesh, graph, link, hw, time_budget, seed, workers, limits=None,
               objective="volume"):
    """Anneal ``workers`` chains for ``time_budget`` s; (problem, run state, seconds)."""
    from . import chains
    from .anneal import Problem, Schedule

    problem = Problem(mesh, graph, link, hw, limits)
    schedule = Schedule(objective=objective)
    schedule.samples = chains.calibrate_samples(problem, schedule, time_budget, workers, workers)
    state = chains.new_run(problem, schedule, seed, workers, calibrated=True)
    t = time.perf_counter()
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers) as ex:
            chains.run(problem, state, ex, segment=500, time_budget=time_budget)
    else:
        chains.run(problem, state, None, segment=500, time_budget=time_budget)
    return problem, state, time.perf_counter() - t


def bench_optimize(time_budget=300.0, seed=0, shapes=None, meshes="../shared/meshes",
                   save=None, workers=1, objective="volume"):
    """Reposition every suite shape for ``time_budget`` s (ideal joints); one row each.

    ``workers`` independent chains run in as many local processes; the best
    chain counts, and evaluations per second are reported in all and per chain.

    With ``save`` (a folder), each shape's original and repositioned linkage.json
    are written to ``save/SHAPE/`` (``linkcad bench deform --repositioned`` reads them).
    """

    from . import chains
    from .anneal import final_linkage
    from .autograph import propose_graph
    from .design import design_linkage
    from .mesh import load_mesh, prepare_mesh
    from .shapes import SHAPES, builtin_shape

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
            from .files import write_json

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
