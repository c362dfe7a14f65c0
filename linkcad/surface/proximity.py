"""Exact closest points on a triangle mesh, fast for many small queries.

The annealer asks for the surface distance of a few points per sample, tens
of thousands of times. ``trimesh.proximity.closest_point`` answers exactly
but costs about 1 ms per call, nearly all of it fixed overhead (an rtree
query and a numpy pass per call). Here a scipy KD-tree of face centroids
gives the candidate faces and a compiled point-triangle kernel scores them:
the same answer (distances agree to rounding) in about 30 us for one point.

Candidates are exact, not heuristic: the nearest centroid is a surface point
at distance ``u`` from the query, so the closest face has a point within
``u``, and its centroid lies within ``u + reach`` (``reach``: the largest
centroid-to-vertex distance over all faces).
"""

import numpy as np
from numba import njit


class SurfaceIndex:
    """Closest-point queries on a fixed mesh.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    """

    def __init__(self, mesh):
        from scipy.spatial import cKDTree

        self.triangles = np.require(mesh.triangles, float, "CW")  # (F, 3, 3) mm
        centroid = self.triangles.mean(axis=1)
        self.reach = float(np.linalg.norm(self.triangles - centroid[:, None], axis=2).max())
        self._tree = cKDTree(centroid)

    def closest(self, points):
        """Closest surface points.

        Parameters
        ----------
        points : (n, 3) float, mm

        Returns
        -------
        closest : (n, 3) float, mm
        distance : (n,) float, mm
        face : (n,) int
            The closest face (the lowest index on ties).
        """
        points = np.ascontiguousarray(np.atleast_2d(points), dtype=float)
        if not len(points):
            return np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64)
        u, _ = self._tree.query(points)
        cand = self._tree.query_ball_point(points, u + self.reach * (1 + 1e-9) + 1e-12,
                                           return_sorted=True)
        count = np.fromiter((len(c) for c in cand), np.int64, len(cand))
        flat = np.fromiter((f for c in cand for f in c), np.int64, int(count.sum()))
        start = np.r_[0, np.cumsum(count)]
        return _closest(points, self.triangles, flat, start)

    def distance(self, points):
        """Unsigned distance to the surface, (n,) float, mm."""
        return self.closest(points)[1]

    def distance_bound(self, points, limit):
        """Upper bounds of the surface distance, exact wherever they exceed ``limit``.

        Enough to decide ``distance <= limit`` exactly for every point at the
        cost of one nearest-centroid query for the points well inside it.

        Parameters
        ----------
        points : (n, 3) float, mm
        limit : float, mm

        Returns
        -------
        bound : (n,) float, mm
        """
        points = np.ascontiguousarray(np.atleast_2d(points), dtype=float)
        u, _ = self._tree.query(points)
        far = u > limit
        if far.any():
            u[far] = self.closest(points[far])[1]
        return u


@njit(cache=True)
def _closest(points, tri, flat, start):
    n = len(points)
    out = np.empty((n, 3))
    dist = np.empty(n)
    face = np.empty(n, np.int64)
    for k in range(n):
        best = np.inf
        for m in range(start[k], start[k + 1]):
            f = flat[m]
            q0, q1, q2 = _on_triangle(points[k], tri[f, 0], tri[f, 1], tri[f, 2])
            d = (q0 - points[k, 0]) ** 2 + (q1 - points[k, 1]) ** 2 + (q2 - points[k, 2]) ** 2
            if d < best:  # candidates are sorted: ties keep the lowest face
                best = d
                out[k, 0], out[k, 1], out[k, 2] = q0, q1, q2
                face[k] = f
        dist[k] = np.sqrt(best)
    return out, dist, face


@njit(cache=True, inline="always")
def _on_triangle(p, a, b, c):
    """Closest point of triangle abc to p, by its Voronoi regions (vertex, edge, face)."""
    ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    ac0, ac1, ac2 = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    ap0, ap1, ap2 = p[0] - a[0], p[1] - a[1], p[2] - a[2]
    d1 = ab0 * ap0 + ab1 * ap1 + ab2 * ap2
    d2 = ac0 * ap0 + ac1 * ap1 + ac2 * ap2
    if d1 <= 0.0 and d2 <= 0.0:
        return a[0], a[1], a[2]
    bp0, bp1, bp2 = p[0] - b[0], p[1] - b[1], p[2] - b[2]
    d3 = ab0 * bp0 + ab1 * bp1 + ab2 * bp2
    d4 = ac0 * bp0 + ac1 * bp1 + ac2 * bp2
    if d3 >= 0.0 and d4 <= d3:
        return b[0], b[1], b[2]
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return a[0] + v * ab0, a[1] + v * ab1, a[2] + v * ab2
    cp0, cp1, cp2 = p[0] - c[0], p[1] - c[1], p[2] - c[2]
    d5 = ab0 * cp0 + ab1 * cp1 + ab2 * cp2
    d6 = ac0 * cp0 + ac1 * cp1 + ac2 * cp2
    if d6 >= 0.0 and d5 <= d6:
        return c[0], c[1], c[2]
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return a[0] + w * ac0, a[1] + w * ac1, a[2] + w * ac2
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return b[0] + w * (c[0] - b[0]), b[1] + w * (c[1] - b[1]), b[2] + w * (c[2] - b[2])
    s = va + vb + vc
    if not s > 0.0:  # zero-area face: the nearest of its sides
        return _on_sides(p, a, b, c)
    v, w = vb / s, vc / s
    return (a[0] + ab0 * v + ac0 * w, a[1] + ab1 * v + ac1 * w, a[2] + ab2 * v + ac2 * w)


@njit(cache=True)
def _on_sides(p, a, b, c):
    best = np.inf
    r0 = r1 = r2 = 0.0
    for u, v in ((a, b), (b, c), (c, a)):
        e0, e1, e2 = v[0] - u[0], v[1] - u[1], v[2] - u[2]
        ee = e0 * e0 + e1 * e1 + e2 * e2
        t = 0.0
        if ee > 0.0:
            t = min(max(((p[0] - u[0]) * e0 + (p[1] - u[1]) * e1 + (p[2] - u[2]) * e2) / ee, 0.0), 1.0)
        q0, q1, q2 = u[0] + t * e0, u[1] + t * e1, u[2] + t * e2
        d = (q0 - p[0]) ** 2 + (q1 - p[1]) ** 2 + (q2 - p[2]) ** 2
        if d < best:
            best, r0, r1, r2 = d, q0, q1, q2
    return r0, r1, r2
