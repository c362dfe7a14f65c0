"""Compiled kernels of the thick parts' rows (numba): their box at a pose, which of them
a sample moved, and the hardware axes' rows.

Each has a numpy twin that the tests hold it to: :func:`linkcad.collision.thick_parts.
parts_boxes` and :func:`~linkcad.collision.hardware_axes.axes` (``compiled=False``) and
:meth:`linkcad.collision.joint_ccd.ContactSearch.moved` (``compiled=False``). An
optimiser asks them of every sample, where numpy's small-array calls cost more than
the arithmetic.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def parts_extent(O, A, B, rad, center, alpha):
    """Bounding box of the rows ``center + O + alpha A + sqrt(1 - alpha^2) B``, each
    inflated by its radius ``rad`` (N,): (3,) lo and hi, mm (the numpy twin is
    :func:`linkcad.collision.thick_parts.parts_boxes` with ``compiled=False``)."""
    s = np.sqrt(max(0.0, 1.0 - alpha * alpha))
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for k in range(O.shape[0]):
        for d in range(3):
            x = center[d] + O[k, d] + alpha * A[k, d] + s * B[k, d]
            lo[d] = min(lo[d], x - rad[k])
            hi[d] = max(hi[d], x + rad[k])
    return lo, hi


@njit(cache=True)
def moved_boxes(O, A, B, edge, joint, seg, seg_r, oO, oA, oB, oedge, ojoint, oseg, oseg_r,
                r, b, K, tol):
    """Per box (particles, then segments), whether its part is new or differs from the
    old search's (:meth:`linkcad.collision.joint_ccd.ContactSearch.moved`, whose numpy
    form is its twin): ``r`` the old index of each row (-1: new), ``b`` of each box; a row
    whose O, A and B each moved by ``tol`` (mm) or less is the same row."""
    n = O.shape[0]
    row = np.empty(n, np.bool_)
    for k in range(n):
        q = r[k]
        if q < 0:
            row[k] = True
            continue
        diff = edge[k] != oedge[q] or joint[k] != ojoint[q]
        for d in range(3):
            diff = diff or abs(O[k, d] - oO[q, d]) > tol or abs(A[k, d] - oA[q, d]) > tol \
                or abs(B[k, d] - oB[q, d]) > tol
        row[k] = diff
    S = seg.shape[0]
    box = np.empty(K + S, np.bool_)
    for k in range(K):
        box[k] = row[k]
    for m in range(S):
        q = b[K + m] - K
        same = q >= 0 and seg_r[m] == oseg_r[q] and r[seg[m, 0]] == oseg[q, 0] and \
            r[seg[m, 1]] == oseg[q, 1]
        box[K + m] = not same or row[seg[m, 0]] or row[seg[m, 1]]
    return box


@njit(cache=True)
def axis_rows(members, member_rows, end, track, hinge, side, unit, hub, zr, plane_normal,
              bar_unit, p, L, n, v, center, reach, hub_reach):
    """The joints' hardware axes as pairs of particle rows (O, A, B), (2S, 3) each, mm:
    :func:`linkcad.collision.hardware_axes.axes` compiled (its numpy form is the twin).
    ``zr``: the layers (B, 3) raveled; the rest are :func:`~linkcad.collision.hardware_axes.
    axis_groups` and the linkage's arrays."""
    S, W = members.shape
    O, A, B = np.empty((2 * S, 3)), np.empty((2 * S, 3)), np.empty((2 * S, 3))
    for g in range(S):
        u = unit[g]
        lo, hi, far, best = np.inf, -np.inf, 0.0, -1.0
        for k in range(W):
            b = members[g, k]
            if b < 0:
                continue
            nb = bar_unit[b]
            f = plane_normal[nb, 0] * plane_normal[u, 0] + plane_normal[nb, 1] * \
                plane_normal[u, 1] + plane_normal[nb, 2] * plane_normal[u, 2]
            sg = 1.0 if f > 0 else (-1.0 if f < 0 else 1.0)
            zz = zr[member_rows[g, k]] * sg
            lo, hi = min(lo, zz), max(hi, zz)
            if abs(zz) > best:
                best, far = abs(zz), zz
        lo, hi = lo - reach, hi + reach
        if hub[g]:
            lo = 0.0 if far >= 0 else far - hub_reach
            hi = far + hub_reach if far >= 0 else 0.0
        t = track[g]
        for d in range(3):
            if end[g]:
                a, bb = p[t, d] - center[d], (side[g] * L[t]) * n[t, d]
            else:
                a, bb = v[hinge[g], d] - center[d], 0.0
            O[2 * g, d], O[2 * g + 1, d] = lo * plane_normal[u, d], hi * plane_normal[u, d]
            A[2 * g, d], A[2 * g + 1, d] = a, a
            B[2 * g, d], B[2 * g + 1, d] = bb, bb
    return O, A, B
