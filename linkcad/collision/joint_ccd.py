"""Continuous collision detection of the thick parts: joints (the fixed particles
of paper 5.3) and bars on their layers.

The bar CCD (:mod:`linkcad.collision.ccd`) has zero thickness and puts every bar on its
unit plane. The kit stacks bars on layers 10-50 mm off those planes, where
joints meet joints, joints sit on other bars and plates cross, often
already at the expanded state. Bending (:mod:`linkcad.deform.model`) moves a bar a
printable 3 mm at most: it cannot move a joint, cannot clear the 5 mm of an
M3 joint and bar, and cannot undo dozens of crossings at once. This module
finds where the first of these contacts happens, so that the optimiser
(:mod:`linkcad.optimize.anneal`) moves it away and scores what the parts can do.

Model (:mod:`linkcad.collision.thick_parts`): joints of radius ``r`` at each
bar's endpoints and hinge on its layer ``z`` (the kit's stacking rule,
:mod:`linkcad.linkage.layers`), the arms between them of radius ``r_b``, and
each joint's hardware along its axis as segments of radius ``r``. With the
kit's sizes these are the kit's capsules (what ends its claimed range); with
``kit=False`` the bend's fixed particles and centrelines
(:func:`linkcad.deform.model.make_chains`). Relative to the centre a point
moves as ``O + cos(phi) A + sin(phi) B`` with ``phi = acos(alpha)``.

- Joint pairs: the squared distance minus ``(2 r)^2`` is a trigonometric
  polynomial of degree 2, ``g = a0 + a1 cos phi + b1 sin phi + a2 cos 2 phi
  + b2 sin 2 phi``, with ``|g'| <= |(a1, b1)| + 2 |(a2, b2)|``.
- Joint against a segment (arm or axis): the point-segment distance minus
  the radii, whose slope is at most the particle's larger relative speed to
  either end (``|(dA, dB)|``; every point of the segment is a convex
  combination).
- Segment against segment: the segment-segment distance minus the radii,
  with the largest relative speed of two of their ends.

Each one's first negative phi is found by bisection with its Lipschitz bound,
which proves every skipped interval clear (no contact is missed, however
brief). Pairs that never count are those of the rods and the kit: bars of one
graph edge (its two coplanar units), and parts at the same joint (one bolt
stack or hub).

Search: alpha intervals from alpha_max down, as the bar CCD's broad phase.
Over each, a sort and sweep of swept boxes (particles inflated by ``r``,
arms by ``r_b``) gives the pairs to solve; the first interval with a contact
holds the earliest.
"""

import numpy as np
from numba import njit

from linkcad.collision.broadphase import point_boxes
from linkcad.collision.sweep_kernels import sweep_order
from linkcad.collision.thick_parts import rows

INTERVALS = 16  # over phi in [0, pi / 2], as the bar CCD's
PHI_TOL = 1e-11  # rad: the contact phi is found to this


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
    c, s = np.cos(phi), np.sin(phi)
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
    c, s = np.cos(phi), np.sin(phi)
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
def _h(mode, c, O, A, B, i0, i1, j0, j1, reach, phi):
    """mode 0: g(phi) of the coefficients c; 1: distance of particle i0 to segment
    j0-j1; 2: of segments i0-i1 and j0-j1; (1, 2: minus reach)."""
    if mode == 0:
        return _g(c, phi)
    if mode == 1:
        return _point_segment(O, A, B, i0, j0, j1, phi) - reach
    return _segment_segment(O, A, B, i0, i1, j0, j1, phi) - reach


@njit(cache=True)
def _first(mode, c, O, A, B, i0, i1, j0, j1, reach, lip, p0, p1, tol):
    """Smallest phi in [p0, p1] with h(phi) < 0 (to ``tol``), or inf; ``lip`` bounds |h'|.

    Depth first, left half first; an interval is skipped only when the
    Lipschitz bound proves h >= 0 on all of it.
    """
    h0 = _h(mode, c, O, A, B, i0, i1, j0, j1, reach, p0)
    if h0 < 0:
        return p0
    su, sw, shu, shw = np.empty(256), np.empty(256), np.empty(256), np.empty(256)
    su[0], sw[0], shu[0], shw[0] = p0, p1, h0, _h(mode, c, O, A, B, i0, i1, j0, j1, reach, p1)
    n = 1
    while n:
        n -= 1
        u, w, hu, hw = su[n], sw[n], shu[n], shw[n]
        if hu + hw - lip * (w - u) >= 0:  # min over [u, w] >= (hu + hw - lip (w - u)) / 2
            continue
        if w - u <= tol:
            if hw < 0:
                return w
            continue
        m = 0.5 * (u + w)
        hm = _h(mode, c, O, A, B, i0, i1, j0, j1, reach, m)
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
def first_negative(c, p0, p1, tol):
    """Smallest phi in [p0, p1] where the pair polynomial g (coefficients c) < 0, or inf."""
    r1 = np.sqrt(c[1] * c[1] + c[2] * c[2])
    r2 = np.sqrt(c[3] * c[3] + c[4] * c[4])
    if c[0] - r1 - r2 >= 0:  # g >= 0 for every phi
        return np.inf if _g(c, p0) >= 0 else p0
    return _first(0, c, _NONE, _NONE, _NONE, 0, 0, 0, 0, 0.0, r1 + 2 * r2, p0, p1, tol)


@njit(cache=True, inline="always")
def _speed(A, B, i, j):
    """Bound on the relative speed |d/dphi (x_i - x_j)| of two particles."""
    s = 0.0
    for k in range(3):
        a, b = A[i, k] - A[j, k], B[i, k] - B[j, k]
        s += a * a + b * b
    return np.sqrt(s)


@njit(cache=True)
def first_touch(O, A, B, p, e0, e1, reach, p0, p1, tol):
    """Smallest phi in [p0, p1] where particle p comes within ``reach`` of the
    segment e0-e1, or inf. Its distance is Lipschitz with the larger relative
    speed of p to either end (the segment's points are convex combinations)."""
    lip = max(_speed(A, B, p, e0), _speed(A, B, p, e1))
    return _first(1, _NONE[0], O, A, B, p, p, e0, e1, reach, lip, p0, p1, tol)


@njit(cache=True)
def first_cross(O, A, B, a0, a1, b0, b1, reach, p0, p1, tol):
    """Smallest phi in [p0, p1] where the segments a0-a1 and b0-b1 come within
    ``reach``, or inf; Lipschitz with the largest relative speed of two ends."""
    lip = max(max(_speed(A, B, a0, b0), _speed(A, B, a0, b1)),
              max(_speed(A, B, a1, b0), _speed(A, B, a1, b1)))
    return _first(2, _NONE[0], O, A, B, a0, a1, b0, b1, reach, lip, p0, p1, tol)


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


@njit(cache=True)
def _sweep(O, A, B, lo, hi, edge, joint, seg, seg_r, n_arms, r, bar_pairs, p0, p1, tol, depth,
           kit, changed):
    """Earliest contact phi in [p0, p1] among pairs whose boxes meet; (phi, i, j).

    Boxes 0..K-1 are the joint particles (radius ``r``), K.. the segments
    ``seg`` (row ids of their two ends; the first ``n_arms`` are the bars'
    arms, the rest the joints' hardware axes), of radius ``seg_r``. A pair
    meets closer than the sum of its radii; two arms only with ``bar_pairs``.
    With ``depth``: the summed overlap at p0 instead, (sum, -1, -1).

    Pairs that never count (:func:`_exempt`): with ``kit`` those the kit's
    envelope leaves to its exact check, else the rods' (any two parts of one
    graph edge, or of one joint). Only pairs with a box marked ``changed`` (N,) are
    solved (all ones: every pair).
    """
    K = lo.shape[0] - seg.shape[0]
    N = lo.shape[0]
    ax, ay, az, order = sweep_order(lo, hi)
    coef = np.empty(5)
    best, bi, bj, total = np.inf, -1, -1, 0.0
    c0, s0 = np.cos(p0), np.sin(p0)
    for a in range(N):
        i0 = order[a]
        top = hi[i0, ax]
        for b in range(a + 1, N):
            j0 = order[b]
            if lo[j0, ax] > top:
                break
            if min(hi[j0, ay], hi[i0, ay]) < max(lo[j0, ay], lo[i0, ay]) or \
                    min(hi[j0, az], hi[i0, az]) < max(lo[j0, az], lo[i0, az]):
                continue
            i, j = min(i0, j0), max(i0, j0)
            if not (changed[i] or changed[j]) or _exempt(edge, joint, seg, n_arms, K, i, j, kit):
                continue
            if j < K:
                reach = 2 * r
                if depth:
                    x, y = _at(O, A, B, i, c0, s0), _at(O, A, B, j, c0, s0)
                    d = np.sqrt((x[0] - y[0]) ** 2 + (x[1] - y[1]) ** 2 + (x[2] - y[2]) ** 2)
                    total += max(0.0, reach - d)
                    continue
                _coefficients(O, A, B, i, j, reach * reach, coef)
                phi = first_negative(coef, p0, min(p1, best), tol)
            elif i < K:
                e0, e1 = seg[j - K, 0], seg[j - K, 1]
                reach = r + seg_r[j - K]
                if depth:
                    total += max(0.0, reach - _point_segment(O, A, B, i, e0, e1, p0))
                    continue
                phi = first_touch(O, A, B, i, e0, e1, reach, p0, min(p1, best), tol)
            else:
                if i - K < n_arms and j - K < n_arms and not bar_pairs:
                    continue
                a0, a1 = seg[i - K, 0], seg[i - K, 1]
                e0, e1 = seg[j - K, 0], seg[j - K, 1]
                reach = seg_r[i - K] + seg_r[j - K]
                if depth:
                    total += max(0.0, reach - _segment_segment(O, A, B, a0, a1, e0, e1, p0))
                    continue
                phi = first_cross(O, A, B, a0, a1, e0, e1, reach, p0, min(p1, best), tol)
            if phi < best or (phi == best and i * N + j < bi * N + bj):
                best, bi, bj = phi, i, j
    return (total, -1, -1) if depth else (best, bi, bj)


def _boxes(O, A, B, K, seg, seg_r, p0, p1, r_joint):
    """Inflated boxes of the K joint particles, then of the segments."""
    lo, hi = point_boxes(A, B, p0, p1)
    lo, hi = O + lo, O + hi
    blo, bhi = [lo[:K] - r_joint], [hi[:K] + r_joint]
    if len(seg):
        blo.append(np.minimum(lo[seg[:, 0]], lo[seg[:, 1]]) - seg_r[:, None])
        bhi.append(np.maximum(hi[seg[:, 0]], hi[seg[:, 1]]) + seg_r[:, None])
    return np.concatenate(blo), np.concatenate(bhi)


def earliest_joint_contact(linkage, model, floor=None, intervals=INTERVALS, bar_z=None,
                           base=None, state=False):
    """Largest alpha in [max(alpha_min, floor), alpha_max] where two joints overlap,
    a joint meets another bar, or two thick bars meet on their layers.

    Parameters
    ----------
    linkage : linkcad.linkage.Linkage
    model : JointModel
    floor : float or None
        Contacts below it are not wanted (e.g. below the bars' earliest
        collision): the search stops there.
    bar_z : (B,) float, mm, or None
        ``model.bar_z(linkage)``, when the caller has it already.
    base : ContactSearch or None
        A previous search on a linkage of the same rows (an optimiser's last
        sample): pairs whose parts did not move are taken as proven clear where
        it proved them, so only pairs with a moved part are solved there.
    state : bool
        Also return this search's :class:`ContactSearch` (for the next ``base``).

    Returns
    -------
    alpha : float or None
        alpha_max itself when they already overlap there.
    bars : (int, int) or None
        The two bars (of the joints, the joint's and the one it meets, or the
        two that meet).
    kind : {"joints", "joint-bar", "bar-bar", "crank"} or None
        A joint's hardware axis counts as the joint; "crank": a unit's lower crank
        and its partner's far arm (:func:`linkcad.linkage.cranks.partner_limit`).
    search : ContactSearch
        Only with ``state``.
    """
    lo_a, hi_a = (float(a) for a in linkage.alpha_range)
    if floor is not None:
        lo_a = max(lo_a, float(floor))
    p0, p1 = np.arccos(min(hi_a, 1.0)), np.arccos(max(lo_a, 0.0))
    if not p1 >= p0:
        return (None, None, None) + ((None,) if state else ())
    z = model.layer_rows(linkage) if bar_z is None else np.asarray(bar_z, float)
    st = rows(linkage, model, z)
    K, seg_bar = st[8], st[9]
    phi, i, j = _search(st, model, p0, p1, intervals, base)
    search = ContactSearch(st, p0, phi if np.isfinite(phi) else p1, (phi, i, j))
    found = None, None, None
    if np.isfinite(phi):
        n_arms = st[7]
        arm = [k >= K and k - K < n_arms for k in (i, j)]
        kind = "bar-bar" if all(arm) else "joint-bar" if any(arm) else "joints"
        bars = tuple(int(k // 3 if k < K else seg_bar[k - K]) for k in (i, j))
        found = float(np.cos(phi)) if phi > p0 else hi_a, bars, kind
    if model.kit and model.hardware is not None and model.chirality is not None:
        from linkcad.linkage.cranks import partner_limit

        z = np.repeat(z[:, None], 3, axis=1) if z.ndim == 1 else z
        a, bars = partner_limit(linkage, z, model.hardware,
                                lo_a if found[0] is None else found[0], hi_a)
        if a is not None:
            found = a, bars, "crank"
    return found + ((search,) if state else ())


class ContactSearch:
    """What one thick-part search proved: every pair clear over phi in [p0, end)
    (``end`` the contact's phi, or the search's end), and the contact (phi, i, j)."""

    def __init__(self, st, p0, end, hit):
        self.rows, self.p0, self.end, self.hit = st, p0, end, hit

    def moved(self, st):
        """(N,) bool per box (particles, then segments) whose part differs in ``st``, or
        None when the rows do not correspond (another layout: search afresh)."""
        old = self.rows
        if len(st[0]) != len(old[0]) or len(st[5]) != len(old[5]) or st[7:9] != old[7:9] \
                or not (np.array_equal(st[3], old[3]) and np.array_equal(st[4], old[4])
                        and np.array_equal(st[5], old[5])):
            return None
        row = np.any((st[0] != old[0]) | (st[1] != old[1]) | (st[2] != old[2]), axis=1)
        seg = st[5]
        K = st[8]
        box = np.empty(K + len(seg), np.bool_)
        box[:K] = row[:K]
        box[K:] = row[seg[:, 0]] | row[seg[:, 1]] | (st[6] != old[6])
        return box


def _search(st, model, p0, p1, intervals, base=None):
    """Earliest (phi, i, j) over [p0, p1]; with a ``base`` ContactSearch, unmoved pairs
    are solved only where ``base`` did not prove them clear."""
    if base is None or (moved := base.moved(st)) is None:
        return _sweep_range(st, model, p0, p1, intervals, None)
    best = np.inf, -1, -1
    if p0 < base.p0:  # a longer range than base's: all pairs there
        best = _sweep_range(st, model, p0, min(base.p0, p1), intervals, None)
        if np.isfinite(best[0]):
            return best
    a, b = max(p0, base.p0), min(base.end, p1)
    if b >= a and moved.any():
        best = _sweep_range(st, model, a, b, intervals, moved)
    hit_phi, hi_, hj = base.hit
    if np.isfinite(hit_phi) and p0 <= hit_phi <= p1 and not (moved[hi_] or moved[hj]):
        if (hit_phi, hi_, hj) < best:
            best = hit_phi, hi_, hj
        return best
    if np.isfinite(best[0]):
        return best
    start = max(base.end, p0)
    if start >= p1 and not (np.isfinite(hit_phi) and hit_phi <= p1):
        return np.inf, -1, -1  # base searched past p1: nothing
    return _sweep_range(st, model, start, p1, intervals, None)


def _sweep_range(st, model, p0, p1, intervals, changed):
    """Earliest (phi, i, j) over [p0, p1] by intervals (the first with a contact holds
    it), solving only pairs with a ``changed`` box (None: all)."""
    O, A, B, edge, joint, seg, seg_r, n_arms, K, seg_bar = st
    if changed is None:
        changed = np.ones(K + len(seg), np.bool_)
    n = max(1, int(np.ceil(intervals * (p1 - p0) / (np.pi / 2) - 1e-9)))
    grid = np.linspace(p0, p1, n + 1)
    for u, w in zip(grid[:-1], grid[1:]):
        lo, hi = _boxes(O, A, B, K, seg, seg_r, u, w, model.radius)
        phi, i, j = _sweep(O, A, B, lo, hi, edge, joint, seg, seg_r, n_arms, model.radius,
                           model.bar_pairs, u, w, PHI_TOL, False, model.stack is not None,
                           changed)
        if np.isfinite(phi):
            return phi, int(i), int(j)
    return np.inf, -1, -1


def overlap_depth(linkage, model, alpha, bar_z=None):
    """Summed overlap (reach - distance) of the joints, joints on bars and thick bars
    that overlap at alpha, mm (0: none).

    Where they already overlap at alpha_max the earliest contact is flat in
    the linkage's shape; this measure tells an optimiser which way is apart.
    """
    O, A, B, edge, joint, seg, seg_r, n_arms, K, _ = rows(linkage, model, bar_z)
    phi = float(np.arccos(np.clip(alpha, 0.0, 1.0)))
    lo, hi = _boxes(O, A, B, K, seg, seg_r, phi, phi, model.radius)
    return float(_sweep(O, A, B, lo, hi, edge, joint, seg, seg_r, n_arms, model.radius,
                        model.bar_pairs, phi, phi, PHI_TOL, True, model.stack is not None,
                        np.ones(len(lo), np.bool_))[0])


