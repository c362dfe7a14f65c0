"""Broad phase of the CCD: swept boxes of the arms over alpha intervals.

The search for the earliest collision walks alpha intervals from the expanded
end down. Over a short interval every arm's swept box is small, so a sort
and sweep along the most spread axis (:func:`linkcad.collision.sweep_kernels.sweep_solve`)
finds the few arm pairs that can meet there without enumerating all pairs
(their count grows with the square of the arms). :func:`swept_boxes` is the
reference; the CCD uses its compiled twin,
:func:`linkcad.collision.sweep_kernels.swept_boxes_into`, which the tests hold to it.
"""

import numpy as np


def alpha_grid(lo, hi, count):
    """Interval ends from hi down to lo, uniform in theta/2 = acos(alpha), (count + 1,) float."""
    phi = np.linspace(np.arccos(min(hi, 1.0)), np.arccos(max(lo, 0.0)), count + 1)
    a = np.cos(phi)
    a[0], a[-1] = hi, lo  # exact ends
    return a


def point_boxes(x, y, p0, p1):
    """AABB of points ``x cos(phi) + y sin(phi)`` over phi in [p0, p1], (lo, hi).

    Per coordinate that is ``R cos(phi - phi0)``, phi0 = atan2(y, x), extreme
    at the interval ends, at its maximum phi0 or at its minimum phi0 + pi
    (atan2(-y, -x)), whichever lie inside the interval. ``p0, p1`` broadcast
    against ``x, y``.
    """
    ends = np.stack([x * np.cos(p0) + y * np.sin(p0), x * np.cos(p1) + y * np.sin(p1)])
    lo, hi = ends.min(axis=0), ends.max(axis=0)
    R = np.hypot(x, y)
    top, bottom = np.arctan2(y, x), np.arctan2(-y, -x)
    hi = np.where((top > p0) & (top < p1), np.maximum(hi, R), hi)
    lo = np.where((bottom > p0) & (bottom < p1), np.minimum(lo, -R), lo)
    return lo, hi


def swept_boxes(hx, ex, ey, a_lo, a_hi):
    """AABB of each arm over alpha in [a_lo, a_hi], (A, 2, 3) float, mm.

    ``a_lo, a_hi`` may be (K, 1, 1) arrays of intervals: then (K, A, 2, 3).

    Relative to the centre a hinge moves as ``alpha x`` and an endpoint as
    ``x cos(phi) + y sin(phi)`` with phi = acos(alpha) (:func:`point_boxes`).
    """
    lo, hi = point_boxes(ex, ey, np.arccos(a_hi), np.arccos(a_lo))
    lo = np.minimum(lo, np.minimum(hx * a_hi, hx * a_lo))
    hi = np.maximum(hi, np.maximum(hx * a_hi, hx * a_lo))
    return np.stack([lo, hi], axis=-2)


def box_pairs(lo, hi, block=512):
    """Index pairs (i < j) of overlapping AABBs, (n, 2) int; lo, hi (N, 3) float.

    Dense, in blocks of rows: for the kit's few thousand parts and capsules
    this is faster in numpy than a tree and needs no sorted state.
    """
    out = []
    for s in range(0, len(lo), block):
        ov = np.all((lo[s:s + block, None] <= hi[None]) & (lo[None] <= hi[s:s + block, None]),
                    axis=-1)
        i, j = np.nonzero(ov)
        i = i + s
        k = i < j
        out.append(np.column_stack([i[k], j[k]]))
    return np.concatenate(out) if out else np.zeros((0, 2), int)
