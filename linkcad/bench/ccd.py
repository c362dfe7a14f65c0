"""``linkcad bench ccd``: the bar CCD's timings, full search and updates, against the ipctk peer.

Not timed tests: they measure this machine and write their table as JSON.
"""

import time
from pathlib import Path

import numpy as np

from linkcad.bench.suite import CCD_MESHES, CCD_SUITE, median_ms, suite_linkage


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

    from linkcad.graph.tracks import resolve_near
    from linkcad.linkage.model import build_linkage

    P = graph.nodes.copy()
    P[node] += step
    E, N = graph.edges, len(P)
    adj = coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(N, N)).tocsr()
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
        from linkcad.errors import LinkcadError
        raise LinkcadError("the CCD peer needs ipctk", item="bench ccd",
                           fix="pip install 'linkcad[bench]'") from None
    from linkcad.collision.broadphase import alpha_grid
    from linkcad.collision.ccd import arm_coordinates, arm_keys, positions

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
    H0, E0 = positions(hx, ex, ey, np.full(A, grid[0]))
    for k in range(steps):
        H1, E1 = positions(hx, ex, ey, np.full(A, grid[k + 1]))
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


#: A row whose collision alpha differs from the peer's by more than this is a bug.
PEER_TOL = 1e-5


def disagreements(row):
    """Why a row is a bug: the incremental search differs from the full one, or the
    peer (ipctk) finds another earliest collision."""
    bad = [] if row["incremental_equals_full"] else ["incremental != full"]
    if "peer_alpha" in row and (row["peer_alpha"] is None) != (row["collision_alpha"] is None):
        bad.append("the peer finds a collision where this finds none, or the reverse")
    elif row.get("alpha_difference") is not None and row["alpha_difference"] > PEER_TOL:
        bad.append(f"|d alpha| {row['alpha_difference']:.2e} > {PEER_TOL:g}")
    return bad


def bench_ccd(repeat=20, peer_steps=400, peer=True, meshes="../shared/meshes"):
    """Full, incremental and peer CCD on the suite; one row per linkage.

    Full: median of ``repeat`` searches. Incremental: ``repeat`` random moves,
    each timed ``MOVE_REPEATS`` times from a fresh detector (the best counts),
    then the median over the moves.
    """
    from linkcad.collision.detector import CollisionDetector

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
        full = median_ms(lambda: CollisionDetector(link).earliest(), repeat)
        alpha, _ = CollisionDetector(link).earliest()

        # one track length changed: exact, the directions do not depend on L
        from linkcad.linkage.model import build_linkage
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
        row["disagrees"] = disagreements(row)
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


