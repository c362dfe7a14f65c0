"""Compiled pair solvers and sweep of the thick-part CCD (numba).

The mathematics is :mod:`linkcad.collision.joint_ccd`'s: per pair, the first phi
where two joints (a trigonometric polynomial), a joint and a segment, or two
segments come within reach, by bisection with a Lipschitz bound; a sort and
sweep over the parts' swept boxes (:func:`joint_boxes`, the compiled twin of
:func:`linkcad.collision.joint_ccd.swept_part_boxes`, which the tests hold to
it) that solves each candidate pair as it finds it.
"""

import numpy as np
from numba import njit

from linkcad.collision.sweep_kernels import slabs, sweep_order

#: bisections a pair may take before its first unproven phi counts as its contact (early,
#: so a claim can only shrink): a pair whose h stays within rounding of 0 over a long range
#: would otherwise split down to ``tol`` all along it (a 1e9 mm sphere's design ran an hour)
MAX_SPLITS = 100000


@njit(cache=True, inline="always")
def _g(c, phi):
    return (c[0] + c[1] * np.cos(phi) + c[2] * np.sin(phi) + c[3] * np.cos(2 * phi)
            + c[4] * np.sin(2 * phi))


@njit(cache=True)
def _coefficients(O, A, B, i, j, reach2, out):
    """g's coefficients (a0, a1, b1, a2, b2) for particles i, j, into ``out``."""
    o0, o1, o2 = O[i, 0] - O[j, 0], O[i, 1] - O[j, 1], O[i, 2] - O[j, 2]
    a0, a1, a2 = A[i, 0] - A[j, 0], A[i, 1] - A[j, 1], A[i, 2] - A[j, 2]
    b0, b1, b2 = B[i, 0] - B[j, 0], B[i, 1] - B[j, 1], B[i, 2] - B[j, 2]
    aa = a0 * a0 + a1 * a1 + a2 * a2
    bb = b0 * b0 + b1 * b1 + b2 * b2
    out[0] = o0 * o0 + o1 * o1 + o2 * o2 + 0.5 * (aa + bb) - reach2
    out[1] = 2 * (o0 * a0 + o1 * a1 + o2 * a2)
    out[2] = 2 * (o0 * b0 + o1 * b1 + o2 * b2)
    out[3] = 0.5 * (aa - bb)
    out[4] = a0 * b0 + a1 * b1 + a2 * b2


@njit(cache=True, inline="always")
def _at(O, A, B, i, c, s):
    return (O[i, 0] + c * A[i, 0] + s * B[i, 0], O[i, 1] + c * A[i, 1] + s * B[i, 1],
            O[i, 2] + c * A[i, 2] + s * B[i, 2])


@njit(cache=True)
def _point_segment(O, A, B, p, e0, e1, phi):
    """Distance from particle p to the segment e0-e1 at phi, mm."""
    return _point_segment_cs(O, A, B, p, e0, e1, np.cos(phi), np.sin(phi))


@njit(cache=True, inline="always")
def _point_segment_cs(O, A, B, p, e0, e1, c, s):
    """:func:`_point_segment` at the phi of cosine c and sine s."""
    P, E0, E1 = _at(O, A, B, p, c, s), _at(O, A, B, e0, c, s), _at(O, A, B, e1, c, s)
    d = (E1[0] - E0[0], E1[1] - E0[1], E1[2] - E0[2])
    r = (P[0] - E0[0], P[1] - E0[1], P[2] - E0[2])
    dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    u = 0.0 if dd == 0 else min(1.0, max(0.0, (r[0] * d[0] + r[1] * d[1] + r[2] * d[2]) / dd))
    x, y, z = r[0] - u * d[0], r[1] - u * d[1], r[2] - u * d[2]
    return np.sqrt(x * x + y * y + z * z)


@njit(cache=True)
def _segment_segment(O, A, B, a0, a1, b0, b1, phi):
    """Distance between the segments a0-a1 and b0-b1 at phi, mm (closest points
    clamped to both segments, as in Ericson, Real-Time Collision Detection 5.1.9)."""
    return _segment_segment_cs(O, A, B, a0, a1, b0, b1, np.cos(phi), np.sin(phi))


@njit(cache=True, inline="always")
def _segment_segment_cs(O, A, B, a0, a1, b0, b1, c, s):
    """:func:`_segment_segment` at the phi of cosine c and sine s."""
    P1, Q1 = _at(O, A, B, a0, c, s), _at(O, A, B, a1, c, s)
    P2, Q2 = _at(O, A, B, b0, c, s), _at(O, A, B, b1, c, s)
    d1 = (Q1[0] - P1[0], Q1[1] - P1[1], Q1[2] - P1[2])
    d2 = (Q2[0] - P2[0], Q2[1] - P2[1], Q2[2] - P2[2])
    r = (P1[0] - P2[0], P1[1] - P2[1], P1[2] - P2[2])
    a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    f = d2[0] * r[0] + d2[1] * r[1] + d2[2] * r[2]
    cc = d1[0] * r[0] + d1[1] * r[1] + d1[2] * r[2]
    b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
    den = a * e - b * b
    u = min(1.0, max(0.0, (b * f - cc * e) / den)) if den > 1e-300 * (a * e + 1e-300) else 0.0
    t = (b * u + f) / e if e > 0 else 0.0
    if e <= 0:  # (arms have a length; kept for a degenerate one)
        t, u = 0.0, min(1.0, max(0.0, -cc / a)) if a > 0 else 0.0
    elif t < 0:
        t, u = 0.0, min(1.0, max(0.0, -cc / a)) if a > 0 else 0.0
    elif t > 1:
        t, u = 1.0, min(1.0, max(0.0, (b - cc) / a)) if a > 0 else 0.0
    x = r[0] + u * d1[0] - t * d2[0]
    y = r[1] + u * d1[1] - t * d2[1]
    z = r[2] + u * d1[2] - t * d2[2]
    return np.sqrt(x * x + y * y + z * z)


@njit(cache=True, inline="always")
def _h(mode, c, O, A, B, i0, i1, j0, j1, reach, phi, cp, sp):
    """mode 0: g(phi) of the coefficients c; 1: distance of particle i0 to segment
    j0-j1; 2: of segments i0-i1 and j0-j1; (1, 2: minus reach); ``cp``, ``sp``: cos and
    sin of phi (the same bits as computing them here)."""
    if mode == 0:
        return _g(c, phi)
    if mode == 1:
        return _point_segment_cs(O, A, B, i0, j0, j1, cp, sp) - reach
    return _segment_segment_cs(O, A, B, i0, i1, j0, j1, cp, sp) - reach


@njit(cache=True, inline="always")
def _trig(work, slot, phi):
    """cos and sin of phi, kept in ``work[4]`` (slot 0: an interval's start, 1: its end):
    the pairs of one sweep share their interval's ends."""
    t = work[4]
    k = 3 * slot
    if t[k] != phi:
        t[k], t[k + 1], t[k + 2] = phi, np.cos(phi), np.sin(phi)
    return t[k + 1], t[k + 2]


@njit(cache=True)
def _first(mode, c, O, A, B, i0, i1, j0, j1, reach, lip, p0, p1, tol, work):
    """Smallest phi in [p0, p1] with h(phi) < 0 (to ``tol``), or inf; ``lip`` bounds |h'|.

    Depth first, left half first; an interval is skipped only when the
    Lipschitz bound proves h >= 0 on all of it. ``work`` (5, 256): the interval
    stack and the ends' trigonometry (:func:`new_work`), allocated once by the caller (a
    sweep solves thousands of pairs).
    """
    c0, s0 = _trig(work, 0, p0)
    h0 = _h(mode, c, O, A, B, i0, i1, j0, j1, reach, p0, c0, s0)
    if h0 < 0:
        return p0
    c1, s1 = _trig(work, 1, p1)
    su, sw, shu, shw = work[0], work[1], work[2], work[3]
    su[0], sw[0], shu[0], shw[0] = p0, p1, h0, _h(mode, c, O, A, B, i0, i1, j0, j1, reach, p1,
                                                  c1, s1)
    n, splits = 1, 0
    while n:
        n -= 1
        u, w, hu, hw = su[n], sw[n], shu[n], shw[n]
        if splits >= MAX_SPLITS:  # unresolved (h within rounding of 0): say contact, early
            return u
        if hu + hw - lip * (w - u) >= 0:  # min over [u, w] >= (hu + hw - lip (w - u)) / 2
            continue
        if w - u <= tol:
            if hw < 0:
                return w
            continue
        m = 0.5 * (u + w)
        splits += 1
        hm = _h(mode, c, O, A, B, i0, i1, j0, j1, reach, m, np.cos(m), np.sin(m))
        if hm < 0:  # the first root is in [u, m]; all later intervals lie beyond it
            su[0], sw[0], shu[0], shw[0] = u, m, hu, hm
            n = 1
            continue
        su[n], sw[n], shu[n], shw[n] = m, w, hm, hw
        su[n + 1], sw[n + 1], shu[n + 1], shw[n + 1] = u, m, hu, hm
        n += 2
    return np.inf


_NONE = np.zeros((1, 3))


@njit(cache=True)
def new_work():
    """The pair solvers' scratch (5, 256): :func:`_first`'s interval stack, and the
    trigonometry of the last interval ends it saw (nan: none yet)."""
    w = np.empty((5, 256))
    w[4, :] = np.nan
    return w


@njit(cache=True)
def first_negative(c, p0, p1, tol, work=None):
    """Smallest phi in [p0, p1] where the pair polynomial g (coefficients c) < 0, or inf;
    ``work``: :func:`_first`'s stack (None: allocated here)."""
    r1 = np.sqrt(c[1] * c[1] + c[2] * c[2])
    r2 = np.sqrt(c[3] * c[3] + c[4] * c[4])
    if c[0] - r1 - r2 >= 0:  # g >= 0 for every phi
        return np.inf if _g(c, p0) >= 0 else p0
    w = new_work() if work is None else work
    return _first(0, c, _NONE, _NONE, _NONE, 0, 0, 0, 0, 0.0, r1 + 2 * r2, p0, p1, tol, w)


@njit(cache=True, inline="always")
def _speed(A, B, i, j):
    """Bound on the relative speed |d/dphi (x_i - x_j)| of two particles."""
    s = 0.0
    for k in range(3):
        a, b = A[i, k] - A[j, k], B[i, k] - B[j, k]
        s += a * a + b * b
    return np.sqrt(s)


@njit(cache=True)
def first_touch(O, A, B, p, e0, e1, reach, p0, p1, tol, work=None):
    """Smallest phi in [p0, p1] where particle p comes within ``reach`` of the
    segment e0-e1, or inf. Its distance is Lipschitz with the larger relative
    speed of p to either end (the segment's points are convex combinations)."""
    lip = max(_speed(A, B, p, e0), _speed(A, B, p, e1))
    w = new_work() if work is None else work
    return _first(1, _NONE[0], O, A, B, p, p, e0, e1, reach, lip, p0, p1, tol, w)


@njit(cache=True)
def first_cross(O, A, B, a0, a1, b0, b1, reach, p0, p1, tol, work=None):
    """Smallest phi in [p0, p1] where the segments a0-a1 and b0-b1 come within
    ``reach``, or inf; Lipschitz with the largest relative speed of two ends."""
    lip = max(max(_speed(A, B, a0, b0), _speed(A, B, a0, b1)),
              max(_speed(A, B, a1, b0), _speed(A, B, a1, b1)))
    w = new_work() if work is None else work
    return _first(2, _NONE[0], O, A, B, a0, a1, b0, b1, reach, lip, p0, p1, tol, w)


@njit(cache=True, inline="always")
def _same_joint(a, b):
    """One joint, or the two ends of one track (ids 2 t + side; they only move apart along
    it, nearest at alpha_max, which the kit's exact check samples)."""
    return a == b or (a >= 0 and b >= 0 and a // 2 == b // 2)


@njit(cache=True, inline="always")
def _exempt(edge, joint, seg, n_arms, K, i, j, kit):
    """Whether boxes i < j never count.

    Rods (``kit`` False): parts of one graph edge or one joint (their first rows).
    Kit: as the envelope (:mod:`linkcad.kit.envelope`): two arms of one edge or sharing
    a joint (a bar's own, a unit's hinge, a stack, a hub), a joint and the arms attached
    to it, and the parts of one joint or of one track's two ends.
    """
    ri = i if i < K else seg[i - K, 0]
    rj = j if j < K else seg[j - K, 0]
    if not kit:
        return edge[ri] == edge[rj] or joint[ri] == joint[rj]
    arm_i = i >= K and i - K < n_arms
    arm_j = j >= K and j - K < n_arms
    if arm_i and arm_j:
        a0, a1, b0, b1 = joint[seg[i - K, 0]], joint[seg[i - K, 1]], joint[seg[j - K, 0]], \
            joint[seg[j - K, 1]]
        return edge[ri] == edge[rj] or a0 == b0 or a0 == b1 or a1 == b0 or a1 == b1
    if arm_i or arm_j:  # an arm against a joint (particle or hardware axis)
        arm, other = (i, joint[rj]) if arm_i else (j, joint[ri])
        return other == joint[seg[arm - K, 0]] or other == joint[seg[arm - K, 1]]
    return _same_joint(joint[ri], joint[rj])


@njit(cache=True, inline="always")
def pair_contact(O, A, B, edge, joint, seg, seg_r, n_arms, K, N, r, bar_pairs, i, j, p0, p1, tol,
          depth, kit, c0, s0, coef, work):
    """Pair i < j (boxes meet): its first contact phi in [p0, p1] (inf: none, or it
    never counts), or with ``depth`` its overlap at p0; ``work``: :func:`new_work`."""
    if _exempt(edge, joint, seg, n_arms, K, i, j, kit):
        return 0.0 if depth else np.inf
    if j < K:
        reach = 2 * r
        if depth:
            x, y = _at(O, A, B, i, c0, s0), _at(O, A, B, j, c0, s0)
            d = np.sqrt((x[0] - y[0]) ** 2 + (x[1] - y[1]) ** 2 + (x[2] - y[2]) ** 2)
            return max(0.0, reach - d)
        _coefficients(O, A, B, i, j, reach * reach, coef)
        return first_negative(coef, p0, p1, tol, work)
    if i < K:
        e0, e1 = seg[j - K, 0], seg[j - K, 1]
        reach = r + seg_r[j - K]
        if depth:
            return max(0.0, reach - _point_segment(O, A, B, i, e0, e1, p0))
        return first_touch(O, A, B, i, e0, e1, reach, p0, p1, tol, work)
    if i - K < n_arms and j - K < n_arms and not bar_pairs:
        return 0.0 if depth else np.inf
    a0, a1 = seg[i - K, 0], seg[i - K, 1]
    e0, e1 = seg[j - K, 0], seg[j - K, 1]
    reach = seg_r[i - K] + seg_r[j - K]
    if depth:
        return max(0.0, reach - _segment_segment(O, A, B, a0, a1, e0, e1, p0))
    return first_cross(O, A, B, a0, a1, e0, e1, reach, p0, p1, tol, work)


@njit(cache=True)
def _sorted_boxes(lo, hi, ids):
    """The boxes ``ids`` in sweep order (:func:`sweep_order`) and copies of them in that
    order, (n, 6): the sweep axis's lo, hi, then the other two's (sequential memory, as
    :func:`linkcad.collision.sweep_kernels.sweep_solve`); (order (n,) int, copies)."""
    ax, ay, az, o = sweep_order(lo[ids], hi[ids])
    order = ids[o]
    sb = np.empty((order.shape[0], 6))
    for a in range(order.shape[0]):
        k = order[a]
        sb[a, 0], sb[a, 1], sb[a, 2] = lo[k, ax], hi[k, ax], lo[k, ay]
        sb[a, 3], sb[a, 4], sb[a, 5] = hi[k, ay], lo[k, az], hi[k, az]
    return order, sb


@njit(cache=True, inline="always")
def _apart(sb, b, y0, y1, z0, z1):
    """Whether sorted box b misses [y0, y1] x [z0, z1] (branch-free: after an overlap on
    the sweep axis it passes or fails at random, and a mispredicted branch costs more)."""
    return min(min(sb[b, 3], y1) - max(sb[b, 2], y0), min(sb[b, 5], z1) - max(sb[b, 4], z0)) < 0


@njit(cache=True, inline="always")
def _keep(phi, i, j, N, best, bi, bj, hits, nh):
    """Fold pair (i, j)'s phi into the best and, with a ``hits`` buffer, record it."""
    if nh >= 0 and phi < np.inf:
        if nh < hits.shape[0]:
            hits[nh, 0], hits[nh, 1], hits[nh, 2] = phi, i, j
            nh += 1
        else:
            nh = -1  # full: only the best is known
    if phi < best or (phi == best and i * N + j < bi * N + bj):
        return phi, i, j, nh
    return best, bi, bj, nh


@njit(cache=True)
def near_changed(lo, hi, changed):
    """Indices of the boxes (lo, hi: (N, 3)) that meet the union box of those marked
    ``changed`` (N,), in increasing order: every box that meets a changed one, and these."""
    ulo, uhi = np.full(3, np.inf), np.full(3, -np.inf)
    for k in range(lo.shape[0]):
        if changed[k]:
            for d in range(3):
                ulo[d], uhi[d] = min(ulo[d], lo[k, d]), max(uhi[d], hi[k, d])
    out = np.empty(lo.shape[0], np.int64)
    m = 0
    for k in range(lo.shape[0]):
        if lo[k, 0] <= uhi[0] and hi[k, 0] >= ulo[0] and lo[k, 1] <= uhi[1] \
                and hi[k, 1] >= ulo[1] and lo[k, 2] <= uhi[2] and hi[k, 2] >= ulo[2]:
            out[m] = k
            m += 1
    return out[:m]


@njit(cache=True)
def sweep(O, A, B, lo, hi, edge, joint, seg, seg_r, n_arms, r, bar_pairs, p0, p1, tol, depth,
           kit, changed, hits):
    """Earliest contact phi in [p0, p1] among pairs whose boxes meet; (phi, i, j).

    Boxes 0..K-1 are the joint particles (radius ``r``), K.. the segments
    ``seg`` (row ids of their two ends; the first ``n_arms`` are the bars'
    arms, the rest the joints' hardware axes), of radius ``seg_r``. A pair
    meets closer than the sum of its radii; two arms only with ``bar_pairs``.
    With ``depth``: the summed overlap at p0 instead, (sum, -1, -1).

    Pairs that never count (:func:`_exempt`): with ``kit`` those the kit's
    envelope leaves to its exact check, else the rods' (any two parts of one
    graph edge, or of one joint), tested before the pair's solver is called. Only pairs
    with a box marked ``changed`` (N,) are solved (all ones: every pair, swept slab by
    slab across the second axis, :func:`linkcad.collision.sweep_kernels.slabs`). When
    few are, only their pairs are enumerated, among the boxes that meet the changed
    ones' union box (:func:`near_changed`; a moved sphere sample's 92 changed boxes of
    2,128 meet 152): forward along the sorted axis to each box's upper end, from a
    changed box to every box and from the others to the changed ones only (each pair
    once, from the box sorted first; a scan back from each changed box as far as the
    longest box reaches tested 2.5x the boxes).

    ``hits`` (H, 3) float: with H > 0 every pair is solved over all of [p0, p1] and
    each contact is recorded (phi, i, j); the fourth item returned is their count,
    or -1 when more than H were found (then only the best is known).
    """
    K = lo.shape[0] - seg.shape[0]
    N = lo.shape[0]
    coef = np.empty(5)
    work = new_work()
    best, bi, bj, total = np.inf, -1, -1, 0.0
    nh = 0 if hits.shape[0] > 0 and not depth else -1
    collect = nh == 0
    c0, s0 = np.cos(p0), np.sin(p0)
    n_changed = 0
    for k in range(N):
        n_changed += changed[k]
    if depth or 4 * n_changed >= N:  # every pair, slab by slab (:func:`slabs`: a shell's
        order, sb = _sorted_boxes(lo, hi, np.arange(N))  # boxes overlap on any one axis)
        start, entries, first = slabs(sb)
        for s in range(start.shape[0] - 1):
            for x in range(start[s], start[s + 1]):
                a = entries[x]
                top, y0, y1, z0, z1 = sb[a, 1], sb[a, 2], sb[a, 3], sb[a, 4], sb[a, 5]
                for q in range(x + 1, start[s + 1]):
                    b = entries[q]
                    if sb[b, 0] > top:
                        break
                    if _apart(sb, b, y0, y1, z0, z1) or (first[a] if y0 >= sb[b, 2] else
                                                         first[b]) != s:
                        continue
                    i0, j0 = order[a], order[b]
                    i, j = min(i0, j0), max(i0, j0)
                    if not (changed[i] or changed[j]) or _exempt(edge, joint, seg, n_arms, K,
                                                                 i, j, kit):
                        continue  # (tested here: a call with all pair_contact's arrays costs 4x)
                    phi = pair_contact(O, A, B, edge, joint, seg, seg_r, n_arms, K, N, r,
                                       bar_pairs, i, j, p0, p1 if collect else min(p1, best),
                                       tol, depth, kit, c0, s0, coef, work)
                    if depth:
                        total += phi
                    else:
                        best, bi, bj, nh = _keep(phi, i, j, N, best, bi, bj, hits, nh)
        return (total, -1, -1, 0) if depth else (best, bi, bj, nh)
    if n_changed == 0:
        return best, bi, bj, nh
    order, sb = _sorted_boxes(lo, hi, near_changed(lo, hi, changed))
    M = order.shape[0]
    nxt = np.empty(M + 1, np.int64)  # the first changed box at or after each place
    nxt[M] = M
    for a in range(M - 1, -1, -1):
        nxt[a] = a if changed[order[a]] else nxt[a + 1]
    for a in range(M):  # forward from each box: a changed one to every box, else to the
        i0, own = order[a], changed[order[a]]  # changed ones (each pair once)
        top, y0, y1, z0, z1 = sb[a, 1], sb[a, 2], sb[a, 3], sb[a, 4], sb[a, 5]
        b = a + 1 if own else nxt[a + 1]
        while b < M and sb[b, 0] <= top:
            if not _apart(sb, b, y0, y1, z0, z1):
                i, j = min(i0, order[b]), max(i0, order[b])
                if not _exempt(edge, joint, seg, n_arms, K, i, j, kit):
                    phi = pair_contact(O, A, B, edge, joint, seg, seg_r, n_arms, K, N, r,
                                       bar_pairs, i, j, p0, p1 if collect else min(p1, best),
                                       tol, False, kit, c0, s0, coef, work)
                    best, bi, bj, nh = _keep(phi, i, j, N, best, bi, bj, hits, nh)
            b = b + 1 if own else nxt[b + 1]
    return best, bi, bj, nh


@njit(cache=True)
def pairs_depth(O, A, B, edge, joint, seg, seg_r, n_arms, K, r, bar_pairs, kit, pairs, phi):
    """Summed overlap at phi of the box pairs ``pairs`` (m, 2) int (boxes as
    :func:`sweep`'s, K particles first), each once, mm: the terms these pairs add to
    :func:`sweep`'s ``depth`` sum, so a lower bound of it."""
    N = K + seg.shape[0]
    c0, s0 = np.cos(phi), np.sin(phi)
    coef, work = np.empty(5), np.empty((0, 0))
    total = 0.0
    for k in range(pairs.shape[0]):
        i, j = min(pairs[k, 0], pairs[k, 1]), max(pairs[k, 0], pairs[k, 1])
        total += pair_contact(O, A, B, edge, joint, seg, seg_r, n_arms, K, N, r, bar_pairs,
                              i, j, phi, phi, 0.0, True, kit, c0, s0, coef, work)
    return total


@njit(cache=True)
def joint_boxes(O, A, B, K, seg, seg_r, p0, p1, r_joint):
    """AABBs of the K joint particles (inflated by ``r_joint``), then of the segments
    (by their radii), over phi in [p0, p1]: (N, 3) lo and hi, mm, relative to the centre.

    A row moves as ``O + A cos(phi) + B sin(phi)``; per coordinate that is
    ``R cos(phi - phi0)``, extreme at the interval's ends or where its slope turns.
    """
    n = O.shape[0]
    plo, phi_ = np.empty((n, 3)), np.empty((n, 3))
    c0, s0, c1, s1 = np.cos(p0), np.sin(p0), np.cos(p1), np.sin(p1)
    for k in range(n):
        for d in range(3):
            x, y = A[k, d], B[k, d]
            v0, v1 = x * c0 + y * s0, x * c1 + y * s1
            b0, b1 = min(v0, v1), max(v0, v1)
            g0, g1 = y * c0 - x * s0, y * c1 - x * s1
            if g0 > 0.0 and g1 < 0.0:
                b1 = max(b1, np.sqrt(x * x + y * y))
            elif g0 < 0.0 and g1 > 0.0:
                b0 = min(b0, -np.sqrt(x * x + y * y))
            plo[k, d], phi_[k, d] = O[k, d] + b0, O[k, d] + b1
    S = seg.shape[0]
    lo, hi = np.empty((K + S, 3)), np.empty((K + S, 3))
    for k in range(K):
        for d in range(3):
            lo[k, d], hi[k, d] = plo[k, d] - r_joint, phi_[k, d] + r_joint
    for m in range(S):
        a, b, w = seg[m, 0], seg[m, 1], seg_r[m]
        for d in range(3):
            lo[K + m, d] = min(plo[a, d], plo[b, d]) - w
            hi[K + m, d] = max(phi_[a, d], phi_[b, d]) + w
    return lo, hi

