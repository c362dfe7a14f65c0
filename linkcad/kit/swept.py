"""Mates proven at every alpha at once: a body turning about a fixed axis and its swept ring.

A bar moves relative to the joint body it pivots on only by turning about their
pin (joint bodies translate with their joint, :func:`linkcad.kit.parts.poses`).
The pair then needs no boolean per alpha: the part of the bar that can reach
the joint body (within its radius ``R`` of the axis) stays, at every angle, in
the ring ``rmin <= r <= R``, ``zlo <= z <= zhi`` about the axis, and if the
joint body meets that ring in no volume it meets the bar at no alpha. On the
built-in kits these are most of the pairs and most of the boolean time of the
check (:mod:`linkcad.kit.clearance`), and the ring proves most of them.

Every bound is conservative: ``R`` from the joint body's vertices (it lies in
their convex hull), the bar's axial range from the vertices of every triangle
that comes within ``R`` of the axis, ``rmin`` the bar's distance from the axis
(the least over its edges, or 0 when the axis pierces a face), and the joint
body clears the ring when each of its triangles lies beyond the ring's axial
range or wholly inside its hole. No boolean is needed. A pair the ring does not
prove is checked alpha by alpha as before.
"""

import numpy as np

#: The ring's bounds are widened by this much, mm.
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
    return (p, u) if turns_about(rel, p, u, tol) else None


def turns_about(rel, point, axis, tol=1e-5):
    """Whether every transform of ``rel`` (k, 4, 4) maps the axis (``point``, ``axis``
    (3,)) to itself within ``tol`` (mm, and per unit of the direction)."""
    rel = np.asarray(rel, float)
    R, t = rel[:, :3, :3], rel[:, :3, 3]
    return bool(np.abs(np.einsum("kij,j->ki", R, axis) - axis).max() <= tol and
                np.abs(np.einsum("kij,j->ki", R, point) + t - point).max() <= tol)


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


def triangle_distances(vertices, triangles, point, axis):
    """Least distance of each triangle from the axis line, (t,) float, mm: 0 where the
    line pierces it (projected along the axis, it holds the axis), else over its edges
    (the projection's nearest point to the axis is on its boundary)."""
    F = axis_frame(point, axis)
    xy = ((np.asarray(vertices, float) - F[:3, 3]) @ F[:3, :3])[:, :2]  # the axis is z
    tri = np.asarray(triangles)
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]

    def side(p0, p1):  # sign of the origin against edge p0 -> p1
        return p0[:, 0] * p1[:, 1] - p0[:, 1] * p1[:, 0]

    def edge(p0, p1):
        d = p1 - p0
        s = np.clip(-(p0 * d).sum(1) / np.maximum((d * d).sum(1), 1e-300), 0.0, 1.0)
        return np.linalg.norm(p0 + s[:, None] * d, axis=1)

    s = np.stack([side(a, b), side(b, c), side(c, a)], axis=1)
    pierced = np.all(s >= 0, axis=1) | np.all(s <= 0, axis=1)
    d = np.minimum(np.minimum(edge(a, b), edge(b, c)), edge(c, a))
    return np.where(pierced, 0.0, d)


def ring_clear(turning, still, point, axis):
    """True when mesh ``turning``, turned by any angle about the axis (``point``,
    ``axis`` (3,)), never meets mesh ``still``: both closed, as ``(vertices (n, 3),
    triangles (t, 3))``.

    No triangle of ``still`` may reach into the ring that the part of ``turning``
    within ``still``'s reach turns in: each lies beyond the ring's axial range or
    wholly inside its hole (the ring reaches past ``still``, so it cannot lie inside
    ``still`` either; then the two never share a point).
    """
    vs, ts = (np.asarray(x) for x in still)
    vt, tt = (np.asarray(x) for x in turning)
    rs, zs = radial(vs, point, axis)
    reach = rs.max() + MARGIN
    d = triangle_distances(vt, tt, point, axis)
    near = d <= reach  # (the rest of ``turning`` never comes within reach)
    if not near.any():
        return True
    rmin = d.min() - MARGIN  # (the nearest triangle is near)
    zt = radial(vt[np.unique(tt[near])], point, axis)[1]
    zlo, zhi = max(zt.min(), zs.min()) - MARGIN, min(zt.max(), zs.max()) + MARGIN
    if zlo > zhi:
        return True
    tz, tr = zs[ts], rs[ts]
    into = (tz.min(1) <= zhi) & (tz.max(1) >= zlo) & (tr.max(1) >= rmin)
    return not into.any()
