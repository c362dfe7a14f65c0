"""Mechanical range of motion [alpha_min, alpha_max] from joint and bar sizes.

The rule, per scissor unit, in the unit's plane (hinge at the origin; bar 0
turns by +theta/2 and bar 1 by -theta/2 from the expanded state, theta =
2 acos(alpha)):

- every joint is a disc that spans all layers of its stack, so it can hit any
  bar of its unit;
- an endpoint joint of one bar must stay ``r + w`` away from both arms of the
  other bar (a joint blocking a bar, paper Fig. 10b);
- two endpoint joints of different bars must stay ``2 r`` apart;

with ``r`` and ``w`` the radii of the kit's joint and bar capsules, each with half the
clearance (:func:`linkcad.linkage.hubs.capsule_sizes`), so that the thick-part
model agrees at the range's ends.

At theta = 0 the two endpoints of a track coincide, so the expanded end is
limited by the first rule (alpha_max < 1); towards theta = pi the joints of one
bar swing onto the arms of the other (alpha_min > 0). The linkage's range is the
intersection of its units' first feasible theta intervals.
"""

import functools

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.vectors import cross


def _rot(vec, ang):
    """Rotate 2D vectors (U, 2) by angles (U, K) -> (U, K, 2)."""
    c, s = np.cos(ang), np.sin(ang)
    x, y = vec[:, None, 0], vec[:, None, 1]
    return np.stack([c * x - s * y, s * x + c * y], axis=-1)


def _seg_dist(pt, end):
    """Distance from points pt to segments [0, end], both (..., 2)."""
    t = np.clip(np.sum(pt * end, -1) / np.maximum(np.sum(end * end, -1), 1e-300), 0, 1)
    return np.linalg.norm(pt - t[..., None] * end, axis=-1)


def unit_frames(linkage):
    """Per unit: arm vectors at alpha = 1 in the unit plane, (U, 2, 2) float, mm.

    Row k is the arm to ``unit_tracks[u, k]`` in a frame (e1 = arm 0 direction,
    e2 = plane_normal x e1).
    """
    u_tr = linkage.unit_tracks
    h = linkage.v[linkage.unit_hinge]
    a0 = linkage.p[u_tr[:, 0]] - h
    a1 = linkage.p[u_tr[:, 1]] - h
    e1 = a0 / np.linalg.norm(a0, axis=1, keepdims=True)
    e2 = cross(linkage.plane_normal, e1)
    out = np.zeros((len(u_tr), 2, 2))
    out[:, 0, 0] = np.linalg.norm(a0, axis=1)
    out[:, 1, 0] = np.einsum("ij,ij->i", a1, e1)
    out[:, 1, 1] = np.einsum("ij,ij->i", a1, e2)
    return out


def clearance_margin(frames, theta, hardware):
    """Smallest clearance surplus per unit and angle, mm (negative = blocked).

    Parameters
    ----------
    frames : (U, 2, 2) float, mm
        From :func:`unit_frames`.
    theta : (U, K) float, rad
    hardware : linkcad.presets.Hardware

    Returns
    -------
    margin : (U, K) float, mm
    """
    from linkcad.linkage.mechanics_kernels import margin

    frames = np.require(frames, float, "CW")
    theta = np.require(np.broadcast_to(theta, (len(frames), np.shape(theta)[-1])), float, "CW")
    return margin(frames, theta, *_sizes(hardware))


@functools.cache
def _sizes(hardware):
    """(joint radius, bar width, clearance), mm: the sizes the rule uses.

    They are the kit's capsules (:func:`linkcad.linkage.hubs.capsule_sizes`, each with
    half the clearance), so that at alpha_max a unit's joints clear its other bar in
    the thick-part model that design, the optimiser and the kit's claim check too.
    """
    from linkcad.linkage.hubs import capsule_sizes

    s = capsule_sizes(hardware)
    bar = 2 * s["bar"] if np.isfinite(hardware.bar_width) else float(hardware.bar_width)
    return float(s["joint"]) + EXTRA, bar, 0.0


#: mm beyond the capsules' reach, so that the thick-part model finds them apart, not
#: touching, at the range's ends
EXTRA = 1e-3


def clearance_margin_reference(frames, theta, hardware):
    """:func:`clearance_margin` in plain numpy (the tests hold the kernel to it)."""
    r, w, c = _sizes(hardware)
    a, b = frames[:, 0], frames[:, 1]
    # bar 0 and bar 1 ends: rotation by +theta/2 and -theta/2
    A0, B0 = _rot(a, theta / 2), _rot(b, theta / 2)
    A1, B1 = _rot(a, -theta / 2), _rot(b, -theta / 2)
    need_jb, need_jj = r + w / 2 + c, 2 * r + c
    m = np.full(theta.shape, np.inf)
    for joint, other in ((A0, (A1, B1)), (B0, (A1, B1)), (A1, (A0, B0)), (B1, (A0, B0))):
        for arm in other:
            m = np.minimum(m, _seg_dist(joint, arm) - need_jb)
    for x, y in ((A0, A1), (B0, B1), (A0, B1), (B0, A1)):
        m = np.minimum(m, np.linalg.norm(x - y, axis=-1) - need_jj)
    return m


@functools.cache
def _grid(samples):
    """The angles of a range search, (samples + 1,) rad over [0, pi] (read-only: shared)."""
    g = np.linspace(0.0, np.pi, samples + 1)
    g.flags.writeable = False
    return g


def unit_theta_ranges(frames, hardware, samples=720, refine=50, extremes_only=False,
                      compiled=True):
    """Per unit, the first feasible run of theta, refined by bisection.

    Parameters
    ----------
    frames : (U, 2, 2) float, mm
        From :func:`unit_frames`; units are independent, so callers may pass
        only the units that changed.
    extremes_only : bool
        Refine only the units whose grid bracket holds the largest theta_lo or
        the smallest theta_hi (the others keep their last feasible grid
        value); ``max(theta_lo)`` and ``min(theta_hi)`` are unchanged.
    compiled : bool
        Without ``extremes_only``: the whole search in one kernel
        (:func:`linkcad.linkage.mechanics_kernels.theta_ranges`; the numpy form is its
        twin, to the bit).

    Returns
    -------
    theta_lo, theta_hi : (U,) float, rad
        NaN where the joints block the unit at every angle.
    """
    U = len(frames)
    grid = _grid(samples)
    if compiled and not extremes_only:
        from linkcad.linkage.mechanics_kernels import theta_ranges

        return theta_ranges(np.require(frames, float, "CW"), grid, int(refine),
                            *_sizes(hardware))
    ok = clearance_margin(frames, np.broadcast_to(grid, (U, len(grid))), hardware) >= 0
    lo_idx = ok.argmax(axis=1)
    after = ok & (np.arange(len(grid)) >= lo_idx[:, None])
    # first infeasible sample after the feasible run starts (or the end)
    blocked = ~after & (np.arange(len(grid)) > lo_idx[:, None])
    hi_idx = np.where(blocked.any(axis=1), blocked.argmax(axis=1), len(grid))

    def bisect(sel, lo, hi, want_ok_at_hi):
        from linkcad.linkage.mechanics_kernels import bisect as kernel

        return kernel(np.ascontiguousarray(frames[sel], dtype=float), lo[sel], hi[sel],
                      want_ok_at_hi, refine, *_sizes(hardware))

    lo_t = grid[lo_idx]
    refine_lo = lo_idx > 0
    if extremes_only:  # a unit below the top bracket cannot set max(theta_lo)
        refine_lo &= lo_idx == lo_idx.max()
    if refine_lo.any():
        lo_t[refine_lo] = bisect(refine_lo, grid[np.maximum(lo_idx - 1, 0)], lo_t, True)
    hi_t = np.full(U, np.pi)
    cut = hi_idx < len(grid)
    last_ok = grid[np.minimum(hi_idx, len(grid) - 1) - 1]
    if extremes_only:  # nor one above the bottom bracket min(theta_hi)
        hi_t[cut] = last_ok[cut]
        cut &= hi_idx == hi_idx.min()
    if cut.any():
        first_bad = grid[np.minimum(hi_idx, len(grid) - 1)]
        hi_t[cut] = bisect(cut, last_ok, first_bad, False)
    never = ~ok.any(axis=1)
    lo_t[never], hi_t[never] = np.nan, np.nan
    return lo_t, hi_t


def joint_limit(linkage, hardware):
    """Lowest alpha before a unit's two endpoint joints meet (``2 r + clearance``).

    The mechanical range also stops where a joint blocks the other bar of its
    unit; bent bars (:mod:`linkcad.deform.model`) can pass around such a joint, so
    they may contract down to this limit instead.
    """
    from dataclasses import replace

    only_joints = replace(hardware, bar_width=-np.inf)  # the joint-to-bar reach never binds
    _, hi_t = unit_theta_ranges(unit_frames(linkage), only_joints)
    return float(np.cos(np.nanmin(hi_t) / 2))


def fits(linkage, hardware):
    """True when the hardware leaves the linkage a range of motion."""
    try:
        alpha_range(linkage, hardware, suggest=False)
    except LinkcadError:
        return False
    return True


def min_scale(linkage, hardware, upper=64.0):
    """Smallest scale factor (>= 1) at which the hardware fits, or None."""
    if not fits(linkage.scaled(upper), hardware):
        return None
    lo, hi = 1.0, upper
    for _ in range(14):  # 64^(2^-14): 0.03%, finer than the x1.01 margin the fix adds
        mid = (lo * hi) ** 0.5
        lo, hi = (lo, mid) if fits(linkage.scaled(mid), hardware) else (mid, hi)
    return hi


def alpha_range(linkage, hardware, samples=720, refine=50, suggest=True, model_size=None):
    """The mechanical alpha range of a linkage with the given hardware.

    Parameters
    ----------
    linkage : linkcad.linkage.Linkage
    hardware : linkcad.presets.Hardware or None
        None means ideal (zero-size) joints: the range is [0, 1].
    model_size : float, mm
        The mesh size, to phrase the fix as a ``--size``.
    samples : int
        Angle samples over (0, pi] before bisection refines each boundary.

    Returns
    -------
    alpha_min, alpha_max : float

    Raises
    ------
    LinkcadError
        When some unit has no feasible angle, or the units' ranges do not overlap.
    """
    if hardware is None:  # ideal joints: the whole kinematic range
        return 0.0, 1.0
    frames = unit_frames(linkage)

    def size_fix():
        k = min_scale(linkage, hardware) if suggest else None
        if k is None:
            return "use a larger --size, longer tracks (L), or smaller hardware"
        size = f" (--size {np.ceil(model_size * k * 1.01):.0f})" if model_size else ""
        return (f"scale the model up by {k * 1.01:.2f}x{size}, "
                "or use longer tracks (L) or smaller hardware")
    lo_t, hi_t = unit_theta_ranges(frames, hardware, samples, refine, extremes_only=True)
    if np.isnan(lo_t).any():
        u = int(np.flatnonzero(np.isnan(lo_t))[0])
        raise LinkcadError(
            f"joints of radius {hardware.joint_radius:g} mm block scissor unit {u} at every "
            f"angle (its arms are {frames[u, 0, 0]:.3g} and "
            f"{np.linalg.norm(frames[u, 1]):.3g} mm)", item=f"scissor_units[{u}]",
            fix=size_fix())
    theta_min, theta_max = lo_t.max(), hi_t.min()
    if not theta_min < theta_max:
        raise LinkcadError(
            f"the units' ranges of motion do not overlap (unit {int(lo_t.argmax())} opens "
            f"only past theta {np.degrees(theta_min):.1f} deg, unit {int(hi_t.argmin())} is "
            f"blocked at {np.degrees(theta_max):.1f} deg)", item="scissor_units",
            fix=size_fix())
    return float(np.cos(theta_max / 2)), float(np.cos(theta_min / 2))
