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
def _distance(P, Q):
    if not _apart(P, Q):
        return 0.0
    return min(_vertex_edge(P, Q), _vertex_edge(Q, P))


@njit(cache=True)
def poly_distances(P, Q):
    """Distances between pairs of convex polygons, (n, k, 2) and (n, k, 2) -> (n,), mm; 0
    where a pair overlaps (:func:`linkcad.linkage.hubs.poly_distances`)."""
    out = np.empty(P.shape[0])
    for i in range(P.shape[0]):
        out[i] = _distance(P[i], Q[i])
    return out


@njit(cache=True)
def _unit(out, D, phi, b, c_rel, t, g):
    """The four rectangles of a unit at offset D, turned to phi, into out (4, 4, 2)."""
    cs, sn = np.cos(phi), np.sin(phi)
    top = D + t / 2
    for e in range(4):
        if e == 0:
            c0, c1 = D - t / 2, top
        elif e == 3:
            c0, c1 = 0.0, D - t / 2 - g
        else:
            c0, c1 = top + c_rel[e, 0], top + c_rel[e, 1]
        for v in range(4):
            bb = b[e, 0] if v == 0 or v == 3 else b[e, 1]
            cc = c0 if v < 2 else c1
            out[e, v, 0] = bb * cs - cc * sn
            out[e, v, 1] = bb * sn + cc * cs


@njit(cache=True)
def pair_gaps(phi_i, D_i, phi_j, D_j, b, c_rel, t, g, pitch):
    """:func:`linkcad.linkage.stagger.pair_clearances` compiled: per pair, the smallest
    distance between unit i's plate, washer, head and unit j's four rectangles, and
    j's plate, washer, head and i's boss, on both hubs, (n,) float, mm.

    ``b`` (4, 2): each rectangle's extent along the unit's direction; ``c_rel``
    (4, 2): the washer's and head's (rows 1, 2) along the pin from the plate's top
    (:func:`linkcad.linkage.hubs.unit_rects`)."""
    n = phi_i.shape[0]
    out = np.full(n, np.inf)
    ei = np.empty((4, 4, 2))
    ej = np.empty((4, 4, 2))
    for k in range(n):
        best = np.inf
        for h in range(2):
            extra = pitch * h
            _unit(ei, D_i[k] + extra, phi_i[k], b, c_rel, t, g)
            _unit(ej, D_j[k] + extra, phi_j[k], b, c_rel, t, g)
            for a in range(3):
                for c in range(4):
                    best = min(best, _distance(ei[a], ej[c]))
                best = min(best, _distance(ej[a], ei[3]))
        out[k] = best
    return out


@njit(cache=True)
def crank_gaps(phis, elements, i, j):
    """:func:`linkcad.linkage.hubs.crank_gaps_reference` compiled: per pair, the smallest
    distance between bar i's ramp and body (elements 1, 2) and bar j's four capsules,
    each turned to its bar's azimuth (inf where their boxes are apart), (P,) float, mm."""
    n = i.shape[0]
    out = np.full(n, np.inf)
    P, Q = np.empty((4, 2)), np.empty((4, 2))
    for k in range(n):
        a, b = i[k], j[k]
        ca, sa, cb, sb = np.cos(phis[a]), np.sin(phis[a]), np.cos(phis[b]), np.sin(phis[b])
        best = np.inf
        for ei in range(1, 3):
            for v in range(4):
                x, y = elements[a, ei, v, 0], elements[a, ei, v, 1]
                P[v, 0], P[v, 1] = x * ca - y * sa, x * sa + y * ca
            for ej in range(4):
                for v in range(4):
                    x, y = elements[b, ej, v, 0], elements[b, ej, v, 1]
                    Q[v, 0], Q[v, 1] = x * cb - y * sb, x * sb + y * cb
                if (min(P[0, 0], P[1, 0], P[2, 0], P[3, 0]) > max(Q[0, 0], Q[1, 0], Q[2, 0], Q[3, 0])
                        or min(Q[0, 0], Q[1, 0], Q[2, 0], Q[3, 0]) > max(P[0, 0], P[1, 0], P[2, 0], P[3, 0])
                        or min(P[0, 1], P[1, 1], P[2, 1], P[3, 1]) > max(Q[0, 1], Q[1, 1], Q[2, 1], Q[3, 1])
                        or min(Q[0, 1], Q[1, 1], Q[2, 1], Q[3, 1]) > max(P[0, 1], P[1, 1], P[2, 1], P[3, 1])):
                    continue
                best = min(best, _distance(P, Q))
        out[k] = best
    return out


@njit(cache=True, inline="always")
def _rect(out, e, b0, b1, c0, c1):
    out[e, 0, 0], out[e, 0, 1] = b0, c0
    out[e, 1, 0], out[e, 1, 1] = b1, c0
    out[e, 2, 0], out[e, 2, 1] = b1, c1
    out[e, 3, 0], out[e, 3, 1] = b0, c1


@njit(cache=True)
def crank_elements(c_hub, c_body, a1, a2, arm, rb, r, hub):
    """:func:`linkcad.linkage.hubs.crank_elements` compiled (its numpy form is the twin):
    pad, ramp, body and pin of each bar, (n, 4, 4, 2) mm; ``rb``, ``r``, ``hub``: the
    bar's and joint's capsule radii and the screw's reach."""
    n = c_hub.shape[0]
    out = np.empty((n, 4, 4, 2))
    for k in range(n):
        ch, cb, e2, L = c_hub[k], c_body[k], a2[k], arm[k]
        e1 = min(a1[k], L)
        straight = e1 >= L - 1e-9
        _rect(out[k], 0, -rb, e1, ch - rb, ch + rb)
        d0, d1 = e2 - e1, cb - ch
        length = np.sqrt(d0 * d0 + d1 * d1)
        if straight or length < 1e-9:
            out[k, 1] = out[k, 0]
        else:
            g = max(length, 1e-12)
            n0, n1 = -d1 / g * rb, d0 / g * rb
            out[k, 1, 0, 0], out[k, 1, 0, 1] = e1 - n0, ch - n1
            out[k, 1, 1, 0], out[k, 1, 1, 1] = e2 - n0, cb - n1
            out[k, 1, 2, 0], out[k, 1, 2, 1] = e2 + n0, cb + n1
            out[k, 1, 3, 0], out[k, 1, 3, 1] = e1 + n0, ch + n1
        if straight:
            out[k, 2] = out[k, 0]
        else:
            _rect(out[k], 2, e2, max(L, e2 + 1e-6), cb - rb, cb + rb)
        _rect(out[k], 3, -r, r, 0.0, ch + hub)
    return out
