"""``linkcad bench optimize --hardware m3``: hardware-aware annealing and its rate.

Per shape, at a maker's size (``--size``, default 400 mm): the design with
the hardware (its automatic graph keeps the hubs' angles), annealed for the
time budget scoring the thick parts on their layers, and, in the same
process on the same graph and linkage, the ideal-joint annealing rate as the
baseline. The row gives both rates (the states scored per second, as the
annealer counts evaluations, and the configurations tried, rejections
included) and their ratio, the kit's ratio (parts box) at the start and of
the best state, and the targets of issue 23:
600 evaluations/s on the 120-unit sphere, 0.8x the ideal-joint rate.

The chain's first samples are recorded and replayed twice in the same process
(:mod:`linkcad.bench.replay`): with every base proving its own pairs afresh, then
with the proofs derived through the bases, as the annealer runs: ms a sample each
and their ratio, a measure the machine's load and the chain's path do not move.

A best state whose kit ratio is above the start's is a bug (the annealer
keeps the best it reported and the start is a state it reported), and so is a
replay whose two settings score a sample differently (by more than 1e-9): the
bench then exits 1 (``disagrees``).
"""

import time

HEADER = (f"{'shape':<10} {'size':>5} {'units':>5} {'eval/s':>7} {'ideal/s':>7} {'hw/ideal':>8} "
          f"{'tried/s':>7} {'ideal':>7} {'start':>7} {'best':>7} {'afresh':>7} {'derived':>7} "
          f"{'x':>5} {'time s':>7}")
TARGET_RATE = 600.0  # evaluations/s on the sphere at 400 mm with M3 (issue 23)
TARGET_SHARE = 0.8  # of the ideal-joint rate on the same linkage


#: what ``evaluate`` rejects after building the linkage (the rest are rejected before)
EVALUATE_REJECTS = ("build", "mechanics", "surface_distance", "dihedral", "hubs", "joints")


def _rate(mesh, graph, link, hw, seconds, seed, calls=None):
    """(problem, run state, evaluations/s, tried/s) of one chain annealed for ``seconds``:
    the scored states, and every configuration ``evaluate`` was given; ``calls``: a list
    the chain's first samples are recorded into (:func:`linkcad.bench.replay.recording`)."""
    from contextlib import nullcontext

    from linkcad.bench.replay import recording
    from linkcad.bench.suite import reposition
    from linkcad.optimize import runner as chains

    with recording() if calls is not None else nullcontext() as got:
        problem, state, elapsed = reposition(mesh, graph, link, hw, seconds, seed, 1)
    if calls is not None:
        calls.extend(got)
    tot = chains.totals(state)
    tried = tot["evaluations"] + sum(tot.get(k, 0) for k in EVALUATE_REJECTS)
    return problem, state, tot["evaluations"] / max(elapsed, 1e-9), tried / max(elapsed, 1e-9)


def bench_optimize_hardware(time_budget=60.0, seed=0, shapes=None, hardware="m3", size=400.0,
                            meshes="../shared/meshes", baseline=20.0):
    """One row per suite shape; ``baseline`` s of ideal-joint annealing for the ratio."""
    import warnings

    import linkcad
    from linkcad.bench.kit_meshes import shapes as all_shapes
    from linkcad.bench.replay import compare
    from linkcad.errors import LinkcadError
    from linkcad.linkage.design import design_linkage
    from linkcad.optimize import runner as chains
    from linkcad.optimize.anneal import final_linkage

    rows = []
    for name, spec in all_shapes(meshes):
        if shapes and name not in shapes:
            continue
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                d = linkcad.design(spec, size=size, hardware=hardware)
                ideal, _ = design_linkage(d.mesh, d.graph, None, source="graph")
        except LinkcadError as exc:
            print(f"{name:<10} skipped: {exc}", flush=True)
            continue
        calls = []
        problem, state, rate, tried = _rate(d.mesh, d.graph, d.linkage, d.hardware, time_budget,
                                            seed, calls)
        afresh, derived, worst = compare(problem, calls)
        _, _, ideal_rate, ideal_tried = _rate(d.mesh, d.graph, ideal, None,
                                              min(baseline, time_budget), seed)
        best = chains.best_chain(state)
        start = final_linkage(problem, best["original"]).extra.get("kit_contraction_ratio")
        end = final_linkage(problem, best["best"]).extra.get("kit_contraction_ratio")
        row = {"shape": name, "size_mm": size, "scissor_units": int(d.linkage.n_units),
               "evaluations_per_s": round(rate, 1), "ideal_evaluations_per_s": round(ideal_rate, 1),
               "hardware_over_ideal": round(rate / ideal_rate, 3),
               "tried_per_s": round(tried, 1), "ideal_tried_per_s": round(ideal_tried, 1),
               "start_kit_ratio": start, "best_kit_ratio": end,
               "replayed_samples": len(calls), "replay_ms_afresh": round(afresh, 3),
               "replay_ms_derived": round(derived, 3),
               "replay_speedup": round(afresh / max(derived, 1e-9), 3),
               "replay_energy_difference": worst,
               "seconds": round(time.perf_counter() - t0, 1),
               "meets_rate": bool(name != "sphere" or rate >= TARGET_RATE),
               "meets_share": bool(rate >= TARGET_SHARE * ideal_rate),
               "disagrees": bool(start is not None and end is not None and end > start + 1e-9
                                 or not worst <= 1e-9)}
        rows.append(row)
        fmt = (lambda v: f"{v:7.4f}" if v is not None else f"{'-':>7}")
        print(f"{name:<10} {size:5.0f} {row['scissor_units']:5d} {rate:7.1f} {ideal_rate:7.1f} "
              f"{rate / ideal_rate:8.2f} {tried:7.1f} {ideal_tried:7.1f} {fmt(start)} {fmt(end)} "
              f"{afresh:7.2f} {derived:7.2f} {afresh / max(derived, 1e-9):5.2f} "
              f"{row['seconds']:7.1f}"
              + ("  BEST WORSE THAN START" if end is not None and start is not None
                 and end > start + 1e-9 else "")
              + ("  REPLAY DISAGREES" if not worst <= 1e-9 else ""), flush=True)
    if rows:
        sph = [r for r in rows if r["shape"] == "sphere"]
        if sph:
            print(f"sphere: {sph[0]['evaluations_per_s']:.0f} evaluations/s (target "
                  f"{TARGET_RATE:.0f}), {sph[0]['hardware_over_ideal']:.2f} of the ideal-joint "
                  f"rate (target {TARGET_SHARE})", flush=True)
    return rows
