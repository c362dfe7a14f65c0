"""Staggered hub layers (linkcad.linkage.stagger): narrow nodes get per-unit offsets."""

import numpy as np
import pytest

from linkcad.linkage.hubs import (hub_clearance, hub_clearance_reference, hub_offset_table,
                                  min_offset, poly_distances, unit_rects)
from linkcad.linkage.stagger import pair_clearances, staggered_offsets
from linkcad.presets import load_hardware

HW = load_hardware("m3")
PITCH = HW.bar_thickness + HW.axial_gap
LO = min_offset(HW, PITCH)


def both_hubs(phis, D):
    """The oracle: the loop reference on the node's two hubs (the second a pitch out)."""
    phis, D = np.radians(phis), np.asarray(D, float)
    return min(hub_clearance_reference(phis, D, HW), hub_clearance_reference(phis, D + PITCH, HW))


def test_compiled_polygon_distances_equal_the_numpy_reference():
    from linkcad.linkage.hub_kernels import poly_distances as compiled

    rng = np.random.default_rng(3)
    n = 4000
    a = rng.uniform(0, 2 * np.pi, (2, n))
    w = rng.uniform(0.1, 4.0, (2, n, 2))
    c = rng.normal(0, 3, (2, n, 1, 2))
    sq = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    R = np.stack([np.stack([np.cos(a), -np.sin(a)], -1), np.stack([np.sin(a), np.cos(a)], -1)], -2)
    P, Q = (np.einsum("nvk,njk->nvj", sq[None] * w[i][:, None], R[i]) + c[i] for i in range(2))
    ref = poly_distances(P, Q)
    assert 0.2 < np.mean(ref == 0) < 0.8  # both overlapping and separated pairs
    assert np.allclose(compiled(P, Q), ref, rtol=0, atol=1e-12)
    # the hub's own rectangles: a plate 1e4 long against washers and bosses
    r = unit_rects(np.linspace(LO, 40, 50), HW).reshape(-1, 4, 2)
    P, Q = r, np.roll(r, 7, axis=0) + [0.5, 1.0]
    assert np.allclose(compiled(P, Q), poly_distances(P, Q), rtol=0, atol=1e-9)


def test_compiled_crank_gaps_equal_the_numpy_reference():
    """Cranked bars at a hub (random azimuths, layers and crank runs): the compiled gaps
    equal numpy's, meeting, near and apart pairs all present."""
    from linkcad.linkage.hubs import crank_elements, crank_gaps, crank_gaps_reference

    rng = np.random.default_rng(5)
    n = 300
    hub = rng.uniform(LO, 30, n)
    body = rng.choice([-1.0, 1.0], n) * rng.uniform(0.5 * PITCH, 2 * PITCH, n)
    arm = rng.uniform(20, 80, n)
    a1 = rng.uniform(5, 15, n)
    a1[::7] = arm[::7]  # some left straight
    el = crank_elements(hub, body, a1, a1 + rng.uniform(3, 12, n), arm, HW)
    phis = rng.uniform(-np.pi, np.pi, n)
    i, j = rng.integers(0, n, (2, 4000))
    i, j = i[i != j], j[i != j]
    ref = crank_gaps_reference(phis, el, i, j)
    got = crank_gaps(phis, el, i, j)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref))
    fin = np.isfinite(ref)
    assert np.allclose(got[fin], ref[fin], rtol=0, atol=1e-9)
    assert np.mean(ref <= 0) > 0.05 and np.mean(fin & (ref > 0)) > 0.05 and np.mean(~fin) > 0.05
    assert crank_gaps(phis, el, i[:0], j[:0]).shape == (0,)
    # the outlines themselves, compiled and numpy, with straight bars and flat ramps
    body[::11] = hub[::11]
    for a2 in (a1 + rng.uniform(3, 12, n), a1):
        got = crank_elements(hub, body, a1, a2, arm, HW)
        assert np.array_equal(got, crank_elements(hub, body, a1, a2, arm, HW, compiled=False))


def test_pair_clearances_equal_hub_clearance_on_both_hubs():
    """The compiled pairs equal their numpy reference and the hub check's own loop."""
    from linkcad.linkage.stagger import pair_clearances_reference

    rng = np.random.default_rng(0)
    phi = rng.uniform(-np.pi, np.pi, (3000, 2))
    D = rng.uniform(LO, 45, (3000, 2))
    got = pair_clearances(phi[:, 0], D[:, 0], phi[:, 1], D[:, 1], HW)
    ref = pair_clearances_reference(phi[:, 0], D[:, 0], phi[:, 1], D[:, 1], HW)
    assert 0.1 < np.mean(ref == 0) < 0.9 and np.allclose(got, ref, rtol=0, atol=1e-9)
    phi, D = phi[:40], D[:40]
    got = pair_clearances(phi[:, 0], D[:, 0], phi[:, 1], D[:, 1], HW)
    ref = [min(hub_clearance(p, d, HW), hub_clearance(p, d + PITCH, HW)) for p, d in zip(phi, D)]
    assert np.allclose(got, ref, rtol=0, atol=1e-9)
    assert np.any(np.array(ref) == 0) and np.any(np.array(ref) > HW.clearance)


@pytest.mark.parametrize("phis", [[0, 15], [0, 20], [0, 16, 130, 245], [0, 12, 24, 120, 240],
                                  [0, 15, 180]])
def test_narrow_nodes_that_one_offset_cannot_clear_are_staggered(phis):
    """Each is narrower than any one offset clears (the offset table is inf there); the
    staggered offsets clear by the loop oracle, and every offset is needed: the unit
    placed last cannot come down a step."""
    gaps = np.diff(np.r_[phis, phis[0] + 360])
    assert not np.isfinite(hub_offset_table(HW)[int(np.floor(gaps.min()))])
    D = staggered_offsets(np.radians(phis), HW, LO)
    assert D is not None and D.min() >= LO and D.max() < 60
    assert both_hubs(phis, D) >= HW.clearance - 1e-9
    top = int(np.argmax(D))
    lower = D.copy()
    lower[top] -= 0.25
    assert both_hubs(phis, lower) < HW.clearance


def test_wide_nodes_keep_the_smallest_offset_and_too_narrow_ones_have_none():
    assert np.array_equal(staggered_offsets(np.radians([0, 90, 180, 270]), HW, LO), [LO] * 4)
    assert staggered_offsets(np.radians([0, 4]), HW, LO, max_offset=60) is None


def test_staggered_pair_is_lower_than_one_offset_where_both_clear():
    """At 30 deg one offset needs about 60 mm; staggered, no unit is over 25 mm."""
    one = hub_offset_table(HW)[30]
    D = staggered_offsets(np.radians([0, 30]), HW, LO)
    assert 50 < one and D.max() < 25 and both_hubs([0, 30], D) >= HW.clearance - 1e-9


def test_staggered_offsets_do_not_depend_on_where_the_azimuths_start_or_the_unit_order():
    """The kit (hub_azimuths) and the optimiser (unit_azimuths) list a node's units from
    different references and in different orders: each unit gets the same offset."""
    phis, ids = np.radians([0.0, 16.0, 130.0, 245.0]), np.array([7, 3, 9, 1])
    D = staggered_offsets(phis, HW, LO, ids=ids)
    for perm, turn in (([2, 0, 3, 1], 1.234), ([3, 2, 1, 0], -2.0)):
        again = staggered_offsets(phis[perm] + turn, HW, LO, ids=ids[perm])
        assert np.array_equal(again, D[perm])
    # equal gaps: the unit with the smallest id starts, wherever the list starts
    sym, ids = np.radians([0.0, 14.0, 180.0, 194.0]), np.array([4, 2, 6, 0])
    D = staggered_offsets(sym, HW, LO, ids=ids)
    assert np.array_equal(staggered_offsets(np.roll(sym, 1) + 0.3, HW, LO, ids=np.roll(ids, 1)),
                          np.roll(D, 1))
    assert D[0] < D[1] and D[2] < D[3]  # in each narrow pair the counter-clockwise unit is out
