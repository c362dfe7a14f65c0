"""Record an annealing chain's samples and replay them: the same states scored again,
in one process, with and without the thick-part search's derived proofs.

A chain's rate depends on where it wanders and on the machine's load (the same
60 s sphere run gave 108 and 129 evaluations/s here); a replay scores the same
configurations on the same bases in the same order, so two settings compare by
time alone, and their energies must agree (:func:`linkcad.optimize.problem.evaluate`
is exact either way).
"""

import time
import weakref
from contextlib import contextmanager

#: samples a recording keeps (about 8 ms each to replay on the 120-unit sphere)
CAP = 1500


@contextmanager
def recording(cap=CAP):
    """Record what :mod:`linkcad.optimize.anneal` evaluates while the block runs: a list of
    (P, L, n, base) with base the index of the recorded sample it was built on (-1: none,
    -2: one not recorded)."""
    from linkcad.optimize import anneal

    calls, ids = [], {}
    evaluate, initial = anneal.evaluate, anneal.initial_sample

    def index(s):
        got = ids.get(id(s))
        return got[0] if got is not None and got[1]() is s else -2

    def keep(s):  # (just recorded as the last call)
        if s is not None:
            ids[id(s)] = (len(calls) - 1, weakref.ref(s))

    def ev(problem, P, L, n, objective, base=None):
        s, why = evaluate(problem, P, L, n, objective, base=base)
        if len(calls) < cap:
            calls.append((P.copy(), L.copy(), n.copy(), -1 if base is None else index(base)))
            keep(s)
        return s, why

    def init(problem, objective, P=None, L=None, n=None):
        s = initial(problem, objective, P, L, n)
        if len(calls) < cap:
            calls.append((s.P.copy(), s.L.copy(), s.n.copy(), -1))
            keep(s)
        return s

    anneal.evaluate, anneal.initial_sample = ev, init
    try:
        yield calls
    finally:
        anneal.evaluate, anneal.initial_sample = evaluate, initial


def replay(problem, calls, objective="ratio"):
    """Evaluate the recorded ``calls`` again in order, each on its recorded base;
    (seconds, energies) with None for a rejected sample."""
    from linkcad.optimize.problem import evaluate

    last = {}
    for k, (_, _, _, b) in enumerate(calls):
        if b >= 0:
            last[b] = k
    kept, energies = {}, []
    t = time.perf_counter()
    for k, (P, L, n, b) in enumerate(calls):
        s, _ = evaluate(problem, P, L, n, objective, base=kept.get(b))
        energies.append(None if s is None else float(s.energy))
        if s is not None and last.get(k, -1) > k:
            kept[k] = s
        if b >= 0 and last.get(b) == k:
            kept.pop(b, None)
    return time.perf_counter() - t, energies


@contextmanager
def proofs_afresh():
    """The thick-part search as before its proofs were derived through bases: every
    base proves its own pairs past its range by a full sweep, and a row that moved by
    rounding counts as moved."""
    from linkcad.collision import joint_ccd

    saved = joint_ccd.MAX_DEPTH, joint_ccd.NOISE
    joint_ccd.MAX_DEPTH, joint_ccd.NOISE = -1, 0.0
    try:
        yield
    finally:
        joint_ccd.MAX_DEPTH, joint_ccd.NOISE = saved


def compare(problem, calls, objective="ratio", rounds=2):
    """(ms a sample afresh, ms derived, largest energy difference; inf where one side
    rejected a sample the other scored). The two alternate for ``rounds`` rounds and
    each keeps its fastest (one round each moved the 18-unit bird's ratio from 0.72 to
    1.05 between runs)."""
    t0 = t1 = float("inf")
    worst = 0.0
    for _ in range(rounds):
        with proofs_afresh():
            ta, e0 = replay(problem, calls, objective)
        tb, e1 = replay(problem, calls, objective)
        t0, t1 = min(t0, ta), min(t1, tb)
        for a, b in zip(e0, e1):
            if (a is None) != (b is None):
                worst = float("inf")
            elif a is not None:
                worst = max(worst, abs(a - b))
    n = max(len(calls), 1)
    return 1e3 * t0 / n, 1e3 * t1 / n, worst
