"""Compiled per-edge construction of a linkage (paper 4.2), for the annealer's inner loop.

:func:`linkcad.linkage.build_linkage` calls this for every edge and
:func:`linkcad.linkage.rebuild_linkage` for the edges whose nodes changed;
per edge it is a few dozen flops, so numpy's per-call overhead (about 60
calls of 3-5 us each) cost more than the mathematics. Each edge's parts
depend on its own two nodes only.
"""

import numpy as np
from numba import njit

FLAT, SHORT = 1, 2  # per-edge status: tracks span no plane; zero-length polygon side


@njit(cache=True, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def edge_rows(points, edges, normals, L, rows, size):
    """Mid tracks, hinges, unit planes and bars of graph edges ``rows``.

    Returns
    -------
    pk, nk : (m, 3) float
    Lk : (m,) float
    hinge, plane_normal : (2m, 3) float
    bar_ends : (4m, 2, 2) int
    unit_tracks : (2m, 2) int
    status : (m,) int
        0, FLAT or SHORT (the row's other outputs are then undefined).
    """
    nn = len(points)
    m = len(rows)
    pk = np.empty((m, 3))
    nk = np.empty((m, 3))
    Lk = np.empty(m)
    hinge = np.empty((2 * m, 3))
    plane = np.empty((2 * m, 3))
    bar_ends = np.empty((4 * m, 2, 2), np.int64)
    unit_tracks = np.empty((2 * m, 2), np.int64)
    status = np.zeros(m, np.int64)
    cand = np.empty((2, 2, 3))
    for r in range(m):
        e = rows[r]
        i, j = edges[e, 0], edges[e, 1]
        d0, d1, d2 = points[j, 0] - points[i, 0], points[j, 1] - points[i, 1], points[j, 2] - points[i, 2]
        dn = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        d0, d1, d2 = d0 / dn, d1 / dn, d2 / dn
        a0, a1, a2 = _cross(normals[i, 0], normals[i, 1], normals[i, 2], d0, d1, d2)
        b0, b1, b2 = _cross(normals[j, 0], normals[j, 1], normals[j, 2], d0, d1, d2)
        if a0 * b0 + a1 * b1 + a2 * b2 < 0:
            b0, b1, b2 = -b0, -b1, -b2
        N0, N1, N2 = a0 + b0, a1 + b1, a2 + b2
        Nn = np.sqrt(N0 * N0 + N1 * N1 + N2 * N2)
        if Nn < 1e-9:
            status[r] = FLAT
            continue
        N0, N1, N2 = N0 / Nn, N1 / Nn, N2 / Nn
        for k, node in enumerate((i, j)):
            w0, w1, w2 = _cross(N0, N1, N2, normals[node, 0], normals[node, 1], normals[node, 2])
            for c in range(2):
                sgn = L[node] if c == 0 else -L[node]
                cand[k, c, 0] = points[node, 0] + sgn * w0
                cand[k, c, 1] = points[node, 1] + sgn * w1
                cand[k, c, 2] = points[node, 2] + sgn * w2
        best, ci, cj = np.inf, 0, 0
        for u in range(2):  # closest pair of side endpoints, first on ties
            for w in range(2):
                g = np.sqrt((cand[0, u, 0] - cand[1, w, 0]) ** 2 + (cand[0, u, 1] - cand[1, w, 1]) ** 2
                            + (cand[0, u, 2] - cand[1, w, 2]) ** 2)
                if g < best:
                    best, ci, cj = g, u, w
        vi, vj = cand[0, ci], cand[1, cj]
        s0, s1, s2 = vj[0] - vi[0], vj[1] - vi[1], vj[2] - vi[2]
        sl = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        if sl <= 1e-9 * size:
            status[r] = SHORT
            continue
        k0, k1, k2 = _cross(N0, N1, N2, s0, s1, s2)
        kn = np.sqrt(k0 * k0 + k1 * k1 + k2 * k2)
        k0, k1, k2 = k0 / kn, k1 / kn, k2 / kn
        if (k0 * (normals[i, 0] + normals[j, 0]) + k1 * (normals[i, 1] + normals[j, 1])
                + k2 * (normals[i, 2] + normals[j, 2])) < 0:
            k0, k1, k2 = -k0, -k1, -k2
        nk[r, 0], nk[r, 1], nk[r, 2] = k0, k1, k2
        for c in range(3):
            pk[r, c] = 0.5 * (vi[c] + vj[c])
        Lk[r] = 0.5 * sl
        mid = nn + e
        # units 2e (node i, hinge vi) and 2e + 1 (node j, hinge vj); bars 2u, 2u + 1
        for k, node in enumerate((i, j)):
            u = 2 * r + k
            h = cand[k, ci] if k == 0 else cand[k, cj]
            for c in range(3):
                hinge[u, c] = h[c]
            plane[u, 0], plane[u, 1], plane[u, 2] = N0, N1, N2
            # side of each track whose arm turns the same way as the other bar's
            x0, x1, x2 = _cross(N0, N1, N2, points[node, 0] - h[0], points[node, 1] - h[1],
                                points[node, 2] - h[2])
            sn = 1 if normals[node, 0] * x0 + normals[node, 1] * x1 + normals[node, 2] * x2 > 0 else -1
            x0, x1, x2 = _cross(N0, N1, N2, pk[r, 0] - h[0], pk[r, 1] - h[1], pk[r, 2] - h[2])
            sm = 1 if k0 * x0 + k1 * x1 + k2 * x2 > 0 else -1
            unit_tracks[u, 0], unit_tracks[u, 1] = node, mid
            for b, sg in ((2 * u, 1), (2 * u + 1, -1)):
                bar_ends[b, 0, 0], bar_ends[b, 0, 1] = node, sg * sn
                bar_ends[b, 1, 0], bar_ends[b, 1, 1] = mid, sg * sm
    return pk, nk, Lk, hinge, plane, bar_ends, unit_tracks, status
