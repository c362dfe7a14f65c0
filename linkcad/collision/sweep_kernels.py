"""Compiled broad phase and bookkeeping of the bar CCD (numba).

Sort and sweep over the arms' swept boxes, solving each candidate pair as it
is found (:func:`linkcad.collision.ccd_kernels.visit`), and the detector's
bookkeeping per update (arm set-up, moved arms, done-matrix clearing, the
cache's answer), held to their numpy references by the tests.

numba caches these by this file's own stamp, not by the pair kernels they
inline from :mod:`linkcad.collision.ccd_kernels`: after editing that file,
delete the ``__pycache__/*.nbi``/``*.nbc`` files (an install does it).
"""

import numpy as np
from numba import njit

from linkcad.collision.ccd_kernels import full, record, visit


@njit(cache=True, inline="always")
def _meet_in_one(llo, lhi, i, j):
    """Do boxes i and j meet in one of the intervals (llo, lhi: (A, K, 3), arm-major
    so that one arm's intervals are adjacent in memory)?"""
    for k in range(llo.shape[1] - 1, -1, -1):  # deepest first: its boxes are largest
        if llo[j, k, 0] <= lhi[i, k, 0] and llo[i, k, 0] <= lhi[j, k, 0] \
                and llo[j, k, 1] <= lhi[i, k, 1] and llo[i, k, 1] <= lhi[j, k, 1] \
                and llo[j, k, 2] <= lhi[i, k, 2] and llo[i, k, 2] <= lhi[j, k, 2]:
            return True
    return False


@njit(cache=True)
def arm_state_into(p, n, L, v, center, bar_ends, bar_hinge, bar_unit, hx, ex, ey, edge, joint):
    """Compiled :func:`linkcad.collision.ccd.arm_coordinates` and :func:`linkcad.collision.ccd.arm_keys`
    into (2B, 3) and (2B,) arrays; returns the linkage's size (its ``size``)."""
    for b in range(bar_ends.shape[0]):
        for k in range(2):
            a, t, side = 2 * b + k, bar_ends[b, k, 0], bar_ends[b, k, 1]
            h = bar_hinge[b]
            for d in range(3):
                hx[a, d] = v[h, d] - center[d]
                ex[a, d] = p[t, d] - center[d]
                ey[a, d] = side * L[t] * n[t, d]
            edge[a] = bar_unit[b] // 2
            joint[a] = 2 * t + (1 if side > 0 else 0)
    size = 0.0
    for d in range(3):
        lo, hi = np.inf, -np.inf
        for i in range(p.shape[0]):
            lo, hi = min(lo, p[i, d]), max(hi, p[i, d])
        for i in range(v.shape[0]):
            lo, hi = min(lo, v[i, d]), max(hi, v[i, d])
        size = max(size, hi - lo)
    return size


@njit(cache=True)
def arm_moves(hx0, ex0, ey0, hx, ex, ey, keys, moved, step):
    """Which arms changed (geometry or never-count keys), into ``moved`` (A,), and
    how far any point of each moved arm went at any alpha, into ``step`` (A,):
    ``max(|dh|, sqrt(|dex|^2 + |dey|^2))`` (alpha^2 + s^2 = 1). Returns the count."""
    n = 0
    for a in range(hx.shape[0]):
        dh = de = 0.0
        same = not keys[a]
        for d in range(3):
            u, w, z = hx[a, d] - hx0[a, d], ex[a, d] - ex0[a, d], ey[a, d] - ey0[a, d]
            same = same and hx[a, d] == hx0[a, d] and ex[a, d] == ex0[a, d] \
                and ey[a, d] == ey0[a, d]
            dh += u * u
            de += w * w + z * z
        moved[a] = not same
        step[a] = max(np.sqrt(dh), np.sqrt(de))
        n += not same
    return n


@njit(cache=True)
def known(hit_alpha, hit_code, pl_alpha, pl_hit, pl_code, lo, hi):
    """Largest known collision alpha in [lo, hi) and its lowest pair code
    (-inf, -1 if none): compiled :meth:`linkcad.collision.detector.CollisionDetector._known`
    (verified roots, and planar pairs' hit samples and hit spans)."""
    best, code = -np.inf, -1
    for k in range(hit_alpha.shape[0]):
        a = hit_alpha[k]
        if a >= lo and a < hi:
            if a > best:
                best, code = a, hit_code[k]
            elif a == best and hit_code[k] < code:
                code = hit_code[k]
    top, c = -np.inf, -1
    below = np.nextafter(hi, -np.inf)
    S = pl_alpha.shape[1]
    for r in range(pl_alpha.shape[0]):
        v = -np.inf
        for m in range(S):  # hit samples in range
            a = pl_alpha[r, m]
            if pl_hit[r, m] and a >= lo and a < hi:
                v = max(v, a)
        for m in range(S - 1):  # hit spans reaching into range: up to hi (excluded)
            if pl_hit[r, m] and pl_hit[r, m + 1] and pl_alpha[r, m + 1] >= lo \
                    and pl_alpha[r, m] < hi:
                w = min(pl_alpha[r, m + 1], hi)
                v = max(v, below if w >= hi else w)
        if v > top:
            top, c = v, pl_code[r]
        elif v == top and v > -np.inf and pl_code[r] < c:
            c = pl_code[r]
    if top > best:
        return top, c
    if top == best and top > -np.inf:
        return best, min(code, c)
    return best, code


@njit(cache=True)
def box_union(lo, hi, out_lo, out_hi):
    """Boxes over all intervals: (n, K, 3) per-interval boxes -> (n, 3) each."""
    for i in range(lo.shape[0]):
        for d in range(3):
            a, b = lo[i, 0, d], hi[i, 0, d]
            for k in range(1, lo.shape[1]):
                a, b = min(a, lo[i, k, d]), max(b, hi[i, k, d])
            out_lo[i, d], out_hi[i, d] = a, b


@njit(cache=True)
def clear_arms(done, words, arms):
    """Forget every solved pair of ``arms`` (``done`` is symmetric: clear both sides).

    ``words`` is ``done`` viewed as uint64 (its rows padded to a multiple of 8),
    so that a row is scanned 8 pairs at a time: most pairs are not done.
    """
    for i in arms:
        for w in range(words.shape[1]):
            if words[i, w] == 0:
                continue
            for j in range(8 * w, 8 * w + 8):
                if done[i, j]:
                    done[j, i] = False
            words[i, w] = 0


@njit(cache=True)
def swept_boxes_into(hx, ex, ey, arms, grid, tol, lo, hi):
    """Compiled :func:`linkcad.collision.broadphase.swept_boxes` for the intervals of a grid.

    Box of arm ``arms[n]`` over [grid[k + 1], grid[k]], inflated by ``tol``,
    into ``lo[n, k], hi[n, k]`` (``(len(arms), len(grid) - 1, 3)``).
    """
    for k in range(len(grid) - 1):
        a_hi, a_lo = grid[k], grid[k + 1]
        p0, p1 = np.arccos(a_hi), np.arccos(a_lo)
        c0, s0, c1, s1 = np.cos(p0), np.sin(p0), np.cos(p1), np.sin(p1)
        for n in range(len(arms)):
            a = arms[n]
            for d in range(3):
                x, y, h = ex[a, d], ey[a, d], hx[a, d]
                v0, v1 = x * c0 + y * s0, x * c1 + y * s1
                b0 = min(min(h * a_hi, h * a_lo), min(v0, v1))
                b1 = max(max(h * a_hi, h * a_lo), max(v0, v1))
                # R cos(phi - phi0) has its maximum inside where its slope
                # -x sin + y cos turns from + to -, its minimum from - to + (the
                # interval is shorter than pi: at most one of them)
                g0, g1 = y * c0 - x * s0, y * c1 - x * s1
                if g0 > 0.0 and g1 < 0.0:
                    b1 = max(b1, np.sqrt(x * x + y * y))
                elif g0 < 0.0 and g1 > 0.0:
                    b0 = min(b0, -np.sqrt(x * x + y * y))
                lo[n, k, d], hi[n, k, d] = b0 - tol, b1 + tol


@njit(cache=True)
def sweep_order(lo, hi):
    """Sweep axis (where the boxes are most spread out relative to their size), the
    other two, and the boxes' order along it (by lower end)."""
    best, ax = -1.0, 0
    for k in range(3):
        c = 0.5 * (lo[:, k] + hi[:, k])
        score = (c.max() - c.min()) / max((hi[:, k] - lo[:, k]).mean(), 1e-300)
        if score > best:
            best, ax = score, k
    return ax, (ax + 1) % 3, (ax + 2) % 3, np.argsort(lo[:, ax], kind="mergesort")


@njit(cache=True)
def slabs(sb):
    """Boxes in sweep order (sb (n, 6): the sweep axis's lo, hi, then the other two's) cut
    into slabs across the second axis, about a mean box wide (at most 64): (start (s + 1,),
    entries (m,) int, first (n,) int): slab k holds the positions
    ``entries[start[k]:start[k + 1]]``, in sweep order, of the boxes it meets, and
    ``first`` is each box's lowest slab. Two boxes that meet share the slab of the higher
    of their lower ends (the ``first`` of that box): a sweep that reports a pair only
    there reports it once."""
    n = sb.shape[0]
    if n == 0:
        return np.zeros(2, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
    y0, y1, w = sb[0, 2], sb[0, 3], 0.0
    for a in range(n):
        y0, y1, w = min(y0, sb[a, 2]), max(y1, sb[a, 3]), w + sb[a, 3] - sb[a, 2]
    w /= n
    k = max(1, min(64, int((y1 - y0) / w))) if w > 0 and y1 > y0 else 1
    size = (y1 - y0) / k if y1 > y0 else 1.0
    first, last = np.empty(n, np.int64), np.empty(n, np.int64)
    start = np.zeros(k + 1, np.int64)
    for a in range(n):
        first[a] = min(k - 1, max(0, int((sb[a, 2] - y0) / size)))
        last[a] = min(k - 1, max(first[a], int((sb[a, 3] - y0) / size)))
        for s in range(first[a], last[a] + 1):
            start[s + 1] += 1
    for s in range(k):
        start[s + 1] += start[s]
    fill = start[:-1].copy()
    entries = np.empty(start[k], np.int64)
    for a in range(n):
        for s in range(first[a], last[a] + 1):
            entries[fill[s]] = a
            fill[s] += 1
    return start, entries, first


@njit(cache=True)
def sweep_solve(hx, ex, ey, lo, hi, edge, joint, done, size, tols, hc, ha, pc):
    """Sort and sweep over boxes (lo, hi: (A, 3), already inflated); solve each new pair.

    The sweep runs along the axis where the boxes are most spread out
    relative to their size, over copies sorted along it (sequential memory).
    Results go into ``hc, ha, pc``, see :func:`visit`.

    Returns
    -------
    nh, npl : int
        Hits and planar pairs written.
    complete : bool
        False if the buffers filled up first: the pairs solved so far are
        written and marked done; call again with larger buffers to go on.
    """
    A = lo.shape[0]
    ax, ay, az, order = sweep_order(lo, hi)
    s = np.empty((A, 6))  # per sorted box: x lo, x hi, y lo, y hi, z lo, z hi
    for a in range(A):
        o = order[a]
        s[a, 0], s[a, 1], s[a, 2] = lo[o, ax], hi[o, ax], lo[o, ay]
        s[a, 3], s[a, 4], s[a, 5] = hi[o, ay], lo[o, az], hi[o, az]
    nh = npl = 0
    buf = np.empty(2)
    for a in range(A):
        top, y0, y1, z0, z1 = s[a, 1], s[a, 2], s[a, 3], s[a, 4], s[a, 5]
        for b in range(a + 1, A):
            if s[b, 0] > top:
                break
            # branch-free y, z test: after an x overlap it passes or fails at
            # random, and a mispredicted branch per compare costs more than min/max
            if min(min(s[b, 3], y1) - max(s[b, 2], y0), min(s[b, 5], z1) - max(s[b, 4], z0)) < 0:
                continue
            i, j = order[a], order[b]
            if i > j:
                i, j = j, i
            # the skip tests inline: most overlapping pairs never count or are
            # solved already, and a call per pair costs more than the tests
            if done[i, j] or edge[i] == edge[j] or joint[i] == joint[j]:
                continue
            if full(hc, nh, pc, npl):
                return nh, npl, False
            nh, npl = visit(hx, ex, ey, i, j, done, size, tols, buf, hc, ha, nh, pc, npl)
    return nh, npl, True


@njit(cache=True)
def subset_solve(hx, ex, ey, lo, hi, llo, lhi, subset, edge, joint, done, size, tols, hc, ha, pc):
    """Like :func:`sweep_solve` for the pairs with at least one arm in ``subset``.

    ``lo, hi`` (A, 3) are the boxes over the whole searched range, ``llo, lhi``
    (A, K, 3) those over each searched interval: a pair is solved only if its
    boxes meet in one interval (the whole-range boxes are a cheap first
    test; alone they would pass many pairs that are never near at one
    alpha). Each subset arm is tested against every arm: the subset is small
    (the arms of one move), and a test costs less than sorting all boxes.
    Buffers and returns as :func:`sweep_solve`.
    """
    A = lo.shape[0]
    nh = npl = 0
    buf = np.empty(2)
    for i in subset:
        x0, x1, y0, y1, z0, z1 = lo[i, 0], hi[i, 0], lo[i, 1], hi[i, 1], lo[i, 2], hi[i, 2]
        for j in range(A):
            # short-circuit: nearly every arm fails the first compare, a branch
            # that almost always goes one way is free (unlike the sweep's y, z test)
            if lo[j, 0] > x1 or x0 > hi[j, 0] or lo[j, 1] > y1 or y0 > hi[j, 1] \
                    or lo[j, 2] > z1 or z0 > hi[j, 2] or i == j:
                continue
            p, q = (i, j) if i < j else (j, i)
            if done[p, q] or edge[p] == edge[q] or joint[p] == joint[q]:
                continue
            if _meet_in_one(llo, lhi, p, q):
                if full(hc, nh, pc, npl):
                    return nh, npl, False
                nh, npl = visit(hx, ex, ey, p, q, done, size, tols, buf, hc, ha, nh, pc, npl)
    return nh, npl, True


@njit(cache=True)
def done_solve(hx, ex, ey, done, words, rows, skip, start, size, tols, hc, ha, pc):
    """Solve again every done pair of the arms ``rows`` (their geometry changed).

    Pairs with an arm in ``skip`` are left out (the caller cleared and
    re-searches those arms), and a pair of two ``rows`` arms is solved once.
    ``done`` is symmetric and scanned through ``words`` (see :func:`clear_arms`).
    The pairs stay done. Buffers as :func:`sweep_solve`.

    Returns
    -------
    nh, npl : int
    stop : int
        Index into ``rows`` where the buffers ran short (``len(rows)``: all
        solved); call again from there with larger buffers.
    """
    A = done.shape[0]
    in_rows = np.zeros(A, np.bool_)
    for i in rows:
        in_rows[i] = True
    nh = npl = 0
    buf = np.empty(2)
    for k in range(start, len(rows)):
        if nh + 2 * A > hc.shape[0] or npl + A > pc.shape[0]:
            return nh, npl, k
        i = rows[k]
        for w in range(words.shape[1]):
            if words[i, w] == 0:
                continue
            for j in range(8 * w, 8 * w + 8):
                if not done[i, j] or skip[j] or (in_rows[j] and j < i):
                    continue
                p, q = (i, j) if i < j else (j, i)
                nh, npl = record(hx, ex, ey, p, q, size, tols, buf, hc, ha, nh, pc, npl)
    return nh, npl, len(rows)
