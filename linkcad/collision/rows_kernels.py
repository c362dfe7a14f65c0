"""Compiled assembly of the thick-part rows (numba): the joint particles, the cranks'
corners and the arm segments of :func:`linkcad.collision.thick_parts.rows`.

An optimiser asks for the rows of every sample; in numpy they are some forty small
array operations (about 300 us on the 120-unit sphere), in one loop here. The same
rows, ids, segments and keys, in the same order, as the numpy form
(``rows(..., compiled=False)``), which the tests hold it to.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def particle_rows(p, n, L, v, center, bar_ends, bar_hinge, normal, bar_unit, z,
                  cb, ck, a1, a2, arm, n_tracks, with_arms):
    """Rows of the bars' particles (3 per bar: end 0, end 1, hinge), then 3 per crank
    (the pad's end twice, the ramp's end), with the segments of the arms.

    Parameters
    ----------
    z : (B, 3) float, mm
        The layers of each bar's end 0, end 1 and hinge.
    cb, ck, a1, a2, arm : (n,) int, int, float, float, float
        The cranks (:func:`linkcad.linkage.cranks.cranks`).
    with_arms : bool
        Whether the bars are thick (segments and crank rows); else particles only.

    Returns
    -------
    O, A, B : (R, 3) float, mm
    edge, joint : (R,) int
    seg : (S, 2) int
    seg_bar : (S,) int
    row_keys : (R,) int
    box_keys : (R + S,) int
    """
    nb = bar_ends.shape[0]
    K = 3 * nb
    nc = cb.shape[0] if with_arms else 0
    R = K + 3 * nc
    O, A, B = np.zeros((R, 3)), np.zeros((R, 3)), np.zeros((R, 3))
    edge, joint = np.empty(R, np.int64), np.empty(R, np.int64)
    for b in range(nb):
        u = bar_unit[b]
        for k in range(3):
            r = 3 * b + k
            edge[r] = u // 2
            for d in range(3):
                O[r, d] = z[b, k] * normal[u, d]
            if k < 2:
                t, s = bar_ends[b, k, 0], bar_ends[b, k, 1]
                sL = s * L[t]
                for d in range(3):
                    A[r, d] = p[t, d] - center[d]
                    B[r, d] = sL * n[t, d]
                joint[r] = 2 * t + (1 if s > 0 else 0)
            else:
                h = bar_hinge[b]
                for d in range(3):
                    A[r, d] = v[h, d] - center[d]
                joint[r] = -1 - h
    crank = np.zeros((nb, 2), np.bool_)
    for i in range(nc):
        crank[cb[i], ck[i]] = True
    n_straight = 2 * nb - nc if with_arms else 0
    S = n_straight + 3 * nc
    seg, seg_bar = np.empty((S, 2), np.int64), np.empty(S, np.int64)
    box_keys = np.empty(K + S, np.int64)
    row_keys = np.empty(R, np.int64)
    for r in range(K):
        box_keys[r] = r
        row_keys[r] = r
    if not with_arms:
        return O, A, B, edge, joint, seg, seg_bar, row_keys, box_keys
    q = 0
    for b in range(nb):  # the straight arms, by bar then end
        for k in range(2):
            if not crank[b, k]:
                seg[q, 0], seg[q, 1] = 3 * b + k, 3 * b + 2
                seg_bar[q] = b
                box_keys[K + q] = K + 2 * b + k
                q += 1
    for m in range(3):  # pads, ramps, bodies
        for i in range(nc):
            b, k, f = cb[i], ck[i], K + 3 * i
            if m == 0:
                seg[q, 0], seg[q, 1] = 3 * b + k, f
            elif m == 1:
                seg[q, 0], seg[q, 1] = f + 1, f + 2
            else:
                seg[q, 0], seg[q, 1] = f + 2, 3 * b + 2
            seg_bar[q] = b
            box_keys[K + q] = K + 2 * nb + 3 * (2 * b + k) + m
            q += 1
    for i in range(nc):
        b, k = cb[i], ck[i]
        u = bar_unit[b]
        t, s = bar_ends[b, k, 0], bar_ends[b, k, 1]
        h = bar_hinge[b]
        sL = s * L[t]
        r0 = K + 3 * i
        own = 2 * n_tracks + 2 * (2 * b + k)  # ramp and body: not the hub's
        for j in range(3):
            f = (a1[i] if j < 2 else a2[i]) / arm[i]
            zz = z[b, k] if j < 2 else z[b, 2]
            for d in range(3):
                Ae, Be, Ah = p[t, d] - center[d], sL * n[t, d], v[h, d] - center[d]
                O[r0 + j, d] = zz * normal[u, d]
                A[r0 + j, d] = (1 - f) * Ae + f * Ah
                B[r0 + j, d] = (1 - f) * Be
            edge[r0 + j] = edge[3 * b]
            joint[r0 + j] = joint[3 * b + k] if j == 0 else own
            row_keys[r0 + j] = K + 3 * (2 * b + k) + j
    return O, A, B, edge, joint, seg, seg_bar, row_keys, box_keys
