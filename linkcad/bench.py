"""Benchmarks that print figures and ratios (``linkcad bench ccd``)."""

import time
from pathlib import Path

import numpy as np


def _median_ms(fn, repeat):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1000 * float(np.median(ts))


def _torus_linkage(nu, nv):
    from .design import design_linkage
    from .shapes import _torus, prepared

    mesh, graph = prepared(*_torus(1.0, 0.4, nu, nv), size=200.0 * max(1.0, nu / 6))
    return design_linkage(mesh, graph, None)[0]


def bench_ccd(repeat=20):
    """Full and incremental CCD on torus linkages of 25-400 scissor units."""
    from .ccd import CollisionDetector

    rows = []
    for nu, nv in ((4, 4), (6, 4), (10, 4), (14, 6), (20, 8)):
        link = _torus_linkage(nu, nv)
        det = CollisionDetector(link)
        full = _median_ms(lambda: det.full(link), repeat)
        moved = link.scaled(1.0)
        moved.L = link.L.copy()

        def one_move(k=[0]):
            k[0] = (k[0] + 1) % len(link.L)
            moved.L[k[0]] *= 1.001
            det.update(moved)
            det.earliest()

        det.full(link)
        inc = _median_ms(one_move, repeat)
        rows.append({"scissor_units": link.n_units, "arm_pairs": len(det.pairs),
                     "full_ms": round(full, 3), "incremental_ms": round(inc, 3),
                     "full_over_incremental": round(full / inc, 1)})
    return rows


def run(what, out=Path("out/bench"), repeat=20):
    rows = bench_ccd(repeat)
    print(f"{'units':>6} {'pairs':>8} {'full ms':>9} {'incr ms':>9} {'ratio':>6}")
    for r in rows:
        print(f"{r['scissor_units']:6d} {r['arm_pairs']:8d} {r['full_ms']:9.2f} "
              f"{r['incremental_ms']:9.2f} {r['full_over_incremental']:6.1f}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    from .files import write_json

    write_json(out / f"{what}.json", {"benchmark": what, "repeat": repeat, "rows": rows})
    print(f"wrote {out / (what + '.json')}")
    return 0
