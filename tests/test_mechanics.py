"""The mechanical range of motion: compiled margin vs numpy, range vs brute force."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import BUILTINS, builtin_linkage

from linkcad.linkage.mechanics import (
    clearance_margin,
    clearance_margin_reference,
    unit_frames,
    unit_theta_ranges,
)
from linkcad.presets import load_hardware

HW = load_hardware("m3")


def test_kernel_matches_reference():
    rng = np.random.default_rng(3)
    frames = rng.normal(0, 20, (300, 2, 2))
    theta = rng.uniform(0, np.pi, (300, 40))
    got = clearance_margin(frames, theta, HW)
    want = clearance_margin_reference(frames, theta, HW)
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()


@pytest.mark.parametrize("name", BUILTINS)
def test_alpha_range_is_the_feasible_range(name):
    """Inside the range every unit clears; just outside some unit is blocked."""
    link = builtin_linkage(name)
    lo, hi = link.alpha_range
    frames = unit_frames(link)
    inside = 2 * np.arccos(np.linspace(lo, hi, 400))
    m = clearance_margin(frames, np.broadcast_to(inside, (len(frames), 400)), HW)
    assert m.min() >= -1e-9
    eps = 1e-7
    for a in (hi + eps, lo - eps):
        if 0 < a < 1:
            t = np.full((len(frames), 1), 2 * np.arccos(a))
            assert clearance_margin(frames, t, HW).min() < 0


def test_extremes_only_keeps_the_extremes():
    link = builtin_linkage("sphere")
    frames = unit_frames(link)
    full = unit_theta_ranges(frames, HW)
    fast = unit_theta_ranges(frames, HW, extremes_only=True)
    assert fast[0].max() == full[0].max() and fast[1].min() == full[1].min()
    # the rest are feasible grid values: never wider than the refined range
    assert (fast[0] >= full[0]).all() and (fast[1] <= full[1]).all()


def test_compiled_theta_ranges_equal_the_numpy_form_to_the_bit():
    """One kernel (grid and both bisections) against the numpy search, on the sphere's
    units and on random arms: open, blocked at both ends, and blocked at every angle."""
    rng = np.random.default_rng(8)
    frames = np.concatenate([unit_frames(builtin_linkage("sphere")),
                             rng.uniform(-40, 40, (4000, 2, 2))])
    frames[-4000:, 0, 1] = 0.0  # arm 0 along e1, as unit_frames gives it
    frames[-4000:, 0, 0] = np.abs(frames[-4000:, 0, 0])
    joints_only = replace(HW, bar_width=-np.inf)  # (linkcad.linkage.mechanics.joint_limit)
    for hw in (joints_only, HW):
        for samples, refine in ((180, 40), (720, 50)):
            got = unit_theta_ranges(frames, hw, samples, refine)
            want = unit_theta_ranges(frames, hw, samples, refine, compiled=False)
            for g, w in zip(got, want):
                assert np.array_equal(g, w, equal_nan=True)
    lo, hi = got
    assert np.isnan(lo).sum() > 5 and (lo > 0).sum() > 50 and (hi < np.pi).sum() > 50
    assert (hi == np.pi).sum() > 5  # open to the end of the grid


def test_the_margins_slope_bound_holds_between_dense_samples():
    """The kernel leaves unasked the samples its slope bound proves on one side
    (:func:`linkcad.linkage.mechanics_kernels.lipschitz`): the bound, against the margin's
    own differences at 20,000 angles, on units whose arms are 1-60 mm."""
    from linkcad.linkage.mechanics_kernels import lipschitz

    rng = np.random.default_rng(5)
    frames = rng.uniform(-60, 60, (300, 2, 2))
    frames[:, 0, 1] = 0.0
    frames[:, 0, 0] = np.abs(frames[:, 0, 0]) + 1.0
    theta = np.linspace(0.0, np.pi, 20001)
    m = clearance_margin(frames, theta, HW)
    lip = np.array([lipschitz(f, 0.0, 0.0)[0] for f in frames])
    slope = np.abs(np.diff(m, axis=1)).max(axis=1) / (theta[1] - theta[0])
    assert (slope <= lip).all()
    assert (slope > 0.5 * lip).any()  # not loose by orders: it leaves samples unasked
