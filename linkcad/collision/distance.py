"""Exact distances between segments and points, vectorised (numpy; mm in, mm out).

The one implementation the kit's capsules, the clearance check and the
editor's crossing test share; the CCD kernels inline their own per-pair
twins (:mod:`linkcad.collision.ccd_kernels`, :mod:`linkcad.collision.joint_ccd`).
"""

import numpy as np


def segment_distance(p0, p1, q0, q1):
    """Distances between segments [p0, p1] and [q0, q1], (..., 3) -> (...)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e = np.sum(d1 * d1, -1), np.sum(d2 * d2, -1)
    b, c, f = np.sum(d1 * d2, -1), np.sum(d1 * r, -1), np.sum(d2 * r, -1)
    den = np.maximum(a * e - b * b, 1e-300)
    s = np.clip((b * f - c * e) / den, 0, 1)
    s = np.where(a * e - b * b <= 1e-12 * np.maximum(a * e, 1e-300), 0.0, s)
    t = (b * s + f) / np.maximum(e, 1e-300)
    t_c = np.clip(t, 0, 1)
    s = np.where(t != t_c, np.clip((b * t_c - c) / np.maximum(a, 1e-300), 0, 1), s)
    return np.linalg.norm(r + s[..., None] * d1 - t_c[..., None] * d2, axis=-1)


def point_segment_distance(pts, a, b):
    """Distances from points (n, 3) to the segment [a, b] (3,), (n,)."""
    ab = b - a
    t = np.clip((pts - a) @ ab / max(ab @ ab, 1e-300), 0, 1)
    return np.linalg.norm(pts - a - t[:, None] * ab, axis=1)
