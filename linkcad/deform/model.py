"""Bent bars (paper 5.3): particle chains in the bars' rigid frames, elastic energy
plus collision penalties over contraction steps, solved by sparse least squares.

Each bar arm is a chain of particles from its endpoint joint to its hinge;
the two ends are fixed, the inner particles move in the bar's own frame
(world coordinates at alpha_max; a bar moves rigidly, so a particle at alpha
is ``R_b(alpha) x + t_b(alpha)``, see :func:`linkcad.parts.bar_motion`).

Residuals (all squared in the objective):

- stretching, per segment: ``sqrt(l0) (|e| / l0 - 1)``;
- bending, per inner particle: ``sqrt(alpha_b / (l0_prev + l0_next)) kb`` with
  the discrete curvature binormal ``kb = 2 e0 x e1 / (l0_prev l0_next + e0 . e1)``;
- collision, per particle pair and step: ``sqrt(beta) (1 - d) / sqrt(d)`` for
  ``d < 1`` (that is ``beta f(d)`` with ``f = 1/d + d - 2``), ``d`` the distance
  over 1.1 times the sum of the radii.

Particle radii: inner particles the half thickness of the bar section (the
profile is width x thickness from the hardware preset); end particles the
joint radius. Pairs that never count are those of the CCD (same bar, same
unit, the two units of one edge, arms sharing an endpoint joint).

Layers (paper Fig. 11): each chain sits on its bar's layer, offset along its
unit's plane normal by the kit's stacking rule (:mod:`linkcad.joints`), so
the straight thick bars do not meet where the kit keeps them apart. A bar's
motion turns about that normal, so the offset is carried rigidly.

Bars and joints of one unit (paper Fig. 10b): a unit's two bars lie on
adjacent layers and never meet, but an endpoint joint spans its stack and
can block the other bar. Those pairs (an endpoint particle of one bar, an
inner particle of the other) count with the in-plane distance and the
mechanical rule's reach ``r + width / 2 + clearance``
(:mod:`linkcad.mechanics`): straight bars stop where the mechanical range
ends, and a bent bar can pass around the joint, down to where the unit's
two endpoint joints meet (:func:`linkcad.mechanics.joint_limit`).
"""

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.optimize import least_squares
from scipy.spatial import cKDTree

from .errors import LinkcadError
from .parts import bar_motion

ALPHA_B, BETA, INFLATE = 0.8, 0.2, 1.1


@dataclass
class Limits:
    """When a bend is no longer printable (mm, 1/mm)."""

    max_deviation: float = 3.0  # from the straight arm
    max_curvature: float = 1.0 / 30.0  # 1 / smallest bend radius


@dataclass
class Chains:
    """Particle chains of a linkage.

    Attributes
    ----------
    X0 : (C, m + 1, 3) float, mm
        Rest (straight) particles, world at alpha_max; chain 2b + k runs from
        bar b's end k to its hinge.
    radius : (C, m + 1) float, mm
    arm : (C, 4) int
        (track, side, bar, unit) of each chain.
    """

    X0: np.ndarray
    radius: np.ndarray
    arm: np.ndarray
    edge: np.ndarray
    alpha_max: float
    offset: np.ndarray = None  # (C, 3) mm: the chain's layer offset (in X0)
    normal: np.ndarray = None  # (C, 3): its unit's plane normal (world, fixed)
    unit_reach: float = 0.0  # mm: joint-to-other-bar reach in a unit (0: not counted)
    unit_pairs: np.ndarray = None  # (n, 2) flat particle ids of those pairs

    @property
    def n_free(self):
        return self.X0.shape[0] * (self.X0.shape[1] - 2)


def make_chains(linkage, hw, segments=None, bar_offset=None):
    """Straight chains, ``segments`` per arm (default: particles no further apart than
    their radius along the longest arm, so each chain is a closed tube).

    Parameters
    ----------
    bar_offset : (B, 3) float, mm, or None
        Each bar's layer offset (along its unit's plane normal); None: all on
        their unit planes.
    """
    a = float(linkage.alpha_range[1])
    pts = linkage.bar_points(a)
    if segments is None:
        longest = max(np.linalg.norm(pts[:, 0] - pts[:, 1], axis=1).max(),
                      np.linalg.norm(pts[:, 2] - pts[:, 1], axis=1).max())
        segments = max(4, int(np.ceil(longest / (hw.bar_thickness / 2))))
    s = np.linspace(0.0, 1.0, segments + 1)[None, :, None]
    starts = np.stack([pts[:, 0], pts[:, 2]], axis=1).reshape(-1, 3)
    hinge = np.repeat(pts[:, 1], 2, axis=0)
    X0 = starts[:, None] + s * (hinge - starts)[:, None]
    radius = np.full(X0.shape[:2], hw.bar_thickness / 2)
    radius[:, [0, -1]] = hw.joint_radius
    b = np.repeat(np.arange(linkage.n_bars), 2)
    ends = linkage.bar_ends.reshape(-1, 2)
    arm = np.column_stack([ends, b, linkage.bar_unit[b]])
    off = np.zeros((len(b), 3)) if bar_offset is None else np.asarray(bar_offset, float)[b]
    ch = Chains(X0 + off[:, None], radius, arm, arm[:, 3] // 2, a, offset=off,
                normal=linkage.plane_normal[arm[:, 3]],
                unit_reach=hw.joint_radius + hw.bar_width / 2 + hw.clearance)
    ch.unit_pairs = _unit_pairs(ch)
    return ch


def _unit_pairs(ch):
    """Endpoint particle of each chain against the inner particles of the other bar of
    its unit, (n, 2) flat ids (chains 2b, 2b + 1 are bar b; bars of a unit differ)."""
    C, P = ch.X0.shape[:2]
    out = []
    inner = np.arange(1, P - 1)
    for c in range(C):
        others = np.flatnonzero((ch.arm[:, 3] == ch.arm[c, 3]) & (ch.arm[:, 2] != ch.arm[c, 2]))
        for o in others:
            out.append(np.column_stack([np.full(len(inner), c * P), o * P + inner]))
    return np.concatenate(out) if out else np.zeros((0, 2), int)


def pair_reach(ch, i, j):
    """Uninflated contact distance of particle pairs (flat ids), and which are
    joint-to-bar pairs inside one unit (measured in the unit's plane)."""
    P = ch.X0.shape[1]
    rad = ch.radius.ravel()
    same = ch.arm[i // P, 3] == ch.arm[j // P, 3]
    return np.where(same, ch.unit_reach, rad[i] + rad[j]), same


def _pair_diff(ch, flat, i, j, same):
    """Particle differences, in-plane for the pairs inside one unit."""
    diff = flat[i] - flat[j]
    if same.any():
        n = ch.normal[i[same] // ch.X0.shape[1]]
        diff[same] -= np.sum(diff[same] * n, axis=1)[:, None] * n
    return diff


def never_count(ch, ci, cj):
    """Chain pairs (arrays) that never count: same bar/unit/edge or a shared endpoint."""
    A, B = ch.arm[ci], ch.arm[cj]
    return (A[:, 2] == B[:, 2]) | (A[:, 3] == B[:, 3]) | (ch.edge[ci] == ch.edge[cj]) | \
        ((A[:, 0] == B[:, 0]) & (A[:, 1] == B[:, 1]))


def unpack(ch, z, active=None, base=None):
    """Particles (C, P, 3) from the free variables ``z`` of the ``active`` chains
    (default all); the other chains as in ``base`` (default straight)."""
    X = (ch.X0 if base is None else base).copy()
    rows = slice(None) if active is None else active
    X[rows, 1:-1] = z.reshape(len(X) if active is None else len(active), -1, 3)
    return X


def _free_index(ch, active=None):
    """Variable index of (chain, particle) or -1 for fixed ends and chains not in
    ``active`` (default all), (C, m + 1)."""
    C, P = ch.X0.shape[:2]
    active = np.arange(C) if active is None else np.asarray(active)
    idx = -np.ones((C, P), int)
    idx[active, 1:-1] = np.arange(len(active) * (P - 2)).reshape(len(active), P - 2)
    return idx


def _n_vars(ch, active):
    C, P = ch.X0.shape[:2]
    return 3 * (P - 2) * (C if active is None else len(active))


def active_chains(ch, X, terms):
    """Chains the solve must move: those in a collision term, and those bent.

    Chains interact only through collision terms, so any other chain's
    optimum is its rest shape, where it stays (the solve then costs what the
    contacts cost, not what the linkage's size does).
    """
    P = ch.X0.shape[1]
    ids = [np.asarray(p).ravel() // P for p, _ in terms]
    bent = np.flatnonzero(np.any(X != ch.X0, axis=(1, 2)))
    return np.unique(np.concatenate(ids + [bent]).astype(int))


def layer_offsets(linkage, hw):
    """Each bar's layer offset from the kit's stacking rule, (B, 3) float, mm.

    Returns
    -------
    offset : (B, 3) float, mm
    chirality : (T,) float
        The node chirality used (:func:`linkcad.joints.first_stacking`: the
        recorded layers, counter-clockwise everywhere, else max-cut).

    Raises
    ------
    LinkcadError
        When the stacking rule cannot clear a node's hubs with either choice
        (the kit could not be built either).
    """
    from .joints import first_stacking

    st, chi = first_stacking(linkage, hw)
    return st.bar_z[:, None] * linkage.plane_normal[linkage.bar_unit], chi


def layers_or_planes(linkage, hw):
    """:func:`layer_offsets`, or (None, None) and the reason when the kit cannot
    stack the linkage (the bars are then bent on their unit planes)."""
    try:
        return (*layer_offsets(linkage, hw), None)
    except LinkcadError as e:
        return None, None, str(e)


# -- elastic residuals ----------------------------------------------------------
def elastic(ch, X, active=None):
    """Stretching and bending residuals of the ``active`` chains (default all) and
    their sparse Jacobian w.r.t. those chains' free particles."""
    idx = _free_index(ch, active)
    if active is not None:
        X0, X, idx = ch.X0[active], X[active], idx[active]
    else:
        X0 = ch.X0
    C, P = X.shape[:2]
    l0 = np.linalg.norm(np.diff(X0, axis=1), axis=2)  # (C, P-1)
    e = np.diff(X, axis=1)
    le = np.linalg.norm(e, axis=2)
    rs = np.sqrt(l0) * (le / l0 - 1.0)  # (C, P-1)
    rows, cols, vals = [], [], []
    g = (np.sqrt(l0) / l0 / le)[..., None] * e  # d rs / d x_{i+1}
    nrs = C * (P - 1)
    r_id = np.arange(nrs).reshape(C, P - 1)
    for which, sign in ((slice(1, None), 1.0), (slice(None, -1), -1.0)):
        vi = idx[:, which]
        ok = vi >= 0
        for k in range(3):
            rows.append(r_id[ok])
            cols.append(3 * vi[ok] + k)
            vals.append(sign * g[..., k][ok])
    # bending at inner particles i (segments i-1, i)
    a, b = e[:, :-1], e[:, 1:]
    la0, lb0 = l0[:, :-1], l0[:, 1:]
    D = la0 * lb0 + np.sum(a * b, axis=2)
    N = np.cross(a, b)
    w = np.sqrt(ALPHA_B / (la0 + lb0))
    kb = 2 * N / D[..., None]
    rb = (w[..., None] * kb).reshape(C, P - 2, 3)
    base = nrs + 3 * np.arange(C * (P - 2)).reshape(C, P - 2)

    def skew(v):
        z = np.zeros(v.shape[:-1])
        return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                         np.stack([v[..., 2], z, -v[..., 0]], -1),
                         np.stack([-v[..., 1], v[..., 0], z], -1)], -2)

    Dn = D[..., None, None]
    dka = 2 * (-skew(b) / Dn - N[..., :, None] * b[..., None, :] / Dn ** 2)
    dkb = 2 * (skew(a) / Dn - N[..., :, None] * a[..., None, :] / Dn ** 2)
    Wn = w[..., None, None]
    # a = x_i - x_{i-1}, b = x_{i+1} - x_i
    for J, off in ((-Wn * dka, 0), (Wn * (dka - dkb), 1), (Wn * dkb, 2)):
        vi = idx[:, off:off + P - 2]
        ok = vi >= 0
        for r in range(3):
            for k in range(3):
                rows.append((base + r)[ok])
                cols.append(3 * vi[ok] + k)
                vals.append(J[..., r, k][ok])
    res = np.concatenate([rs.ravel(), rb.ravel()])
    Jm = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(len(res), _n_vars(ch, active)))
    return res, Jm


# -- collision residuals --------------------------------------------------------
def posed(ch, X, motion):
    """Particles at a pose: motion (B, 4, 4) of the bars, X (C, P, 3) -> (C, P, 3)."""
    M = motion[ch.arm[:, 2]]
    return np.einsum("cij,cpj->cpi", M[:, :3, :3], X) + M[:, None, :3, 3]


def candidate_pairs(ch, Xa, reach=1.5):
    """Particle pairs (flat ids) closer than ``reach`` x inflated radii sum at a pose."""
    C, P = Xa.shape[:2]
    flat = Xa.reshape(-1, 3)
    rad = ch.radius.ravel()
    tree = cKDTree(flat)
    pairs = tree.query_pairs(reach * INFLATE * 2 * rad.max(), output_type="ndarray")
    pairs = pairs.reshape(-1, 2)
    ci, cj = pairs[:, 0] // P, pairs[:, 1] // P
    keep = ~never_count(ch, ci, cj)
    pairs = pairs[keep]
    d = np.linalg.norm(flat[pairs[:, 0]] - flat[pairs[:, 1]], axis=1)
    pairs = pairs[d < reach * INFLATE * (rad[pairs[:, 0]] + rad[pairs[:, 1]])]
    if ch.unit_reach > 0 and ch.unit_pairs is not None and len(ch.unit_pairs):
        up = ch.unit_pairs
        same = np.ones(len(up), bool)
        d = np.linalg.norm(_pair_diff(ch, flat, up[:, 0], up[:, 1], same), axis=1)
        pairs = np.concatenate([pairs, up[d < reach * INFLATE * ch.unit_reach]])
    return pairs


def collision(ch, X, terms, active=None):
    """Collision residuals and Jacobian for terms [(pairs (n, 2), bar motions (B, 4, 4))],
    w.r.t. the free particles of the ``active`` chains (default all)."""
    C, P = X.shape[:2]
    idx = _free_index(ch, active).ravel()
    nv = _n_vars(ch, active)
    res, rows, cols, vals = [], [], [], []
    start = 0
    for pairs, M in terms:
        Xa = posed(ch, X, M).reshape(-1, 3)
        Rb = M[ch.arm[:, 2]][:, :3, :3]
        i, j = pairs[:, 0], pairs[:, 1]
        reach, same = pair_reach(ch, i, j)
        # in-plane pairs: the projection commutes with the bars' turns about the
        # normal, so the gradient below (R^T u, u in the plane) holds for both
        diff = _pair_diff(ch, Xa, i, j, same)
        dist = np.linalg.norm(diff, axis=1)
        rho = INFLATE * reach
        d = np.maximum(dist / rho, 1e-9)
        active = d < 1.0
        r = np.where(active, np.sqrt(BETA) * (1 - d) / np.sqrt(d), 0.0)
        dg = np.where(active, -np.sqrt(BETA) * (1 + d) / (2 * d ** 1.5), 0.0)
        u = diff / np.maximum(dist, 1e-300)[:, None]
        rid = start + np.arange(len(pairs))
        for side, sgn in ((i, 1.0), (j, -1.0)):
            R = Rb[side // P]
            grad = sgn * (dg / rho)[:, None] * np.einsum("nji,nj->ni", R, u)  # R^T u
            v = idx[side]
            ok = (v >= 0) & active
            for k in range(3):
                rows.append(rid[ok])
                cols.append(3 * v[ok] + k)
                vals.append(grad[ok, k])
        res.append(r)
        start += len(pairs)
    n = start
    res = np.concatenate(res) if res else np.zeros(0)
    if not rows:
        return res, sp.csr_matrix((n, nv))
    return res, sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                      np.concatenate(cols))),
                              shape=(n, nv))


def residuals(ch, z, terms, active=None, base=None):
    """All residuals and the Jacobian at the ``active`` chains' variables ``z``."""
    X = unpack(ch, z, active, base)
    r1, J1 = elastic(ch, X, active)
    r2, J2 = collision(ch, X, terms, active)
    return np.concatenate([r1, r2]), sp.vstack([J1, J2]).tocsr()


# -- checks -----------------------------------------------------------------------
def deviation(ch, X):
    """Per chain: largest distance of a particle from its straight arm, mm."""
    a, b = ch.X0[:, :1], ch.X0[:, -1:]
    ab = b - a
    t = np.clip(np.sum((X - a) * ab, axis=2) / np.sum(ab * ab, axis=2), 0, 1)
    return np.linalg.norm(X - a - t[..., None] * ab, axis=2).max(axis=1)


def curvature(ch, X):
    """Per chain: largest discrete curvature |kb| / (mean rest segment), 1/mm."""
    e = np.diff(X, axis=1)
    l0 = np.linalg.norm(np.diff(ch.X0, axis=1), axis=2)
    a, b = e[:, :-1], e[:, 1:]
    kb = 2 * np.linalg.norm(np.cross(a, b), axis=2) / (l0[:, :-1] * l0[:, 1:] +
                                                         np.sum(a * b, axis=2))
    return (kb / (0.5 * (l0[:, :-1] + l0[:, 1:]))).max(axis=1)


def overlaps(ch, Xa):
    """Particle pairs that count and overlap (uninflated radii) at a pose."""
    pairs = candidate_pairs(ch, Xa, reach=1.0 / INFLATE)
    if len(pairs) == 0:
        return pairs
    i, j = pairs[:, 0], pairs[:, 1]
    reach, same = pair_reach(ch, i, j)
    d = np.linalg.norm(_pair_diff(ch, Xa.reshape(-1, 3), i, j, same), axis=1)
    return pairs[d < reach - 1e-9]


# -- contraction ------------------------------------------------------------------
@dataclass
class Result:
    X: np.ndarray  # (C, P, 3) world at alpha_max
    alpha: float  # lowest alpha reached without overlaps
    step: int
    straight_alpha: float
    stop: str
    history: list = field(default_factory=list)


def step_alphas(linkage, steps, floor=None):
    """Contraction steps over theta in [0, pi] from alpha_max down to ``floor``
    (default: the mechanical alpha_min)."""
    th = np.linspace(0.0, np.pi, steps + 1)
    a = np.cos(th / 2)
    lo, hi = linkage.alpha_range
    lo = lo if floor is None else floor
    return a[(a <= hi + 1e-15) & (a >= lo - 1e-15)] if np.any(a <= hi) else np.array([hi])


def straight_alpha(ch, linkage, alphas):
    """Lowest step alpha before straight thick bars overlap."""
    last = float(linkage.alpha_range[1])
    for a in alphas:
        M = bar_motion(linkage, ch.alpha_max, a)
        if len(overlaps(ch, posed(ch, ch.X0, M))):
            return last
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
           max_nfev=60, state=None, refine=5, time_budget=None, bar_offset=None, floor=None):
    """Bend bars step by step as the linkage contracts (paper 5.3).

    Parameters
    ----------
    steps : int
        Contraction steps over theta in [0, pi] (those from alpha_max down to
        ``floor`` count).
    bar_offset : (B, 3) float, mm, or None
        The bars' layer offsets (:func:`layer_offsets`); None: on the unit planes.
    floor : float or None
        Lowest alpha to try; default :func:`linkcad.mechanics.joint_limit`
        (bars may bend around the joints that end the mechanical range).
    refine : int
        A step whose overlaps the solve cannot remove is split in theta up to
        ``refine`` times, so contacts are met while they are shallow.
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
                       refine, time_budget, bar_offset, floor)


def _deform(linkage, hw, steps, segments, limits, progress, start, max_nfev, state, refine,
            time_budget, bar_offset, floor):
    deadline = None if time_budget is None else time.monotonic() + time_budget
    limits = limits or Limits()
    ch = make_chains(linkage, hw, segments, bar_offset)
    if floor is None:
        from .mechanics import joint_limit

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
                    joints = int(_joint_pairs(ch, ov).sum())
                    stop = (f"collision at alpha {a:.4f} cannot be removed ({joints} of "
                            f"{len(ov)} overlapping particle pairs are joints on both sides, "
                            "which bending does not move)")
                    break
                depth += 1
                a = float(np.cos(0.5 * (np.arccos(prev) + np.arccos(a))))  # half step in theta
                continue
            dev, cur = deviation(ch, Xn).max(), curvature(ch, Xn).max()
            if dev > limits.max_deviation or cur > limits.max_curvature:
                stop = (f"bend limit at alpha {a:.4f} (deviation {dev:.2f} mm, "
                        f"curvature {cur:.4f} /mm)")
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
    if s_alpha < best.alpha and not best.stop.startswith("time budget"):
        # the bend stopped (a limit) before straight bars would; (out of time, it resumes)
        at = np.flatnonzero(alphas == s_alpha)
        best = Result(ch.X0.copy(), s_alpha, int(at[0]) if len(at) else -1, s_alpha,
                      f"{best.stop}; straight bars reach further: kept straight", best.history)
    best.straight_alpha = s_alpha
    return ch, best


def _joint_pairs(ch, pairs):
    """Which particle pairs are fixed particles (endpoint joints, hinges) on both sides."""
    k = np.asarray(pairs) % ch.X0.shape[1]
    fixed = (k == 0) | (k == ch.X0.shape[1] - 1)
    return fixed[:, 0] & fixed[:, 1]


def bbox_volume(ch, linkage, X, alpha):
    """Bounding-box volume of all particles (with their radii) at alpha, mm^3."""
    Xa = posed(ch, X, bar_motion(linkage, ch.alpha_max, alpha)).reshape(-1, 3)
    r = ch.radius.ravel()[:, None]
    return float(np.prod((Xa + r).max(0) - (Xa - r).min(0)))


def contraction_ratios(ch, linkage, res):
    """(straight, bent): particle bounding-box volume at the reached alpha over alpha_max."""
    a_max = float(linkage.alpha_range[1])
    straight = bbox_volume(ch, linkage, ch.X0, res.straight_alpha) / \
        bbox_volume(ch, linkage, ch.X0, a_max)
    bent = bbox_volume(ch, linkage, res.X, res.alpha) / bbox_volume(ch, linkage, res.X, a_max)
    return straight, bent


def polylines(ch, X):
    """Per bar: end0 ... hinge ... end1 (world at alpha_max), {b: (2m + 1, 3)}."""
    out = {}
    if ch.offset is not None:
        X = X - ch.offset[:, None]  # centrelines: the kit adds its own layer offsets
    for b in range(ch.X0.shape[0] // 2):
        out[b] = np.vstack([X[2 * b], X[2 * b + 1][::-1][1:]])
    return out
