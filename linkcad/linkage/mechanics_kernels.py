"""Compiled clearance margin (numba): the range of motion's inner loop.

The same rule as :func:`linkcad.linkage.mechanics.clearance_margin_reference`, per
unit and angle with no temporaries; the design stage, the editor and the
annealer evaluate it for every unit at hundreds of angles.
"""

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _seg_dist(px, py, ex, ey):
    """Distance from (px, py) to the segment from the origin to (ex, ey)."""
    ee = ex * ex + ey * ey
    t = (px * ex + py * ey) / max(ee, 1e-300)
    t = min(max(t, 0.0), 1.0)
    dx, dy = px - t * ex, py - t * ey
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True, inline="always")
def _margin_one(ax, ay, bx, by, theta, need_jb, need_jj):
    h = theta / 2
    cs, sn = math.cos(h), math.sin(h)
    # bar 0 turned by +theta/2 (A0, B0), bar 1 by -theta/2 (A1, B1)
    a0x, a0y = cs * ax - sn * ay, sn * ax + cs * ay
    b0x, b0y = cs * bx - sn * by, sn * bx + cs * by
    a1x, a1y = cs * ax + sn * ay, -sn * ax + cs * ay
    b1x, b1y = cs * bx + sn * by, -sn * bx + cs * by
    m = min(_seg_dist(a0x, a0y, a1x, a1y), _seg_dist(a0x, a0y, b1x, b1y),
            _seg_dist(b0x, b0y, a1x, a1y), _seg_dist(b0x, b0y, b1x, b1y),
            _seg_dist(a1x, a1y, a0x, a0y), _seg_dist(a1x, a1y, b0x, b0y),
            _seg_dist(b1x, b1y, a0x, a0y), _seg_dist(b1x, b1y, b0x, b0y)) - need_jb
    jj = min(math.hypot(a0x - a1x, a0y - a1y), math.hypot(b0x - b1x, b0y - b1y),
             math.hypot(a0x - b1x, a0y - b1y), math.hypot(b0x - a1x, b0y - a1y))
    return min(m, jj - need_jj)


@njit(cache=True)
def margin(frames, theta, r, w, c):
    """(U, K) clearance surplus, mm; frames (U, 2, 2), theta (U, K) rad."""
    U, K = theta.shape
    out = np.empty((U, K))
    need_jb, need_jj = r + w / 2 + c, 2 * r + c
    for u in range(U):
        for k in range(K):
            out[u, k] = _margin_one(frames[u, 0, 0], frames[u, 0, 1], frames[u, 1, 0],
                                    frames[u, 1, 1], theta[u, k], need_jb, need_jj)
    return out


@njit(cache=True)
def bisect(frames, lo, hi, want_ok_at_hi, steps, r, w, c):
    """Per unit, bisect [lo, hi] to the boundary where margin >= 0 changes.

    Invariant: ok(lo) != want_ok_at_hi and ok(hi) == want_ok_at_hi. Returns hi
    (want_ok_at_hi) or lo (otherwise): the feasible side, (U,) rad.
    """
    need_jb, need_jj = r + w / 2 + c, 2 * r + c
    out = np.empty(len(lo))
    for u in range(len(lo)):
        a, b = lo[u], hi[u]
        for _ in range(steps):
            mid = 0.5 * (a + b)
            good = _margin_one(frames[u, 0, 0], frames[u, 0, 1], frames[u, 1, 0],
                               frames[u, 1, 1], mid, need_jb, need_jj) >= 0
            if good == want_ok_at_hi:
                b = mid
            else:
                a = mid
        out[u] = b if want_ok_at_hi else a
    return out


@njit(cache=True)
def _refine(f, a, b, want_ok_at_hi, steps, need_jb, need_jj, lip, slack):
    """:func:`bisect` of one unit; a midpoint within an end's proven reach (its margin over
    ``lip``, as :func:`lipschitz` bounds it) takes that end's side unasked, so the steps
    land where asking every midpoint lands."""
    ra = rb = 0.0  # how far past a (towards b) and before b each end's side is proven
    for _ in range(steps):
        mid = 0.5 * (a + b)
        if mid - a < ra:  # a's side
            a, ra = mid, ra - (mid - a)
            continue
        if b - mid < rb:  # b's side
            b, rb = mid, rb - (b - mid)
            continue
        m = _margin_one(f[0, 0], f[0, 1], f[1, 0], f[1, 1], mid, need_jb, need_jj)
        reach = (abs(m) - slack) / lip
        if (m >= 0) == want_ok_at_hi:
            b, rb = mid, reach
        else:
            a, ra = mid, reach
    return b if want_ok_at_hi else a


@njit(cache=True)
def lipschitz(f, need_jb, need_jj):
    """(bound on |d margin / d theta|, mm/rad; the margin's rounding, mm) of one unit's
    frame f (2, 2): each bar turns by theta/2, so two points of different bars, or a
    point and the other bar's arm, part at most (|p| + |q|) / 2 per radian; the largest
    arm bounds it. (need_jb is -inf where the joint-to-bar reach never binds.)"""
    ell = max(math.hypot(f[0, 0], f[0, 1]), math.hypot(f[1, 0], f[1, 1]))
    return max(ell, 1e-300), 1e-9 * (ell + max(need_jb, 0.0) + max(need_jj, 0.0))


@njit(cache=True)
def theta_ranges(frames, grid, steps, r, w, c):
    """Per unit, the first feasible run of theta on ``grid`` (K,) rad, each end refined by
    ``steps`` bisections: (U,) lo and hi, rad (NaN where blocked at every angle); the
    compiled :func:`linkcad.linkage.mechanics.unit_theta_ranges`, whose numpy form is its
    twin."""
    need_jb, need_jj = r + w / 2 + c, 2 * r + c
    U, K = frames.shape[0], grid.shape[0]
    lo_t, hi_t = np.empty(U), np.empty(U)
    for u in range(U):
        f = frames[u]
        lip, slack = lipschitz(f, need_jb, need_jj)
        lo = -1
        hi = K
        k = 0
        while k < K:
            m = _margin_one(f[0, 0], f[0, 1], f[1, 0], f[1, 1], grid[k], need_jb, need_jj)
            good = m >= 0
            if lo < 0:
                if good:
                    lo = k
            elif not good:
                hi = k
                break
            # the samples after k that keep k's side for certain (|m'| <= lip) are not
            # asked: the run's ends are the same samples as asking every one
            reach = (abs(m) - slack) / lip
            k += 1
            if good == (lo >= 0):
                while k < K and grid[k] - grid[k - 1] < reach:
                    reach -= grid[k] - grid[k - 1]
                    k += 1
        if lo < 0:
            lo_t[u], hi_t[u] = np.nan, np.nan
            continue
        lo_t[u] = grid[lo] if lo == 0 else _refine(f, grid[lo - 1], grid[lo], True, steps,
                                                   need_jb, need_jj, lip, slack)
        hi_t[u] = np.pi if hi == K else _refine(f, grid[hi - 1], grid[hi], False, steps,
                                                need_jb, need_jj, lip, slack)
    return lo_t, hi_t
