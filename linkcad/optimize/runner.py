"""Independent annealing chains, run in segments over a concurrent.futures executor.

A run is a JSON-serialisable state (``linkcad.anneal/1``): the schedule, and
per chain its RNG state, current and best configuration and history. Chains
advance in segments of a fixed number of samples, so a run split by
checkpoints (or Ctrl-C and ``--resume``) follows exactly the same sample
sequence as one uninterrupted run with the same seed and budget. With an
executor each chain's next segment is submitted as soon as its last one is
back, so that a chain whose samples cost more does not idle the other workers. The
executor may be local processes or a Dask cluster's
(``distributed.Client(address).get_executor()``); ``None`` runs in-process.
"""

import time
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import asdict

import numpy as np

from linkcad.optimize.anneal import Schedule, new_chain, run_chain, schedule_fraction

STATE_FORMAT = "linkcad.anneal/1"


def new_run(problem, schedule, seed=0, chains=1, calibrated=False):
    """A run's starting state: ``chains`` chains seeded from ``seed``.

    ``calibrated``: the schedule's samples came from :func:`calibrate_samples`,
    so :func:`run` re-fits them to the time budget as it goes (:func:`refit`).
    """
    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(chains)]
    return {"format": STATE_FORMAT, "seed": seed, "schedule": asdict(schedule),
            "chains": [new_chain(problem, schedule, s) for s in seeds], "elapsed_s": 0.0,
            "refit": list(REFIT_AT) if calibrated else []}


def worker_pool(workers):
    """A pool of ``workers`` local processes for the chains; they ignore SIGINT, which the
    parent handles (Ctrl-C keeps the best state of the segments back so far)."""
    from concurrent.futures import ProcessPoolExecutor

    from linkcad.machine import ignore_sigint

    return ProcessPoolExecutor(max_workers=workers, initializer=ignore_sigint)


def schedule_of(state):
    return Schedule(**state["schedule"])


def best_chain(state):
    return min(state["chains"], key=lambda c: c["best"]["energy"])


def finished(state):
    total = state["schedule"]["samples"]
    return all(c["samples"] >= total for c in state["chains"])


def run(problem, state, executor=None, segment=500, time_budget=None, on_segment=None):
    """Advance every chain until its budget (or the time budget) is spent.

    Parameters
    ----------
    state : dict
        From :func:`new_run` or a checkpoint.
    segment : int
        Samples per chain between checkpoints (part of the run's identity:
        keep it when resuming).
    time_budget : float, s, optional
        Wall-clock limit, counted across resumes.
    on_segment : callable(state), optional
        Called after every segment (checkpoints, progress).

    Returns
    -------
    state : dict
    """
    state.setdefault("segment", segment)
    segment = state["segment"]
    start = time.monotonic() - state["elapsed_s"]

    def more(k):  # whether chain k gets another segment
        out_of_time = time_budget is not None and time.monotonic() - start >= time_budget
        return not out_of_time and state["chains"][k]["samples"] < state["schedule"]["samples"]

    def finish_segment():
        state["elapsed_s"] = time.monotonic() - start
        if time_budget is not None:
            refit(state, time_budget)
        if on_segment is not None:
            on_segment(state)

    if executor is None:
        while True:
            todo = [k for k in range(len(state["chains"])) if more(k)]
            if not todo:
                return state
            for k in todo:
                state["chains"][k] = run_chain(problem, state["chains"][k], schedule_of(state),
                                               segment)
            finish_segment()
    # each chain goes on as soon as its segment is back: no chain waits for the slowest
    # (a chain's samples do not depend on when its segments run)
    pending = {executor.submit(run_chain, problem, state["chains"][k], schedule_of(state),
                               segment): k for k in range(len(state["chains"])) if more(k)}
    try:
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            back = {pending.pop(f): f for f in done}
            for k in sorted(back):
                state["chains"][k] = back[k].result()
            finish_segment()
            for k in sorted(back):
                if more(k):
                    pending[executor.submit(run_chain, problem, state["chains"][k],
                                            schedule_of(state), segment)] = k
    finally:
        for f in pending:
            f.cancel()
    return state


def run_local(problem, state, workers=1, **kw):
    """:func:`run` with the chains in ``workers`` local processes (:func:`worker_pool`;
    1: here, one after the other); the result does not depend on ``workers``."""
    if workers > 1:
        with worker_pool(workers) as ex:
            return run(problem, state, ex, **kw)
    return run(problem, state, None, **kw)


# fractions of the time budget at which a calibrated run re-fits its length
REFIT_AT = (0.1, 0.3, 0.6, 0.85)


def refit(state, time_budget, margin=0.95):
    """Re-fit a calibrated run's sample budget to its time budget, from its own rate.

    A run whose samples came from :func:`calibrate_samples` (``state["refit"]``
    lists the fractions of the budget still to re-fit at, see
    :func:`new_run`) measures its rate since the last fit and moves
    ``samples`` so that the chains end at ``margin`` x the budget: the probe
    cannot see how the rate changes as the linkage contracts (later samples
    are rejected more often and cost less; deeper collisions cost more). The
    schedule's fraction carries on from where it is (:func:`linkcad.optimize.anneal.temperature`),
    so the temperature does not jump. Runs given a sample budget never re-fit.
    """
    marks = state.get("refit") or []
    el = state["elapsed_s"]
    if not marks or el < marks[0] * time_budget:
        return
    state["refit"] = [m for m in marks if el < m * time_budget]
    sch = schedule_of(state)
    done = min(c["samples"] for c in state["chains"])
    t_last, d_last = state.get("refit_last", (0.0, 0))
    if done <= d_last or el <= t_last or done >= sch.samples:
        return
    rate = (done - d_last) / (el - t_last)  # samples per chain per second, lately
    total = max(done + 1, int(done + rate * (margin * time_budget - el)))
    state["schedule"]["frac_from"] = [done, schedule_fraction(sch, done)]
    state["schedule"]["samples"] = total
    state["refit_last"] = [el, done]


def probe_rate(problem, schedule, warmup=30, probe_seconds=1.0, max_probe=2000):
    """Length samples per second of one chain on this machine, from a short probe.

    The first ``warmup`` samples are not timed: they load the compiled kernels
    and build the first detector, which made a 60-sample probe read the rate
    low (6 of the 10 bench shapes then ended after 110-260 s of a 300 s
    budget). The probe then runs until ``probe_seconds`` or ``max_probe``
    samples.
    """
    probe_schedule = Schedule(**{**asdict(schedule), "samples": warmup + max_probe})
    st = new_chain(problem, probe_schedule, 0)
    st = run_chain(problem, st, probe_schedule, warmup)
    t, done = time.perf_counter(), 0
    while done < max_probe and time.perf_counter() - t < probe_seconds:
        step = min(100, max_probe - done)  # a segment starts with a full search, as in runs
        st = run_chain(problem, st, probe_schedule, step)
        done += step
    return done / max(time.perf_counter() - t, 1e-9)


#: share of a time budget the calibrated samples are meant to fill (the re-fit, see
#: :func:`refit`, moves them as the run's own rate shows)
FILL = 0.9


def calibrate_samples(problem, schedule, time_budget, chains, workers, **probe):
    """Samples per chain that fit a time budget, from :func:`probe_rate` on this machine
    (``probe``: its options)."""
    rate = probe_rate(problem, schedule, **probe)
    parallel = min(chains, max(workers, 1))
    return max(int(rate * time_budget * parallel / chains * FILL), 60)


#: length samples per graph node a time-budgeted chain is given before the budget goes to
#: more chains (:func:`budget_chains`). Past that, longer chains end no better, or worse:
#: 300 s on 2 cores, 400 mm, M3, seed 1: spot (8 nodes) in 2 chains of 200,000 samples
#: ended at 0.526 and 0.638, in 8 of 51,000 at 0.405-0.519 (median 0.494; its first two,
#: on the same random streams as the long ones, 0.495 and 0.427), in 16 of 24,500 at
#: 0.430-0.601 (0.477); the beanbag (12 nodes) in 2 of 134,000 at 0.499 and 0.512, in 8
#: of 30,600 at 0.507-0.562, in 16 of 16,000 at 0.526-0.620
CHAIN_SAMPLES_PER_NODE = 6000
#: at most this many chains per worker
MAX_CHAINS_PER_WORKER = 8


def budget_chains(problem, schedule, time_budget, workers, **probe):
    """``(chains, samples per chain)`` for a time budget: one chain per worker, and more
    chains in multiples of the workers while each still gets
    :data:`CHAIN_SAMPLES_PER_NODE` samples per node of the graph (independent restarts:
    past that, the best of several chains beats a few longer ones).

    Parameters
    ----------
    time_budget : float, s
    workers : int
        Processes the chains run in at once.
    probe : dict
        Options of :func:`probe_rate`, which measures the rate.

    Returns
    -------
    chains : int
        A multiple of ``workers``, at most :data:`MAX_CHAINS_PER_WORKER` x ``workers``.
    samples : int
        Per chain, as :func:`calibrate_samples` for that many chains.
    """
    workers = max(int(workers), 1)
    per_worker = probe_rate(problem, schedule, **probe) * time_budget * FILL
    enough = CHAIN_SAMPLES_PER_NODE * len(problem.P0)
    k = int(np.clip(per_worker // enough, 1, MAX_CHAINS_PER_WORKER))
    return k * workers, max(int(per_worker / k), 60)


def plan(problem, schedule, samples, time_budget, chains, workers):
    """``(chains, samples per chain, workers)`` of a run: ``samples`` fixed (one chain
    unless ``chains``), else fitted to ``time_budget``, s: ``chains`` of them
    (:func:`calibrate_samples`), or None: as many as it fits (:func:`budget_chains`);
    the workers at most the chains."""
    if samples:
        chains, samples = chains or 1, int(samples)
    elif chains is None:
        chains, samples = budget_chains(problem, schedule, time_budget, workers)
    else:
        samples = calibrate_samples(problem, schedule, time_budget, chains, workers)
    return int(chains), samples, min(int(workers), int(chains))


def history_rows(state):
    """(chain, sample, temperature, current, best, acceptance) rows of every chain."""
    rows = []
    for k, c in enumerate(state["chains"]):
        rows += [[k, *r] for r in c["history"]]
    return rows


def totals(state):
    """Summed statistics of all chains (samples, evaluations, rejections)."""
    out = {}
    for c in state["chains"]:
        for key, v in c["stats"].items():
            out[key] = out.get(key, 0) + v
    return out
