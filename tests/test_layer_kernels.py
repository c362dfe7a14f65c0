"""The layer rule's compiled pieces (linkcad.linkage.layer_kernels) held to their numpy
forms: the cranks' runs to the bit, the azimuths and gaps to 1e-12 rad (numpy's
vectorised arctan2 and einsum round differently from libm's), the pins along a bar and
the crank clashes exactly."""

import copy

import numpy as np
import pytest

from linkcad.collision.thick_parts import JointModel
from linkcad.linkage import nodes
from linkcad.linkage.cranks import crank_clashes, crank_fits, crank_run, crank_runs, pins_along
from linkcad.linkage.layers import body_layers, hub_layers
from linkcad.presets import load_hardware

HW = load_hardware("m3")


@pytest.fixture(scope="module")
def designs():
    import linkcad

    return {s: linkcad.design(s, size=400, hardware="m3") for s in ("sphere", "torus", "cube", "ellipsoid")}


def samples(d, k=4, seed=0):
    """The design's linkage and k of it with node tracks moved and lengths scaled, as the
    annealer makes them."""
    from linkcad.optimize.problem import rebuild_linkage

    base = d.linkage
    nn = int(np.count_nonzero(base.track_node >= 0))
    rng = np.random.default_rng(seed)
    out = [base]
    for _ in range(k):
        P = base.p[:nn] + rng.normal(0, 2.0, (nn, 3))
        L = base.L[:nn] * np.exp(rng.normal(0, 0.05, nn))
        out.append(rebuild_linkage(base, P, base.n[:nn], L))
    return out


def test_compiled_crank_runs_equal_the_numpy_form_to_the_bit():
    rng = np.random.default_rng(0)
    n = 20000
    zh, zb = rng.uniform(-20, 20, n), rng.uniform(-8, 8, n)  # bodies on both sides
    side = rng.choice([-1, 1], n)
    arm = rng.uniform(2, 120, n)  # short arms: no turn room, crank does not fit
    along = rng.random(n) < 0.5
    a1, a2, fits = crank_runs(zh, zb, side, arm, HW, along)
    b1, b2 = crank_run(zh, zb, side, arm, HW, along, compiled=False)
    assert np.array_equal(a1, b1) and np.array_equal(a2, b2)
    want = crank_fits(zh, zb, side, arm, HW, along, compiled=False)
    assert np.array_equal(fits, want) and 0.1 < want.mean() < 0.9
    assert np.array_equal(crank_fits(zh, zb, side, arm, HW, along), want)
    for args in ((12.45, 1.65, -1, 80.0), (15.75, 4.95, 1, 80.0), (13.6, 4.95, 1, 25.0)):
        for al in (True, False):
            assert crank_run(*args, HW, al) == crank_run(*args, HW, al, compiled=False)
            assert crank_fits(*args, HW, al) == crank_fits(*args, HW, al, compiled=False)
    got = crank_run(np.zeros(0), np.zeros(0), np.zeros(0, int), np.zeros(0), HW, True)
    assert got[0].shape == got[1].shape == (0,)


def test_compiled_azimuths_and_gaps_equal_the_numpy_forms(designs):
    checked = 0
    for d in designs.values():
        for lk in samples(d):
            U = nodes.node_units(lk)
            chi = np.where(np.arange(lk.n_tracks) % 3 == 0, -1.0, 1.0)
            got, want = nodes.unit_azimuths(lk, U, chi), nodes.unit_azimuths(lk, U, chi,
                                                                              compiled=False)
            assert np.array_equal(np.isnan(got), np.isnan(want))
            assert np.nanmax(np.abs(got - want)) < 1e-12
            # the kernel's rows start where numpy's do up to the reference unit's rounding
            # (0 or just under 2 pi): the same gaps, cyclically
            g, w = nodes.hub_gaps(lk, U), nodes.hub_gaps(lk, U, compiled=False)
            assert np.array_equal(np.sort(np.isfinite(g), 1), np.sort(np.isfinite(w), 1))
            assert np.allclose(np.sort(g, 1), np.sort(w, 1), rtol=0, atol=1e-12)
            assert np.allclose(np.nansum(np.where(np.isfinite(g), g, 0), 1)[U[:, 1] >= 0],
                               2 * np.pi)
            checked += 1
    assert checked == 20


def test_compiled_pins_along_and_crank_clashes_equal_the_numpy_forms(designs):
    clashed = 0
    for name, d in designs.items():
        for lk in samples(d, 3, seed=1):
            lk = copy.deepcopy(lk)
            lk.extra["cranks"] = True
            model = JointModel.following(lk, HW)
            D = model.offsets(lk)
            if D is None:
                continue
            chi, pitch = model.chirality, model.pitch
            for scale in (1.0, 1.5):  # hub layers further out: longer ramps meet more
                hub = hub_layers(lk, D, pitch, chi, model.stagger) * scale
                body = body_layers(lk, pitch, chi)
                along = pins_along(lk, hub)
                assert np.array_equal(along, pins_along(lk, hub, compiled=False))
                side, arm = nodes.node_sides(lk), nodes.node_arms(lk)
                straight = ~np.asarray(crank_fits(hub, body, side, arm, HW, along))
                straight = straight[lk.unit_bars[:, 0]] | straight[lk.unit_bars[:, 1]]
                got = crank_clashes(lk, chi, hub, body, side, arm, straight, HW)
                want = crank_clashes(lk, chi, hub, body, side, arm, straight, HW,
                                     compiled=False)
                assert np.array_equal(got, want)
                clashed += int(got.sum())
    assert clashed > 0  # some cranks met, so the comparison saw both answers


def test_compiled_rows_equal_the_numpy_form_to_the_bit(designs):
    """thick_parts.rows by the rows kernel: the same rows, ids, segments and keys as numpy's,
    for the kit's capsules (cranked arms), the bend's particles (no cranks), points
    without bars, and with and without the hardware axes."""
    import dataclasses

    from linkcad.collision.thick_parts import rows
    from linkcad.linkage.cranks import cranks

    cranked = 0
    for d in designs.values():
        for lk in samples(d, 2, seed=2):
            for kit in (True, False):
                m = JointModel.following(lk, HW, kit=kit)
                z = m.layer_rows(lk)
                for model in (m, dataclasses.replace(m, bar_radius=0.0),
                              dataclasses.replace(m, stack=None)):
                    got, want = rows(lk, model, z), rows(lk, model, z, compiled=False)
                    assert got[7:9] == want[7:9]  # arms and particles counted alike
                    for x, y in zip(got[:7] + got[9:10] + got[10], want[:7] + want[9:10] +
                                    want[10]):
                        assert x.dtype == y.dtype and np.array_equal(x, y)
                cranked += kit and len(cranks(lk, z, HW)[0]) > 0
    assert cranked  # crank rows were there to compare


def test_compiled_bar_layers_equal_the_numpy_forms_to_the_bit(designs):
    from linkcad.linkage.layers import bar_layers

    rng = np.random.default_rng(4)
    for d in designs.values():
        for lk in samples(d, 2, seed=3):
            chi = rng.choice([-1.0, 1.0], lk.n_tracks)
            D = rng.uniform(3, 20, lk.n_tracks)
            for stagger in (None, rng.uniform(0, 4, lk.n_units)):
                got = bar_layers(lk, D, 3.4, chi, stagger)
                want = bar_layers(lk, D, 3.4, chi, stagger, compiled=False)
                for x, y in zip(got, want):
                    assert np.array_equal(x, y)
                assert 0 < got[3].mean() < 1  # edges with their units on one side and not
