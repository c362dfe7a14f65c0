"""The bend (paper 5.3): contraction steps solved by sparse least squares.

The linkage contracts in steps of alpha; at each step the chains in a
collision term (and those already bent) are solved for the residuals of
:mod:`linkcad.deform.energies`, the others keep their rest shape. The bend
stops where a step's contacts cannot be resolved within the limits
(:class:`linkcad.deform.model.Limits`), or at the mechanical range's end.
"""

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from linkcad.deform.energies import candidate_pairs, curvature, deviation, overlaps, residuals
from linkcad.deform.model import (
    Limits,
    active_chains,
    bbox_volume,
    joint_pairs,
    make_chains,
    polylines,
    posed,
    unpack,
)
from linkcad.linkage.motion import bar_motion


# -- contraction ------------------------------------------------------------------
@dataclass
class Result:
    X: np.ndarray  # (C, P, 3) world at alpha_max
    alpha: float  # lowest alpha reached without overlaps
    step: int
    straight_alpha: float
    stop: str
    history: list = field(default_factory=list)
    kept_straight: bool = False  # the bend got no further than straight bars: X is X0


def step_alphas(linkage, steps, floor=None):
    """Contraction steps over theta in [0, pi] from alpha_max down to ``floor``
    (default: the mechanical alpha_min)."""
    th = np.linspace(0.0, np.pi, steps + 1)
    a = np.cos(th / 2)
    lo, hi = linkage.alpha_range
    lo = lo if floor is None else floor
    return a[(a <= hi + 1e-15) & (a >= lo - 1e-15)] if np.any(a <= hi) else np.array([hi])


def straight_alpha(ch, linkage, alphas, bisect=30):
    """Lowest alpha before straight thick bars overlap: found on the steps, then bisected
    (in theta) between the last clear step and the first that overlaps, so that the
    bend's gain is measured from where straight bars stop, not from the step before."""

    def clear(a):
        return not len(overlaps(ch, posed(ch, ch.X0, bar_motion(linkage, ch.alpha_max, a))))

    last = float(linkage.alpha_range[1])
    for a in alphas:
        if not clear(a):
            good, bad = last, float(a)
            for _ in range(bisect):
                mid = float(np.cos(0.5 * (np.arccos(good) + np.arccos(bad))))
                good, bad = (mid, bad) if clear(mid) else (good, mid)
            return good
        last = float(a)
    return last


class _OutOfTime(Exception):
    """The time budget ran out inside a solve (the step is not accepted)."""


def _solve(ch, X, terms, motion, max_nfev, rounds=3, deadline=None):
    """Add the pairs near ``motion``'s pose to ``terms`` and minimise; returns (X, terms).

    Raises :class:`_OutOfTime` once ``time.monotonic()`` passes ``deadline``
    (checked at every residual evaluation: one solve can run for minutes).
    """
    terms = list(terms)
    mine = None
    for _ in range(rounds):  # re-gather pairs the solve moved into range
        p = candidate_pairs(ch, posed(ch, X, motion))
        known = set() if mine is None else {tuple(q) for q in terms[mine][0]}
        new = [q for q in map(tuple, p) if q not in known]
        if mine is None and len(p):
            terms.append((p, motion))
            mine = len(terms) - 1
        elif mine is not None:
            terms[mine] = (p, motion)
        if not new:
            break
        last = {}
        active = active_chains(ch, X, terms)

        def both(z, terms=terms, active=active, base=X):  # r and J at the same z
            if deadline is not None and time.monotonic() > deadline:
                raise _OutOfTime
            key = z.tobytes()
            if last.get("z") != key:
                last["z"], last["rJ"] = key, residuals(ch, z, terms, active, base)
            return last["rJ"]

        sol = least_squares(lambda z: both(z)[0], X[active, 1:-1].ravel(),
                            jac=lambda z: both(z)[1], method="trf", tr_solver="lsmr",
                            max_nfev=max_nfev)
        X = unpack(ch, sol.x, active, X)
    return X, terms


def deform(linkage, hw, steps=90, segments=None, limits=None, progress=None, start=None,
           max_nfev=60, state=None, refine=5, time_budget=None, bar_offset=None, floor=None,
           keep_straight=True):
    """Bend bars step by step as the linkage contracts (paper 5.3).

    Parameters
    ----------
    steps : int
        Contraction steps over theta in [0, pi] (those from alpha_max down to
        ``floor`` count).
    bar_offset : (B, 3) float, mm, or None
        The bars' layer offsets (:func:`layer_offsets`); None: on the unit planes.
    floor : float or None
        Lowest alpha to try; default :func:`linkcad.linkage.mechanics.joint_limit`
        (bars may bend around the joints that end the mechanical range).
    refine : int
        A step whose overlaps the solve cannot remove is split in theta up to
        ``refine`` times, so contacts are met while they are shallow.
    keep_straight : bool
        Return the straight bars when they reach at least as far as the bend
        (default); False: the bend as it went, to study it.
    start : dict or None
        Resume from ``{"X": (C, P, 3), "step": k}`` (the last accepted step).
    progress : callable(step, n_steps, alpha) or None
    state : dict or None
        Updated with ``"best"`` (a :class:`Result`) after every accepted step,
        so a caller interrupted mid-run still holds the best result.
    time_budget : float or None, s
        Stop when this much time is used, also inside a solve (that step is
        then not accepted); the result is the last accepted step (resumable
        like an interrupted run).

    Notes
    -----
    Runs with one BLAS thread: the solves' dense work is vector products of
    tens of thousands of entries, which threads only slow down (1 ms a product with
    two threads and another process on the machine; cube at 400 mm: 4x more
    solver iterations in the same time with one).
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _deform(linkage, hw, steps, segments, limits, progress, start, max_nfev, state,
                       refine, time_budget, bar_offset, floor, keep_straight)


def _deform(linkage, hw, steps, segments, limits, progress, start, max_nfev, state, refine,
            time_budget, bar_offset, floor, keep_straight):
    deadline = None if time_budget is None else time.monotonic() + time_budget
    limits = limits or Limits()
    out_of_plane = hw.axial_gap / 2 if limits.max_out_of_plane is None else \
        limits.max_out_of_plane
    ch = make_chains(linkage, hw, segments, bar_offset)
    ch.layer_room = out_of_plane
    if floor is None:
        from linkcad.linkage.mechanics import joint_limit

        floor = min(joint_limit(linkage, hw), float(linkage.alpha_range[0]))
    alphas = step_alphas(linkage, steps, floor)
    s_alpha = straight_alpha(ch, linkage, alphas)
    X = ch.X0.copy() if start is None else np.asarray(start["X"], float)
    first = 0 if start is None else int(start["step"]) + 1
    prev = float(alphas[first - 1]) if first else float(ch.alpha_max)
    best = Result(X.copy(), prev, first - 1, s_alpha, "")
    if state is not None:
        state.update(best=best, chains=ch, alphas=alphas)

    def motion(a):
        return bar_motion(linkage, ch.alpha_max, a)

    terms = []
    for k in range(first):
        p = candidate_pairs(ch, posed(ch, X, motion(alphas[k])))
        if len(p):
            terms.append((p, motion(alphas[k])))
    for s in range(first, len(alphas)):
        target, stop = float(alphas[s]), None
        a, depth = target, 0
        while True:  # reach target, splitting the step when contacts come too deep
            M = motion(a)
            try:
                Xn, tn = _solve(ch, X, terms, M, max_nfev, deadline=deadline)
            except _OutOfTime:
                stop = f"time budget of {time_budget:g} s used (resume to go on)"
                break
            ov = overlaps(ch, posed(ch, Xn, M))
            if len(ov):
                if depth >= refine:
                    joints = int(joint_pairs(ch, ov).sum())
                    stop = (f"collision at alpha {a:.4f} cannot be removed ({joints} of "
                            f"{len(ov)} overlapping particle pairs are joints on both sides, "
                            "which bending does not move)")
                    break
                depth += 1
                a = float(np.cos(0.5 * (np.arccos(prev) + np.arccos(a))))  # half step in theta
                continue
            dev, cur = deviation(ch, Xn).max(), curvature(ch, Xn).max()
            off = float(np.abs(np.einsum("cpk,ck->cp", Xn - ch.X0, ch.normal)).max())
            if dev > limits.max_deviation or cur > limits.max_curvature or off > out_of_plane:
                stop = (f"bend limit at alpha {a:.4f} (deviation {dev:.2f} mm, "
                        f"curvature {cur:.4f} /mm, {off:.2f} mm off its layer, at most "
                        f"{out_of_plane:.2f})")
                break
            X, terms, prev = Xn, tn, a
            if a == target:
                break
            a, depth = target, 0
        if stop:
            best.stop = stop
            if prev < best.alpha:  # sub-steps got further than the last whole step
                best = Result(X.copy(), prev, s - 1, s_alpha, stop, best.history)
            break
        best = Result(X.copy(), target, s, s_alpha, "", best.history)
        best.history.append((s, target, float(deviation(ch, X).max()),
                             float(curvature(ch, X).max())))
        if state is not None:
            state["best"], state["chains"] = best, ch
        if progress:
            progress(s + 1, len(alphas), target)
    else:
        best.stop = "reached the end of the mechanical range"
    if keep_straight and s_alpha <= best.alpha and not best.stop.startswith("time budget"):
        # the bend stopped (a limit) before straight bars would; (out of time, it resumes)
        at = np.flatnonzero(alphas >= s_alpha)  # (the last whole step it passes)
        best = Result(ch.X0.copy(), s_alpha, int(at[-1]) if len(at) else -1, s_alpha,
                      f"{best.stop}; straight bars reach further: kept straight", best.history,
                      kept_straight=True)
    best.straight_alpha = s_alpha
    return ch, best


def contraction_ratios(ch, linkage, res):
    """(straight, bent): particle bounding-box volume at the reached alpha over alpha_max."""
    a_max = float(linkage.alpha_range[1])
    straight = bbox_volume(ch, linkage, ch.X0, res.straight_alpha) / \
        bbox_volume(ch, linkage, ch.X0, a_max)
    bent = bbox_volume(ch, linkage, res.X, res.alpha) / bbox_volume(ch, linkage, res.X, a_max)
    return straight, bent


def bent_linkage(linkage, hw, ch, res, steps, offset, chirality, budget, elapsed,
                 interrupted=False):
    """``linkage`` with the bend's polylines and its record (``deform`` in linkage.json).

    Parameters
    ----------
    ch, res : Chains, Result
        What :func:`deform` returned.
    steps : int
    offset, chirality : (B,) float or None, (T,) int or None
        The layers the chains were bent on (None: the unit planes).
    budget : float or None, s
    elapsed : float, s
    """
    out = linkage
    straight_kit = out.extra.get("kit_contraction_ratio")  # design's model, straight bars
    # kept straight: no polylines, so that the kit is the straight design's (its claim
    # from the capsules, with the hubs' exemptions), not bent bars that happen to be straight
    out.polylines = {} if res.kept_straight else polylines(ch, res.X)
    r_straight, r_bent = contraction_ratios(ch, linkage, res)
    if not res.kept_straight and straight_kit is not None:
        # the bent kit's prediction: the parts' box where the bend got to (a bend moves
        # bars a few mm, never a joint), not the straight design's
        from linkcad.collision.thick_parts import JointModel, parts_ratio

        out.extra["kit_contraction_ratio"] = parts_ratio(out, JointModel.following(out, hw),
                                                         float(res.alpha))
    dev = deviation(ch, res.X)  # per chain; a bar's two arms are chains 2b, 2b + 1
    out.extra.update({
        "profile": {"width": hw.bar_width, "thickness": hw.bar_thickness},
        "joint_radius": hw.joint_radius,
        "thick_collision_alpha": res.straight_alpha,
        "straight_contraction_ratio": r_straight,
        "deformed_alpha": res.alpha,
        "deformed_contraction_ratio": r_bent,
        "straight_kit_contraction_ratio": straight_kit,
        "deform": {"steps": steps, "segments": ch.X0.shape[1] - 1, "stop": res.stop,
                   "kept_straight": bool(res.kept_straight),
                   "layers": offset is not None,
                   "chirality": None if chirality is None else [int(c) for c in chirality],
                   "time_budget_s": budget,
                   "max_deviation_mm": float(dev.max()),
                   "per_bar_max_deviation_mm": dev.reshape(-1, 2).max(axis=1).round(4).tolist(),
                   "elapsed_s": round(elapsed, 2),
                   "interrupted": interrupted},
    })
    return out
