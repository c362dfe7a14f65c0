"""Compiled distances between the convex quadrilaterals of a hub's cross-section.

The staggered-layer search (:mod:`linkcad.linkage.stagger`) asks for millions
of rectangle pairs a node, where numpy's :func:`linkcad.linkage.hubs.poly_distances`
costs about 12 us a pair; this is the same algorithm (separating axes, then
vertex-to-edge distances both ways) in one compiled loop, held equal to it by
the tests.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def _apart(P, Q):
    """Whether an edge normal of P or Q separates them (k, 2)."""
    k = P.shape[0]
    for which in range(2):
        A = P if which == 0 else Q
        for e in range(k):
            nx = -(A[(e + 1) % k, 1] - A[e, 1])
            ny = A[(e + 1) % k, 0] - A[e, 0]
            amin, amax, bmin, bmax = np.inf, -np.inf, np.inf, -np.inf
            for v in range(k):
                a = P[v, 0] * nx + P[v, 1] * ny
                b = Q[v, 0] * nx + Q[v, 1] * ny
                amin, amax = min(amin, a), max(amax, a)
                bmin, bmax = min(bmin, b), max(bmax, b)
            if amax < bmin or bmax < amin:
                return True
    return False


@njit(cache=True)
def _vertex_edge(A, B):
    k = A.shape[0]
    best = np.inf
    for e in range(k):
        sx, sy = B[e, 0], B[e, 1]
        dx, dy = B[(e + 1) % k, 0] - sx, B[(e + 1) % k, 1] - sy
        dd = dx * dx + dy * dy
        for v in range(k):
            wx, wy = A[v, 0] - sx, A[v, 1] - sy
            u = (wx * dx + wy * dy) / dd
            u = min(max(u, 0.0), 1.0)
            rx, ry = wx - u * dx, wy - u * dy
            best = min(best, np.sqrt(rx * rx + ry * ry))
    return best


@njit(cache=True)
def poly_distances(P, Q):
    """Distances between pairs of convex polygons, (n, k, 2) and (n, k, 2) -> (n,), mm; 0
    where a pair overlaps (:func:`linkcad.linkage.hubs.poly_distances`)."""
    out = np.empty(P.shape[0])
    for i in range(P.shape[0]):
        if _apart(P[i], Q[i]):
            out[i] = min(_vertex_edge(P[i], Q[i]), _vertex_edge(Q[i], P[i]))
        else:
            out[i] = 0.0
    return out
