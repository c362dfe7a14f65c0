"""A unit's two cranked node arms at one track (linkcad.linkage.cranks.crank_run): they
coincide at theta 0 and turn apart about their hinge; the oracle is each plate's own
section (the set within half the thickness of its centre polyline), sampled over the
plan points both plates cover, at every theta."""

from itertools import pairwise

import numpy as np
import pytest

from linkcad.linkage.cranks import crank_fits, crank_run, turn_shift
from linkcad.presets import load_hardware

HW = load_hardware("m3")
PITCH = HW.bar_thickness + HW.axial_gap


def section(P, x, r):
    """The z interval, at each x, of the set within r of the polyline P ((m, 2): x, z)
    (monotone in x, so the set is an interval at each x): per segment its slab, and the
    vertices' discs."""
    lo, hi = np.full(x.shape, np.inf), np.full(x.shape, -np.inf)
    for (x0, z0), (x1, z1) in pairwise(P):
        dx, dz = x1 - x0, z1 - z0
        ln = np.hypot(dx, dz)
        if ln == 0:
            continue
        dx, dz = dx / ln, dz / ln
        zl, zh = np.full(x.shape, -np.inf), np.full(x.shape, np.inf)
        if abs(dz) > 1e-12:  # along the segment: 0 <= (p - p0) . d <= ln
            u1, u2 = z0 - (x - x0) * dx / dz, z0 + (ln - (x - x0) * dx) / dz
            zl, zh = np.maximum(zl, np.minimum(u1, u2)), np.minimum(zh, np.maximum(u1, u2))
        else:
            zl = np.where(((x - x0) * dx >= 0) & ((x - x0) * dx <= ln), zl, np.inf)
        v1, v2 = z0 + (-r + (x - x0) * dz) / dx, z0 + (r + (x - x0) * dz) / dx
        zl, zh = np.maximum(zl, np.minimum(v1, v2)), np.minimum(zh, np.maximum(v1, v2))
        ok = zl <= zh
        lo, hi = np.where(ok, np.minimum(lo, zl), lo), np.where(ok, np.maximum(hi, zh), hi)
    for xk, zk in P:
        c = r * r - (x - xk) ** 2
        s = np.sqrt(np.maximum(c, 0.0))
        lo = np.where(c >= 0, np.minimum(lo, zk - s), lo)
        hi = np.where(c >= 0, np.maximum(hi, zk + s), hi)
    return lo, hi


def plate(arm, z_hub, z_body, a1, a2):
    """A cranked arm's centre polyline in its vertical section: (s from the hinge, z)."""
    return np.array([[0.0, z_body], [arm - a2, z_body], [arm - a1, z_hub], [arm, z_hub]])


def least_gaps(arm, P0, P1, thetas, width=HW.bar_width, r=HW.bar_thickness / 2, n=(400, 41)):
    """(T,) the least vertical gap (mm) between two plates' sections over the plan points
    both cover, the second turned by each theta (rad) about the hinge; negative: they
    overlap."""
    X, Y = np.meshgrid(np.linspace(0.0, arm, n[0]), np.linspace(-width / 2, width / 2, n[1]))
    lo0, hi0 = section(P0, X, r)
    out = np.full(len(thetas), np.inf)
    for k, th in enumerate(thetas):
        xb = X * np.cos(th) + Y * np.sin(th)
        yb = -X * np.sin(th) + Y * np.cos(th)
        both = (np.abs(yb) <= width / 2) & (xb >= 0) & (xb <= arm)
        if both.any():
            lo1, hi1 = section(P1, np.clip(xb, 0.0, arm), r)
            out[k] = np.max([lo1 - hi0, lo0 - hi1], axis=0)[both].min()
    return out


def test_turn_shift_is_the_furthest_run_of_sampled_plate_points():
    """Brute force: points across a plate at rho, turned by theta, their position along
    the other arm, kept where that plate covers them too."""
    w = HW.bar_width
    th = np.radians(np.linspace(0.0, 90.0, 9001))[:, None]
    y = np.linspace(-w / 2, w / 2, 201)[None, :]
    for rho in (0.5, 3.0, 7.65, 12.0, 40.0):
        s1 = rho * np.cos(th) + y * np.sin(th)
        y1 = -rho * np.sin(th) + y * np.cos(th)
        run = np.where(np.abs(y1) <= w / 2, s1 - rho, -np.inf).max()
        assert run == pytest.approx(float(turn_shift(rho, w)), abs=2e-4), rho


CASES = [  # (upper hub, upper body, lower hub, lower body), mm: layers of kits' units
    (13.6, 4.95, 10.3, 1.65), (14.2, 4.95, 10.9, 1.65), (13.6, -1.65, 10.3, -4.95),
    (15.5, -1.65, 12.2, -4.95), (12.2, 4.95, 8.9, 1.65)]


def test_a_units_two_cranked_arms_stay_a_pitch_apart_at_every_angle():
    """Arms from the shortest that fits both cranks up: over theta 0-90 deg the
    plates' least vertical gap is the pitch's gap (on the flats) and never less,
    while the ramps staggered for theta 0 alone (without the turn's shift) overlap
    on the short arms (bob's unit 0 of 2026-12-24, arm 22.3 mm, met over 13-24 deg;
    a pin along the bar keeps every ramp further out, on arms over 30 mm here)."""
    thetas = np.radians(np.arange(0.0, 90.01, 1.0))
    met_before, checked = 0, 0
    for (zu, bu, zl, bl), along in [(c, a) for c in CASES for a in (False, True)]:
        for arm in np.r_[np.arange(12.0, 30.0, 0.5), np.arange(30.0, 61.0, 6.0)]:
            if not (crank_fits(zu, bu, 1, arm, HW, along) and crank_fits(zl, bl, -1, arm, HW, along)):
                continue
            (u1, u2), (l1, l2) = crank_run(zu, bu, 1, arm, HW, along), crank_run(zl, bl, -1, arm, HW, along)
            P1 = plate(arm, zl, bl, l1, l2)
            g = least_gaps(arm, plate(arm, zu, bu, u1, u2), P1, thetas)
            assert g.min() >= HW.axial_gap - 0.01, (zu, arm, np.degrees(thetas[np.argmin(g)]))
            checked += 1
            d = float(turn_shift(arm - u2, HW.bar_width))  # the same ramp, less the shift
            old = plate(arm, zu, bu, u1 - d, u2 - d)
            met_before += bool(least_gaps(arm, old, P1, thetas).min() < 0)
    assert checked >= 80
    assert met_before >= 3


def test_bobs_unit_0_met_with_the_stagger_for_theta_0_alone():
    """The found failure itself, the oracle's side: bob's unit 0 (arm 22.28 mm, ramps
    of the kit of 2026-12-24) meets over theta 13-24 deg (the kit's posed solids: 14-23),
    is clear at 10 and 28; with the turn's shift its cranks do not fit that arm (its
    bars stay straight, :func:`crank_fits`)."""
    arm = 22.28
    P0, P1 = plate(arm, 13.6, 4.95, 9.64, 14.63), plate(arm, 10.3, 1.65, 7.63, 12.63)
    g = least_gaps(arm, P0, P1, np.radians([10.0, 14.0, 18.0, 23.0, 28.0]))
    assert g[0] > 0 and g[-1] > 0 and np.all(g[1:-1] < 0)
    assert not crank_fits(13.6, 4.95, 1, arm, HW, True)
