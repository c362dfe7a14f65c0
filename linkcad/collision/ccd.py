"""Closed-form continuous collision detection (paper 5.1) and the objective.

Bars are zero-thickness arms (endpoint-to-hinge segments). Relative to the
centre, every point moves as ``alpha x + s y`` with ``s = sqrt(1 - alpha^2)``
(hinges: y = 0). With both hinges as e1, e3 the coplanarity determinant is
``alpha s^2 (b3 t^2 + b2 t + b1)`` with ``t = alpha / s = cot(theta / 2)``: a
quadratic in t, solved without squaring, so there are no spurious roots. A
root counts only if the two segments really meet there: both line
parameters in ``[-PARAM_TOL, 1 + PARAM_TOL]`` and the lines within
``DIST_TOL x size``.

Degenerate cases:

- pairs coplanar for every alpha (all |b| <= PLANE_TOL x size^3; e.g. two
  graph edges in one symmetry plane) are solved in-plane: the four
  orientation tests are quadratics in t too; their roots split (0, 1) into
  pieces on which the segments either cross or not;
- nearly planar pairs (all |b| <= NEAR_PLANE_TOL x size^3, e.g.
  mirror-image arms of a symmetric design, coplanar only to the design's
  precision) get both: their roots and the in-plane solve (each verifies
  its hits in 3D, so the union invents none);
- parallel or collinear arms at a root: collinear overlap test;
- double roots (touching) and b3 = 0 (linear) come out of the stable
  quadratic formula.

Pairs that never count: arms of one bar or one scissor unit (they share the
hinge); arms sharing an endpoint joint (same track and side); arms of the two
units of one graph edge (coplanar, layered apart in fabrication). The
search range is ``[alpha_min, alpha_max)``: alpha_max itself is excluded, and
so is alpha = 0, where every hinge meets the centre (with the tolerances,
every alpha <= ALPHA_COLLAPSE = 1e-9 is that collapse, not a collision).
"""

import numpy as np

from . import ccd_kernels as kernels
from .broadphase import alpha_grid

PARAM_TOL = 1e-9
DIST_TOL = 1e-7
PLANE_TOL = 1e-11
# symmetric designs are solved to ~1e-9 x size, so mirror-image arms (coplanar
# for every alpha in theory) come out at |b| ~ 1e-10 x size^3: their polynomial
# is noise and its roots missed the in-plane crossing (torus 6x4, M3 joints,
# alpha 0.7256); pairs up to this get the roots and the in-plane solve
NEAR_PLANE_TOL = 1e-8
ALPHA_COLLAPSE = 1e-9
INTERVALS = 16
# boxes are inflated by DRIFT x size beyond the tolerance, so that arms moved
# less than that (summed over updates) keep their boxes and their candidate
# pairs: after a node move that re-solves every track by ~1e-5 x size, an
# update solves the known pairs again instead of searching afresh
DRIFT = 1e-3
RESULT_CAP = 1024  # first size of the kernels' result buffers (they grow 4x)
_TOLS = np.array([DIST_TOL, PARAM_TOL, PLANE_TOL, ALPHA_COLLAPSE,  # as the kernels take them
                  NEAR_PLANE_TOL])


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def arm_coordinates(linkage):
    """Per arm: hinge x, endpoint x and y relative to the centre, (2B, 3) each, mm."""
    arms = linkage.arms()
    c = linkage.center
    hx = linkage.v[arms[:, 2]] - c
    ex = linkage.p[arms[:, 0]] - c
    ey = arms[:, 1, None] * linkage.L[arms[:, 0], None] * linkage.n[arms[:, 0]]
    return hx, ex, ey


def arm_keys(linkage):
    """Per arm: its graph edge and its endpoint joint, (2B,) int each.

    Pairs with equal edge (same unit, or the two units of one edge) or equal
    joint (same track and side) never count.
    """
    arms = linkage.arms()
    edge = linkage.bar_unit[arms[:, 3]] // 2  # units 2e, 2e+1 belong to graph edge e
    return edge, 2 * arms[:, 0] + (arms[:, 1] > 0)


def _closest_params(e1, e2, e3, e4):
    d1, d2, r = e2 - e1, e4 - e3, e1 - e3
    a, e, b = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2)
    c, f = _dot(d1, r), _dot(d2, r)
    den = a * e - b * b
    par = den <= 1e-14 * a * e
    den = np.where(par, 1.0, den)
    sa = (b * f - c * e) / den
    sb = (a * f - b * c) / den
    return sa, sb, par


def segments_meet(e1, e2, e3, e4, size):
    """Do segments [e1, e2] and [e3, e4] meet (within the tolerances)? (...,) bool."""
    sa, sb, par = _closest_params(e1, e2, e3, e4)
    lo, hi = -PARAM_TOL, 1 + PARAM_TOL
    pa = e1 + sa[..., None] * (e2 - e1)
    pb = e3 + sb[..., None] * (e4 - e3)
    hit = (sa >= lo) & (sa <= hi) & (sb >= lo) & (sb <= hi)
    hit &= np.linalg.norm(pa - pb, axis=-1) <= DIST_TOL * size
    if par.any():  # parallel: collinear and overlapping
        d1 = e2 - e1
        a = np.maximum(_dot(d1, d1), 1e-300)
        t3, t4 = _dot(e3 - e1, d1) / a, _dot(e4 - e1, d1) / a
        foot = e1 + t3[..., None] * d1
        line = np.linalg.norm(e3 - foot, axis=-1) <= DIST_TOL * size
        overlap = (np.maximum(t3, t4) >= lo) & (np.minimum(t3, t4) <= hi)
        hit = np.where(par, line & overlap, hit)
    return hit


def _positions(hx, ex, ey, alpha):
    s = np.sqrt(np.clip(1 - alpha * alpha, 0, None))[..., None]
    return hx * alpha[..., None], ex * alpha[..., None] + ey * s


def _quadratic_roots(q2, q1, q0):
    """Real roots t >= 0 of q2 t^2 + q1 t + q0, as (P, 2) with NaN for none."""
    disc = q1 * q1 - 4 * q2 * q0
    tiny = 1e-12 * (q1 * q1 + np.abs(4 * q2 * q0))
    double = (disc < 0) & (disc >= -tiny)
    disc = np.where(double, 0.0, disc)
    sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
    q = -0.5 * (q1 + np.where(q1 >= 0, 1.0, -1.0) * sq)
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = np.where(q2 != 0, q / q2, np.where(q1 != 0, -q0 / q1, np.nan))
        r2 = np.where((q2 != 0) & (q != 0), q0 / q, np.nan)
    roots = np.stack([r1, r2], axis=-1)
    return np.where(roots >= 0, roots, np.nan)


def pair_roots(hx, ex, ey, pairs, size):
    """Collision alphas in (0, 1) of each pair, non-planar pairs only.

    Returns
    -------
    alphas : (P, 2) float
        Verified collision alphas, NaN where none.
    planar : (P,) bool
        Pairs coplanar for every alpha (solve with :func:`planar_samples`).
    """
    i, j = pairs[:, 0], pairs[:, 1]
    h1 = hx[i]
    X2, Y2 = ex[i] - h1, ey[i]
    X3 = hx[j] - h1
    X4, Y4 = ex[j] - h1, ey[j]
    c34 = np.cross(X3, X4)
    c3y = np.cross(X3, Y4)
    b3 = _dot(X2, c34)
    b2 = _dot(Y2, c34) + _dot(X2, c3y)
    b1 = _dot(Y2, c3y)
    s3 = size ** 3
    planar = (np.abs(b3) <= PLANE_TOL * s3) & (np.abs(b2) <= PLANE_TOL * s3) & \
             (np.abs(b1) <= PLANE_TOL * s3)
    t = _quadratic_roots(b3, b2, b1)
    alpha = t / np.sqrt(1 + t * t)
    alpha = np.where(np.isinf(t), np.nan, alpha)
    out = np.full(alpha.shape, np.nan)
    for k in range(2):
        a = alpha[:, k]
        ok = np.isfinite(a) & (a > ALPHA_COLLAPSE) & (a < 1) & ~planar
        if ok.any():
            idx = np.flatnonzero(ok)
            ii, jj = i[idx], j[idx]
            ak = a[idx]
            H1, E1 = _positions(hx[ii], ex[ii], ey[ii], ak)
            H2, E2 = _positions(hx[jj], ex[jj], ey[jj], ak)
            hit = segments_meet(H1, E1, H2, E2, size)
            out[idx[hit], k] = ak[hit]
    return out, planar


def planar_samples(hx, ex, ey, pairs, size):
    """In-plane solve for pairs that are coplanar for every alpha.

    The four orientation tests (each endpoint against the other segment's
    line) are quadratics in t; between consecutive roots the answer "the
    segments meet" is constant, so testing at every root and at the
    midpoints between them decides it everywhere in (0, 1).

    Returns
    -------
    alpha : (K, 19) float
        Sorted test alphas (roots, midpoints, the ends 0+ and 1-).
    hit : (K, 19) bool
        Whether the segments meet there; consecutive hits are a hit interval.
    """
    i, j = pairs[:, 0], pairs[:, 1]
    P = {"e1": (hx[i], 0 * hx[i]), "e2": (ex[i], ey[i]),
         "e3": (hx[j], 0 * hx[j]), "e4": (ex[j], ey[j])}
    H1, E1 = _positions(hx[i], ex[i], ey[i], np.full(len(i), 0.5))
    H2, E2 = _positions(hx[j], ex[j], ey[j], np.full(len(i), 0.5))
    cands = [np.cross(E1 - H1, E2 - H2), np.cross(E1 - H1, H2 - H1), np.cross(E1 - H1, E2 - H1),
             np.cross(E2 - H2, H1 - H2)]
    N = cands[0]
    for c in cands[1:]:  # first usable normal of the common plane
        weak = np.linalg.norm(N, axis=1) < 1e-9 * size * size
        N = np.where(weak[:, None], c, N)
    roots = [np.full((len(i), 1), ALPHA_COLLAPSE), np.full((len(i), 1), 1 - 1e-12)]
    for p, q, r in (("e1", "e2", "e3"), ("e1", "e2", "e4"), ("e3", "e4", "e1"),
                    ("e3", "e4", "e2")):
        A, B = P[q][0] - P[p][0], P[q][1] - P[p][1]
        C, D = P[r][0] - P[p][0], P[r][1] - P[p][1]
        t = _quadratic_roots(_dot(N, np.cross(A, C)),
                             _dot(N, np.cross(A, D) + np.cross(B, C)), _dot(N, np.cross(B, D)))
        a = t / np.sqrt(1 + t * t)
        roots.append(np.where((a > ALPHA_COLLAPSE) & (a < 1 - 1e-12), a, np.nan))
    r = np.sort(np.concatenate(roots, axis=1), axis=1)  # NaN last
    r = np.where(np.isnan(r), 1 - 1e-12, r)
    mids = 0.5 * (r[:, 1:] + r[:, :-1])
    alpha = np.sort(np.concatenate([r, mids], axis=1), axis=1)
    K, S = alpha.shape
    rep = lambda x: np.repeat(x, S, axis=0)  # noqa: E731
    H1, E1 = _positions(rep(hx[i]), rep(ex[i]), rep(ey[i]), alpha.ravel())
    H2, E2 = _positions(rep(hx[j]), rep(ex[j]), rep(ey[j]), alpha.ravel())
    hit = segments_meet(H1, E1, H2, E2, size).reshape(K, S)
    # the 0+ end sample is the collapse onto the centre (alpha = 0 is excluded):
    # every arm is there within tolerance, which says nothing about the pair
    hit[:, 0] = False
    # the 1- end samples: the two endpoints of a track meet at alpha = 1
    # (excluded) and are within tolerance just below it, so the end decides
    # nothing; no root lies above the last sample below it, so that one's
    # answer holds up to the end
    top = alpha >= 1 - 1e-12
    below = hit[np.arange(K), (~top).sum(axis=1) - 1]
    hit = np.where(top, below[:, None], hit)
    return alpha, hit


def _planar_earliest(alpha, hit, lo, hi):
    """Per row: largest alpha in [lo, hi) inside a hit interval (-inf if none).

    The numpy reference of the planar part of :func:`linkcad.ccd_kernels.known`
    (the tests hold the kernel to it).
    """
    pt = np.where(hit & (alpha >= lo) & (alpha < hi), alpha, -np.inf).max(axis=1, initial=-np.inf)
    span = hit[:, :-1] & hit[:, 1:] & (alpha[:, 1:] >= lo) & (alpha[:, :-1] < hi)
    sv = np.where(span, np.minimum(alpha[:, 1:], hi), -np.inf).max(axis=1, initial=-np.inf)
    # a value equal to hi is excluded (half-open range); just below it counts
    sv = np.where(sv >= hi, np.nextafter(hi, -np.inf), sv)
    return np.maximum(pt, sv)


class CollisionDetector:
    """Earliest collision of a linkage, searched lazily from the expanded end.

    Parameters
    ----------
    linkage : linkcad.linkage.Linkage
    intervals : int
        Broad-phase intervals (uniform in theta) over the whole motion, theta in
        [0, pi]; a narrower range gets proportionally fewer, at least one: over
        a short range the boxes barely grow, and every interval costs a sweep.

    Notes
    -----
    The search walks the intervals from alpha_max down; in each, a sort and
    sweep over the arms' swept boxes yields the pairs to solve, and it stops
    at the first interval that holds a collision. Every solved pair's
    verified roots are kept, so the invariant is: every collision in
    ``[floor, alpha_max)`` is known. :meth:`update` re-solves only the pairs
    of arms that moved (one node moved, one L changed) against every arm
    whose box they meet in one searched interval (the boxes over all of them
    are a first test), which keeps the invariant; when nearly all arms moved
    it searches afresh. Boxes carry a slack of ``DRIFT x size``: an arm whose
    moves since its boxes were made add up to less keeps its boxes, so its
    candidate pairs are the pairs it has solved, and only those are solved
    again (a node move that re-solves every track nudges most arms by
    ~1e-5 x size). A query whose answer lies below the floor walks on down.
    """

    def __init__(self, linkage, intervals=INTERVALS):
        self.n_arms = 2 * linkage.n_bars
        self.intervals = int(intervals)
        self.full(linkage)

    # -- state -------------------------------------------------------------
    def full(self, linkage, search_range=None):
        """Forget everything and search ``linkage`` afresh."""
        self._set(linkage)
        lo, hi = search_range or self.range
        self.search_range = (float(lo), float(hi))
        span = np.arccos(max(lo, 0.0)) - np.arccos(min(hi, 1.0))  # theta / 2
        self.grid = alpha_grid(lo, hi, max(1, int(np.ceil(self.intervals * span / (np.pi / 2)
                                                         - 1e-9))))
        self.level = 0  # all collisions in [grid[level], hi) are known
        # pairs solved (symmetric); rows padded to whole uint64 words (see _words)
        self._done = np.zeros((self.n_arms, -(-self.n_arms // 8) * 8), bool)
        self._slack = DRIFT * self.size
        self._drift = np.zeros(self.n_arms)  # bound on each arm's move since its boxes
        self._hit_code = np.zeros(0, np.int64)
        self._hit_alpha = np.zeros(0)
        self._pl_code = np.zeros(0, np.int64)
        self._pl_alpha = np.zeros((0, 19))
        self._pl_hit = np.zeros((0, 19), bool)
        # the arms' boxes over [floor, alpha_max] and over each searched interval,
        # (A, 3) and (A, level, 3) each, for update; never written in place, so
        # copies of this detector can share them
        self._union = None
        self._lv_lo = self._lv_hi = np.zeros((self.n_arms, 0, 3))
        return self

    def _set(self, linkage):
        """Take the linkage's arms (coordinates and never-count keys) and size."""
        self.linkage = linkage
        self.range = tuple(float(a) for a in linkage.alpha_range)
        A = 2 * linkage.n_bars
        self.hx, self.ex, self.ey = np.empty((A, 3)), np.empty((A, 3)), np.empty((A, 3))
        self._edge, self._joint = np.empty(A, np.int64), np.empty(A, np.int64)
        self.size = kernels.arm_state_into(
            linkage.p, linkage.n, linkage.L, linkage.v, linkage.center, linkage.bar_ends,
            linkage.bar_hinge, linkage.bar_unit, self.hx, self.ex, self.ey, self._edge,
            self._joint)
        self.tol = DIST_TOL * self.size

    @property
    def floor(self):
        return float(self.grid[self.level])

    def _solve(self, kernel, *args):
        """Run a sweep kernel into result buffers, growing them until it completes
        (it resumes where it stopped: solved pairs are marked done); keep the results."""
        cap = RESULT_CAP
        while True:
            hc, ha, pc = np.empty(cap, np.int64), np.empty(cap), np.empty(cap // 4, np.int64)
            nh, npl, complete = kernel(*args, hc, ha, pc)
            self._add(hc[:nh], ha[:nh], pc[:npl])
            if complete:
                return
            cap *= 4

    def _add(self, code, alpha, planar):
        """Keep the kernels' verified roots and solve their planar pairs."""
        if len(code):
            self._hit_code = np.r_[self._hit_code, code]
            self._hit_alpha = np.r_[self._hit_alpha, alpha]
        if len(planar):
            pairs = np.column_stack(divmod(planar, self.n_arms))
            a, h = kernels.planar_solve(self.hx, self.ex, self.ey, pairs, self.size, _TOLS)
            self._pl_code = np.r_[self._pl_code, planar]
            self._pl_alpha = np.vstack([self._pl_alpha, a])
            self._pl_hit = np.vstack([self._pl_hit, h])

    def _boxes(self, grid, arms):
        """Inflated boxes of ``arms`` over each interval of ``grid``, (len(arms), K, 3) x 2."""
        shape = (len(arms), len(grid) - 1, 3)
        lo, hi = np.empty(shape), np.empty(shape)
        kernels.swept_boxes_into(self.hx, self.ex, self.ey, arms, grid, self.tol + self._slack,
                                 lo, hi)
        return lo, hi

    def _descend(self):
        """Search the next interval down for all pairs."""
        k = self.level
        lo, hi = self._boxes(self.grid[k:k + 2], np.arange(self.n_arms))
        lo, hi = lo[:, 0], hi[:, 0]
        self._solve(kernels.sweep_solve, self.hx, self.ex, self.ey, lo, hi, self._edge,
                    self._joint, self._done, self.size, _TOLS)
        self._lv_lo = np.concatenate([self._lv_lo, lo[:, None]], axis=1)
        self._lv_hi = np.concatenate([self._lv_hi, hi[:, None]], axis=1)
        if k:
            lo, hi = np.minimum(lo, self._union[0]), np.maximum(hi, self._union[1])
        self._union = (lo, hi)
        self.level += 1

    def copy(self):
        """An independent detector with the same cache (for trial updates)."""
        new = object.__new__(CollisionDetector)
        new.__dict__.update(self.__dict__)
        new._done = self._done.copy()
        return new

    def update(self, linkage):
        """Re-evaluate after a change of geometry (same topology).

        An arm whose moves since its boxes were made add up to less than the
        boxes' slack keeps them, and with them its candidate pairs: its done
        pairs are solved again. Other moved arms get new boxes and are
        searched against every arm.
        """
        lo, hi = (float(a) for a in linkage.alpha_range)
        if lo < self.search_range[0] or hi > self.search_range[1]:
            return self.full(linkage, (min(lo, self.search_range[0]), max(hi, self.search_range[1])))
        old = (self.hx, self.ex, self.ey, self._edge, self._joint, self.size)
        # an arm can change endpoint side when a track's direction turns (build_linkage
        # picks the side by sense): its never-count pairs change with it
        self._set(linkage)
        keys = (old[3] != self._edge) | (old[4] != self._joint)
        moved, step = np.empty(self.n_arms, bool), np.empty(self.n_arms)
        if not kernels.arm_moves(*old[:3], self.hx, self.ex, self.ey, keys, moved, step):
            return self
        m = np.flatnonzero(moved)
        # how far any point of the arm moved at any alpha, plus the change of the
        # tolerance the boxes are inflated by
        drift = self._drift[m] + step[m] + DIST_TOL * abs(self.size - old[5])
        fresh = keys[m] | (drift > self._slack)
        big, small = m[fresh], m[~fresh]
        if 3 * len(big) > 2 * self.n_arms:  # nearly all arms moved far: the sweep is cheaper
            return self.full(linkage, self.search_range)  # (keys already set)
        A = self.n_arms
        gone = lambda c: moved[c // A] | moved[c % A]  # noqa: E731
        keep = ~gone(self._hit_code)
        self._hit_code, self._hit_alpha = self._hit_code[keep], self._hit_alpha[keep]
        keep = ~gone(self._pl_code)
        self._pl_code, self._pl_alpha, self._pl_hit = (
            self._pl_code[keep], self._pl_alpha[keep], self._pl_hit[keep])
        self._drift = self._drift.copy()  # copy on write
        self._drift[small] = drift[~fresh]
        self._drift[big] = 0.0
        kernels.clear_arms(self._done, self._words(), big)
        if self.level == 0:
            return self
        if len(small):
            fresh_mask = np.zeros(A, bool)
            fresh_mask[big] = True
            self._solve_done(small, fresh_mask)
        if not len(big):
            return self
        # the far-moved arms' pairs that can meet above the floor: their boxes
        # over every searched interval keep the invariant
        nlo, nhi = self._boxes(self.grid[:self.level + 1], big)
        # copy on write: copies of this detector share the arrays
        llo, lhi = self._lv_lo.copy(), self._lv_hi.copy()
        llo[big], lhi[big] = nlo, nhi
        ulo, uhi = self._union[0].copy(), self._union[1].copy()
        blo, bhi = np.empty((len(big), 3)), np.empty((len(big), 3))
        kernels.box_union(nlo, nhi, blo, bhi)
        ulo[big], uhi[big] = blo, bhi
        self._lv_lo, self._lv_hi, self._union = llo, lhi, (ulo, uhi)
        self._solve(kernels.subset_solve, self.hx, self.ex, self.ey, ulo, uhi, llo, lhi, big,
                    self._edge, self._joint, self._done, self.size, _TOLS)
        return self

    def _words(self):
        """The done matrix as uint64 words, 8 pairs each (kernels skip empty words)."""
        return self._done.view(np.uint64)

    def _solve_done(self, rows, skip):
        """Solve again the done pairs of arms ``rows`` (not those with a ``skip`` arm)."""
        cap, start = RESULT_CAP + 2 * self.n_arms, 0
        while start < len(rows):
            hc, ha, pc = np.empty(cap, np.int64), np.empty(cap), np.empty(cap, np.int64)
            nh, npl, start = kernels.done_solve(self.hx, self.ex, self.ey, self._done,
                                                self._words(), rows, skip, start, self.size,
                                                _TOLS, hc, ha, pc)
            self._add(hc[:nh], ha[:nh], pc[:npl])
            cap *= 4

    # -- queries -----------------------------------------------------------
    def _known(self, lo, hi):
        """Largest known collision alpha in [lo, hi) and its pair code (-inf, -1 if none)."""
        best, code = kernels.known(self._hit_alpha, self._hit_code, self._pl_alpha, self._pl_hit,
                                   self._pl_code, float(lo), float(hi))
        return best, int(code)

    def earliest(self, alpha_range=None):
        """Largest colliding alpha in [alpha_min, alpha_max) and its arm pair.

        Returns
        -------
        alpha : float or None
        pair : (int, int) or None
            Arm ids (arm 2b + k is end k of bar b); ties go to the lowest pair.
        """
        lo, hi = self.range if alpha_range is None else (float(a) for a in alpha_range)
        if lo < self.search_range[0] or hi > self.search_range[1]:
            self.full(self.linkage, (min(lo, self.search_range[0]), max(hi, self.search_range[1])))
        best, code = self._known(lo, hi)
        while best < self.floor and self.floor > lo and self.level < len(self.grid) - 1:
            # one interval a sweep: longer sweeps saved little once the kernels were
            # lean, and an interval searched past the answer costs every later
            # update its pairs (near alpha = 0, where all arms crowd the centre,
            # nearly all pairs)
            self._descend()
            best, code = self._known(lo, hi)
        if not np.isfinite(best):
            return None, None
        return float(best), divmod(code, self.n_arms)


def _bars_of(linkage, pair):
    """Bar ids of an arm pair (arm 2b + k is end k of bar b), or None."""
    return None if pair is None else [int(linkage.arms()[a, 3]) for a in pair]


def earliest_collision(linkage):
    """Paper 5.1: the earliest collision as the linkage contracts.

    Returns
    -------
    alpha : float or None
        Largest alpha in [alpha_min, alpha_max) at which two arms meet.
    bars : (int, int) or None
    """
    alpha, pair = CollisionDetector(linkage).earliest()
    bars = _bars_of(linkage, pair)
    return alpha, None if bars is None else tuple(bars)


def contraction(linkage, alpha):
    """Objective: bounding-box volume of all joints at alpha (alpha_min if None), ratio.

    Returns
    -------
    volume : float, mm^3
    ratio : float
        V(alpha) / V(alpha_max).
    """
    lo, hi = linkage.alpha_range
    a = lo if alpha is None else alpha
    v = float(linkage.bbox_volume(a))
    return v, v / float(linkage.bbox_volume(hi))


def evaluate(linkage, detector=None, joints=None):
    """Earliest collision and contraction ratio, written into ``linkage.extra``.

    ``joints`` (a :class:`linkcad.joint_ccd.JointModel`): thick parts that
    meet on their layers end the motion too, where that comes first
    (``kind`` "joints", "joint-bar" or "bar-bar"; ``bars`` are then the two
    bars, ``arms`` None).
    """
    det = detector or CollisionDetector(linkage)
    alpha, pair = det.earliest()
    bars = _bars_of(linkage, pair)
    kind = None if alpha is None else "bars"
    if joints is not None:
        from .joint_ccd import earliest_joint_contact

        a_j, jb, what = earliest_joint_contact(linkage, joints, floor=alpha)
        if a_j is not None and (alpha is None or a_j > alpha):
            alpha, bars, pair, kind = a_j, list(jb), None, what
    vol, ratio = contraction(linkage, alpha)
    linkage.extra["collision"] = {"alpha": alpha, "bars": bars, "kind": kind,
                                  "arms": None if pair is None else list(pair)}
    linkage.extra["contraction_ratio"] = ratio
    linkage.extra["bbox_volume"] = {"expanded": float(linkage.bbox_volume(linkage.alpha_range[1])),
                                    "contracted": vol}
    return alpha, bars, ratio
