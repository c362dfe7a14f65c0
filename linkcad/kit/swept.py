"""Mates proven at every alpha at once: a body turning about a fixed axis and its swept ring.

A bar moves relative to the joint body it pivots on only by turning about their
pin (joint bodies translate with their joint, :func:`linkcad.kit.parts.poses`).
The pair then needs no boolean per alpha: the part of the bar that can reach
the joint body (within its radius ``R`` of the axis) stays, at every angle, in
the ring ``rmin <= r <= R``, ``zlo <= z <= zhi`` about the axis, and if the
joint body meets that ring in no volume it meets the bar at no alpha. On the
built-in kits these are most of the pairs and most of the boolean time of the
check (:mod:`linkcad.kit.clearance`), and the ring proves them all.

Every bound is conservative: ``R`` from the joint body's vertices (it lies in
their convex hull), the ring's polygons circumscribe its outer circle and are
inscribed in its inner one, the bar's axial range is that of the bar clipped to
a prism that contains the cylinder of radius ``R``, and ``rmin`` is the bar's
distance from the axis: the least over its edges, or 0 when the axis pierces a
face. A pair the ring does not prove is checked alpha by alpha as before.
"""

import numpy as np

#: The ring's polygons: 96 sides, its bounds widened by ``MARGIN`` mm.
SEGMENTS = 96
MARGIN = 1e-4


def fixed_axis(rel, tol=1e-5):
    """The axis that relative transforms ``rel`` (k, 4, 4) all turn about, or None.

    Returns ``(point (3,), direction (3,))`` from the transform turned furthest
    (at least 1e-3 rad), when every transform maps that point and that direction
    to themselves within ``tol`` (mm; the axis' length scale is 1 mm for the
    direction); None for any other motion (a translation, two axes).
    """
    rel = np.asarray(rel, float)
    R, t = rel[:, :3, :3], rel[:, :3, 3]
    angle = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1))
    k = int(np.argmax(angle))
    if angle[k] < 1e-3:
        return None
    w = np.array([R[k, 2, 1] - R[k, 1, 2], R[k, 0, 2] - R[k, 2, 0], R[k, 1, 0] - R[k, 0, 1]])
    u = w / np.linalg.norm(w)
    p = np.linalg.lstsq(np.eye(3) - R[k], t[k], rcond=None)[0]
    p = p - u * (p @ u)
    if np.abs(np.einsum("kij,j->ki", R, u) - u).max() > tol or \
            np.abs(np.einsum("kij,j->ki", R, p) + t - p).max() > tol:
        return None
    return p, u


def axis_frame(point, axis):
    """(4, 4) transform whose z axis is ``axis`` through ``point``."""
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    x = np.cross(z, [1.0, 0, 0] if abs(z[0]) < 0.9 else [0, 1.0, 0])
    x /= np.linalg.norm(x)
    F = np.eye(4)
    F[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    F[:3, 3] = point
    return F


def radial(v, point, axis):
    """(r, z): distance from the axis and position along it of points ``v`` (n, 3), mm."""
    d = np.asarray(v, float) - point
    z = d @ axis
    return np.linalg.norm(d - np.outer(z, axis), axis=1), z


def axis_distance(vertices, triangles, point, axis):
    """Least distance of a closed mesh's surface from the axis line, mm: over its edges, or
    0 when the line pierces a triangle (projected along the axis, it holds the axis)."""
    F = axis_frame(point, axis)
    q = (np.asarray(vertices, float) - F[:3, 3]) @ F[:3, :3]  # axis frame: the axis is z
    xy = q[:, :2]
    tri = np.asarray(triangles)
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]

    def side(p0, p1):  # sign of the origin against edge p0 -> p1
        return p0[:, 0] * p1[:, 1] - p0[:, 1] * p1[:, 0]

    s = np.stack([side(a, b), side(b, c), side(c, a)], axis=1)
    if np.any(np.all(s >= 0, axis=1) | np.all(s <= 0, axis=1)):
        return 0.0
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    p0, d = xy[e[:, 0]], xy[e[:, 1]] - xy[e[:, 0]]
    s = np.clip(-(p0 * d).sum(1) / np.maximum((d * d).sum(1), 1e-300), 0.0, 1.0)
    return float(np.linalg.norm(p0 + s[:, None] * d, axis=1).min())


def ring_clear(turning, still, point, axis, tol):
    """True when manifold ``turning``, turned by any angle about the axis (``point``,
    ``axis`` (3,)), meets manifold ``still`` in at most ``tol`` mm^3 of volume."""
    import manifold3d as m3

    n, F = SEGMENTS, axis_frame(point, axis)
    vs = np.asarray(still.to_mesh().vert_properties)[:, :3]
    reach = radial(vs, point, axis)[0].max() + MARGIN
    outer = reach / np.cos(np.pi / n)  # the polygon holds the circle
    lo, hi = radial(vs, point, axis)[1].min(), radial(vs, point, axis)[1].max()
    prism = m3.Manifold.cylinder(hi - lo + 2, outer, outer, n).translate([0, 0, lo - 1])
    near = turning ^ prism.transform(F[:3].tolist())  # what can reach ``still``
    if near.is_empty():
        return True
    m = near.to_mesh()
    v = np.asarray(m.vert_properties)[:, :3]
    z = radial(v, point, axis)[1]
    rmin = axis_distance(v, m.tri_verts, point, axis) - MARGIN
    zlo, zhi = z.min() - MARGIN, z.max() + MARGIN
    ring = m3.Manifold.cylinder(zhi - zlo, outer, outer, n)
    if rmin > 0:  # (a polygon inside the inner circle)
        ring = ring - m3.Manifold.cylinder(zhi - zlo + 2, rmin, rmin, n).translate([0, 0, -1])
    ring = ring.translate([0, 0, zlo]).transform(F[:3].tolist())
    return (ring ^ still).volume() <= tol
