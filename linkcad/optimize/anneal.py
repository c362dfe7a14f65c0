"""Reposition by simulated annealing (paper 5.2, Algorithm 1).

The graph topology stays fixed; node positions p_i (on the surface) and
track lengths L_i change so that the linkage contracts further before its
first collision. One *node sample* moves one node (and its mirror image)
along the surface, re-solves the expanding directions near it, and then
draws ``n_lengths`` *length samples* of that node's L (Algorithm 1, lines
5-14); each length sample that passes the checks is built, its earliest
collision found incrementally, and accepted by the Metropolis rule.

Schedule (all options of :class:`Schedule`): the temperature falls
geometrically per node sample from ``t_start x E_0`` to ``t_end`` times that
over the budget of length samples (:func:`temperature`). Node steps are Gaussian in the tangent
plane with sigma ``step x`` the node's move radius; L steps are log-normal
with sigma ``length_step``.

What a sample is and how it is scored and checked (the objective, the
limits) is in :mod:`linkcad.optimize.problem`.
"""

from dataclasses import dataclass

import numpy as np

from linkcad.collision.thick_parts import JointModel
from linkcad.graph.tracks import resolve_near
from linkcad.linkage.model import build_linkage
from linkcad.optimize.problem import REJECTIONS, evaluate, initial_sample, length_bounds


@dataclass
class Schedule:
    """Annealing schedule and proposal sizes (module docstring)."""
    samples: int = 20000        # length samples in the budget
    n_lengths: int = 10         # Algorithm 1's N
    step: float = 0.35          # node step sigma / move radius
    length_step: float = 0.12   # log-normal sigma of L
    t_start: float = 0.03       # x the initial objective
    t_end: float = 1e-3         # final / initial temperature
    objective: str = "volume"
    history_every: int = 50
    # (sample, fraction): the schedule's fraction at that sample, after which it
    # runs linearly to 1 at ``samples`` (a run re-fitted to its time budget
    # moves ``samples`` without a jump in temperature)
    frac_from: tuple = (0, 0.0)


def schedule_fraction(schedule, done):
    """How far the schedule is after ``done`` length samples, 0 to 1."""
    d0, f0 = schedule.frac_from
    return f0 + (done - d0) * (1.0 - f0) / max(schedule.samples - d0, 1)


def temperature(schedule, t0, done):
    """Temperature after ``done`` length samples (geometric from t0 to t0 x t_end)."""
    return t0 * schedule.t_end ** schedule_fraction(schedule, done)


def propose_node(problem, cur, rng, schedule, stats):
    """Sample node positions (Algorithm 1 lines 2-4); (P, n, moved nodes) or None."""
    i = int(rng.integers(len(cur.P)))
    P = cur.P.copy()
    moved = [i]
    step = problem.tangent_step(i, rng, schedule.step * problem.radius[i])
    P[i] = problem.project((cur.P[i] + step)[None])[0]
    m = problem.mirror
    if m is not None:
        o, nr = problem.plane
        off = ((P[i] - o) @ nr) * nr
        if m[i] != i:
            P[m[i]] = P[i] - 2 * off
            moved.append(int(m[i]))
        else:  # on the plane: stay on it
            P[i] -= off
    if np.any(np.linalg.norm(P[moved] - problem.P0[moved], axis=1) > problem.radius[moved]):
        stats["move_radius"] += 1
        return None
    d = np.linalg.norm(P[moved][:, None] - P[None], axis=-1)
    d[np.arange(len(moved)), moved] = np.inf
    if d.min() < problem.min_distance:
        stats["node_distance"] += 1
        return None
    n, _, ok = resolve_near(P, problem.E, cur.n, problem.hops[moved].min(axis=0),
                            1e-10 * problem.mesh.extents.max())
    if ok:
        return P, n, moved
    stats["tracks"] += 1
    return None


def run_chain(problem, state, schedule, samples):
    """Advance one chain by ``samples`` length samples; deterministic given state.

    Parameters
    ----------
    state : dict
        From :func:`new_chain` or a previous call (JSON-serialisable).

    Returns
    -------
    state : dict
        Updated; ``history`` rows appended.

    Notes
    -----
    Runs with one BLAS thread: chains run one per core, and a multithreaded
    BLAS in each oversubscribes the cores (beanbag: 5x slower with two
    workers); its reduction order also depends on the thread count, so the
    result would depend on the machine.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _run_chain(problem, state, schedule, samples)


def _run_chain(problem, state, schedule, samples):
    rng = np.random.default_rng()
    rng.bit_generator.state = state["rng"]
    obj = schedule.objective
    cur = initial_sample(problem, obj, *(np.array(state["current"][k]) for k in "PLn"))
    best_e = state["best"]["energy"]
    stats = state["stats"]
    total = schedule.samples
    t0 = state["t0"]
    done = state["samples"]
    end = min(total, done + samples)
    window = state.setdefault("window", [0, 0])
    while done < end:
        T = temperature(schedule, t0, done)
        prop = propose_node(problem, cur, rng, schedule, stats)
        k_len = min(schedule.n_lengths, end - done)
        if prop is None:  # a rejected node sample counts as one sample
            done += 1
            stats["samples"] += 1
            continue
        P, n, moved = prop
        lo, hi = length_bounds(problem, P)
        base = cur  # the last sample built: later length samples differ from it least
        for _ in range(k_len):
            done += 1
            stats["samples"] += 1
            L = cur.L.copy()
            f = np.exp(rng.normal() * schedule.length_step)
            L[moved] = L[moved] * f
            if np.any(L[moved] < lo[moved]) or np.any(L[moved] > hi[moved]):
                stats["length_bounds"] += 1
                continue
            s, why = evaluate(problem, P, L, n, obj, base=base)
            if s is None:
                stats[why] = stats.get(why, 0) + 1  # (checkpoints before "hubs")
                continue
            base = s
            stats["evaluations"] += 1
            dE = s.energy - cur.energy
            window[1] += 1
            if dE <= 0 or rng.random() < np.exp(-dE / max(T, 1e-300)):
                cur = s
                stats["accepted"] += 1
                window[0] += 1
                if cur.energy < best_e:
                    best_e = cur.energy
                    state["best"] = _pack(cur)
        if done >= state.get("next_history", 0):
            state["history"].append([done, T, cur.energy, best_e, window[0] / max(window[1], 1)])
            state["next_history"] = done + schedule.history_every
            window[:] = [0, 0]
    state["current"] = _pack(cur)
    state["samples"] = done
    state["rng"] = rng.bit_generator.state
    return state


def _pack(s):
    return {"P": s.P.tolist(), "L": s.L.tolist(), "n": s.n.tolist(), "energy": s.energy,
            "alpha": s.alpha, "ratio": s.ratio}


def new_chain(problem, schedule, seed):
    """A chain's starting state (the given graph), seeded."""
    start = initial_sample(problem, schedule.objective)
    rng = np.random.default_rng(seed)
    return {"rng": rng.bit_generator.state, "current": _pack(start), "best": _pack(start),
            "original": _pack(start), "t0": schedule.t_start * start.energy, "samples": 0,
            "stats": dict.fromkeys(("samples", "evaluations", "accepted") + REJECTIONS, 0),
            "history": [], "seed": seed}


def best_to_beat(problem, chain, schedule, P, L, n):
    """Give a new chain (:func:`new_chain`) another configuration of the same graph as its
    best so far (an earlier run's best: ``build``'s graph screen). The chain still
    starts from the design, hot: started from that best instead, chains wandered off
    it and found nothing better (spot, bob, beanbag: 190 s each), while fresh ones
    are independent tries. False, and the chain unchanged, when the configuration
    fails this problem's checks."""
    from linkcad.errors import LinkcadError

    P, L, n = (np.asarray(x, float) for x in (P, L, n))
    if P.shape != problem.P0.shape or L.shape != problem.L0.shape or n.shape != problem.n0.shape:
        return False
    try:
        s = initial_sample(problem, schedule.objective, P, L, n)
    except LinkcadError:
        return False
    if s.energy < chain["best"]["energy"]:
        chain["best"] = _pack(s)
    return True


def final_linkage(problem, packed):
    """Rebuild a packed configuration at design precision (full range sampling)."""
    from linkcad.graph.tracks import coplanarity_residuals
    from linkcad.linkage.mechanics import alpha_range
    from linkcad.optimize.objective import evaluate as ccd_evaluate

    P, L, n = (np.array(packed[k], float) for k in "PLn")
    link = build_linkage(P, problem.E, n, L, center=problem.center)
    link.alpha_range = np.array(alpha_range(link, problem.hardware,
                                            model_size=float(problem.mesh.extents.max())))
    joints = None
    if problem.joints is not None:
        if not problem.joints.cranks:
            link.extra["cranks"] = False  # as the samples were scored
        _set_layers(link, problem.joints.record(link))  # the offsets the samples were scored on
        joints = JointModel.of(link, problem.hardware)  # the kit's stacking, from those
        _set_layers(link, joints.record(link))
    ccd_evaluate(link, joints=joints)
    link.extra["coplanarity_residual"] = float(np.abs(coplanarity_residuals(P, problem.E, n)).max())
    from linkcad.surface.mesh import surface_normals

    n0 = surface_normals(problem.mesh, P)  # the moved nodes' own surface normals
    cos = np.abs(np.einsum("ij,ij->i", n, n0)) / np.linalg.norm(n, axis=1)
    link.extra["max_normal_angle_deg"] = float(np.degrees(np.arccos(np.clip(cos, 0, 1))).max())
    return link


def _set_layers(link, rec):
    link.extra.pop("layers", None)
    if rec:
        link.extra["layers"] = rec
