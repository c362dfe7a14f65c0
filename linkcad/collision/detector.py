"""The incremental bar CCD (paper 5.1): a cache of every pair's verified roots.

The closed-form pair solve and its tolerances are in :mod:`linkcad.collision.ccd`;
the compiled kernels in :mod:`linkcad.collision.ccd_kernels` (pairs) and
:mod:`linkcad.collision.sweep_kernels` (broad phase and bookkeeping).
"""

import numpy as np

from linkcad.collision import ccd_kernels, sweep_kernels
from linkcad.collision.broadphase import alpha_grid
from linkcad.collision.ccd import DIST_TOL, INTERVALS, TOLS

# boxes are inflated by DRIFT x size beyond the tolerance, so that arms moved
# less than that (summed over updates) keep their boxes and their candidate
# pairs: after a node move that re-solves every track by ~1e-5 x size, an
# update solves the known pairs again instead of searching afresh
DRIFT = 1e-3


RESULT_CAP = 1024  # first size of the kernels' result buffers (they grow 4x)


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
        self.size = sweep_kernels.arm_state_into(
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
            a, h = ccd_kernels.planar_solve(self.hx, self.ex, self.ey, pairs, self.size, TOLS)
            self._pl_code = np.r_[self._pl_code, planar]
            self._pl_alpha = np.vstack([self._pl_alpha, a])
            self._pl_hit = np.vstack([self._pl_hit, h])

    def _boxes(self, grid, arms):
        """Inflated boxes of ``arms`` over each interval of ``grid``, (len(arms), K, 3) x 2."""
        shape = (len(arms), len(grid) - 1, 3)
        lo, hi = np.empty(shape), np.empty(shape)
        sweep_kernels.swept_boxes_into(self.hx, self.ex, self.ey, arms, grid, self.tol + self._slack,
                                 lo, hi)
        return lo, hi

    def _descend(self):
        """Search the next interval down for all pairs."""
        k = self.level
        lo, hi = self._boxes(self.grid[k:k + 2], np.arange(self.n_arms))
        lo, hi = lo[:, 0], hi[:, 0]
        self._solve(sweep_kernels.sweep_solve, self.hx, self.ex, self.ey, lo, hi, self._edge,
                    self._joint, self._done, self.size, TOLS)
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
        if not sweep_kernels.arm_moves(*old[:3], self.hx, self.ex, self.ey, keys, moved, step):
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
        sweep_kernels.clear_arms(self._done, self._words(), big)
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
        sweep_kernels.box_union(nlo, nhi, blo, bhi)
        ulo[big], uhi[big] = blo, bhi
        self._lv_lo, self._lv_hi, self._union = llo, lhi, (ulo, uhi)
        self._solve(sweep_kernels.subset_solve, self.hx, self.ex, self.ey, ulo, uhi, llo, lhi, big,
                    self._edge, self._joint, self._done, self.size, TOLS)
        return self

    def _words(self):
        """The done matrix as uint64 words, 8 pairs each (kernels skip empty words)."""
        return self._done.view(np.uint64)

    def _solve_done(self, rows, skip):
        """Solve again the done pairs of arms ``rows`` (not those with a ``skip`` arm)."""
        cap, start = RESULT_CAP + 2 * self.n_arms, 0
        while start < len(rows):
            hc, ha, pc = np.empty(cap, np.int64), np.empty(cap), np.empty(cap, np.int64)
            nh, npl, start = sweep_kernels.done_solve(self.hx, self.ex, self.ey, self._done,
                                                self._words(), rows, skip, start, self.size,
                                                TOLS, hc, ha, pc)
            self._add(hc[:nh], ha[:nh], pc[:npl])
            cap *= 4

    # -- queries -----------------------------------------------------------
    def _known(self, lo, hi):
        """Largest known collision alpha in [lo, hi) and its pair code (-inf, -1 if none)."""
        best, code = sweep_kernels.known(self._hit_alpha, self._hit_code, self._pl_alpha, self._pl_hit,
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


def bars_of(linkage, pair):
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
    bars = bars_of(linkage, pair)
    return alpha, None if bars is None else tuple(bars)
