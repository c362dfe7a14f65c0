"""Bent bars (paper 5.3): energies, Jacobians, bending, and the contraction run."""

import numpy as np
import pytest
from conftest import builtin_linkage

from linkcad.deform import energies, solve
from linkcad.deform import model as rods
from linkcad.linkage import layers as joints
from linkcad.linkage.motion import bar_motion
from linkcad.presets import load_hardware

HW = load_hardware("m3")


def _fd(fun, z, h=1e-6):
    r0 = fun(z)
    J = np.zeros((len(r0), len(z)))
    for k in range(len(z)):
        dz = np.zeros_like(z)
        dz[k] = h
        J[:, k] = (fun(z + dz) - fun(z - dz)) / (2 * h)
    return J


@pytest.fixture(scope="module")
def small():
    lk = builtin_linkage("cube")
    ch = rods.make_chains(lk, HW, segments=4)
    return lk, ch


def test_straight_chains_have_zero_elastic_energy(small):
    lk, ch = small
    r, _ = energies.elastic(ch, ch.X0)
    assert np.abs(r).max() < 1e-12


def test_cranked_chains_at_rest_have_zero_elastic_energy():
    """A cranked arm's rest shape (pad, ramp, body) is its rest: bending counts from its
    own curvature, or the first solve flattens the ramp (a mug's kit at 400 mm stopped
    at its first step with a 0.24 mm kink there, 'curvature 1.6897 /mm')."""
    lk = builtin_linkage("cube")
    off, _ = rods.layer_offsets(lk, HW)
    ch = rods.make_chains(lk, HW, segments=12, bar_offset=off)
    assert off.cranks  # (else no test)
    r, _ = energies.elastic(ch, ch.X0)
    assert np.abs(r).max() < 1e-12


def test_elastic_jacobian_matches_finite_differences(small):
    lk, ch = small
    rng = np.random.default_rng(0)
    z = ch.X0[:, 1:-1].ravel() + rng.normal(0, 0.5, ch.n_free * 3)
    r, J = energies.elastic(ch, rods.unpack(ch, z))
    Jfd = _fd(lambda q: energies.elastic(ch, rods.unpack(ch, q))[0], z)
    assert np.abs(J.toarray() - Jfd).max() < 1e-6 * max(1.0, np.abs(Jfd).max())


def test_collision_jacobian_matches_finite_differences(small):
    lk, ch = small
    rng = np.random.default_rng(1)
    alphas = solve.step_alphas(lk, 40)
    motions = [bar_motion(lk, ch.alpha_max, a) for a in alphas]
    z = ch.X0[:, 1:-1].ravel() + rng.normal(0, 0.3, ch.n_free * 3)
    X = rods.unpack(ch, z)
    # plant pairs: particles of chains that count, put at inflated-overlap distance
    P = ch.X0.shape[1]
    pairs = []
    for ci in range(0, ch.X0.shape[0], 7):
        for cj in range(ch.X0.shape[0]):
            if not rods.never_count(ch, np.array([ci]), np.array([cj]))[0]:
                pairs.append([ci * P + 2, cj * P + 2])
                break
    pairs = np.array(pairs)
    flat = rods.posed(ch, X, motions[-1]).reshape(-1, 3)
    d = np.linalg.norm(flat[pairs[:, 0]] - flat[pairs[:, 1]], axis=1)
    # residuals are active (d < 1) for some terms only when close; use a big inflate to test
    terms = [(pairs, motions[-1])]
    old = energies.INFLATE
    energies.INFLATE = 2.0 * d.max() / (2 * HW.bar_thickness / 2)
    try:
        r, J = energies.collision(ch, X, terms)
        assert np.count_nonzero(r) >= len(pairs) // 2
        Jfd = _fd(lambda q: energies.collision(ch, rods.unpack(ch, q), terms)[0], z)
    finally:
        energies.INFLATE = old
    assert np.abs(J.toarray() - Jfd).max() < 1e-5 * max(1.0, np.abs(Jfd).max())


def test_active_chain_residuals_are_the_full_ones_restricted(small):
    """The solve moves only the chains in a collision term (and bent ones); its
    residuals and Jacobian must be the full problem's rows and columns for them."""
    lk, ch = small
    rng = np.random.default_rng(3)
    C, P = ch.X0.shape[:2]
    X = ch.X0.copy()
    X[5, 1:-1] += rng.normal(0, 0.4, X[5, 1:-1].shape)  # a bent chain in no term
    pairs = np.array([[c * P + 2, d * P + 1] for c, d in ((0, 9), (12, 30))
                      if not rods.never_count(ch, np.array([c]), np.array([d]))[0]])
    assert len(pairs) == 2
    M = bar_motion(lk, ch.alpha_max, float(solve.step_alphas(lk, 40)[-1]))
    old = energies.INFLATE
    energies.INFLATE = 50.0  # every planted pair active
    try:
        terms = [(pairs, M)]
        act = rods.active_chains(ch, X, terms)
        assert act.tolist() == [0, 5, 9, 12, 30]
        r_full, J_full = energies.residuals(ch, X[:, 1:-1].ravel(), terms)
        r_act, J_act = energies.residuals(ch, X[act, 1:-1].ravel(), terms, act, X)
    finally:
        energies.INFLATE = old
    idx = rods.free_index(ch)[act, 1:-1].ravel()
    cols = (3 * idx[:, None] + np.arange(3)).ravel()
    # elastic rows of the active chains, then all collision rows
    ne = (P - 1) + 3 * (P - 2)
    rows_s = (np.arange(C * (P - 1)).reshape(C, P - 1)[act]).ravel()
    rows_b = (C * (P - 1) + np.arange(3 * C * (P - 2)).reshape(C, -1)[act]).ravel()
    rows = np.concatenate([rows_s, rows_b, C * ne + np.arange(len(pairs))])
    assert np.array_equal(r_act, r_full[rows])
    assert np.abs(J_act.toarray() - J_full.toarray()[rows][:, cols]).max() == 0.0
    # what the active chains leave out is zero: straight chains in no term
    rest = np.setdiff1d(np.arange(len(r_full)), rows)
    assert np.abs(r_full[rest]).max() < 1e-12


def test_chain_pushed_by_obstacle_bends_and_keeps_its_ends():
    """One straight chain, a fixed obstacle particle on its path: the solve bends it."""
    from scipy.optimize import least_squares

    X0 = np.zeros((1, 9, 3))
    X0[0, :, 0] = np.linspace(0, 80, 9)
    ch = rods.Chains(X0, np.full((1, 9), 1.5), np.array([[0, -1, 0, 0]]), np.array([0]), 1.0)
    ch.radius[0, [0, -1]] = 3.5
    obstacle = np.array([40.0, 1.0, 0.0])
    r_ob = 3.0

    def fun(z):
        X = rods.unpack(ch, z)
        r, J = energies.elastic(ch, X)
        d = np.linalg.norm(X[0] - obstacle, axis=1) / (energies.INFLATE * (1.5 + r_ob))
        d = np.maximum(d, 1e-9)
        rc = np.where(d < 1, np.sqrt(energies.BETA) * (1 - d) / np.sqrt(d), 0.0)
        return np.concatenate([r, 10 * rc[1:-1]])

    sol = least_squares(fun, X0[0, 1:-1].ravel())
    X = rods.unpack(ch, sol.x)
    assert np.allclose(X[0, [0, -1]], X0[0, [0, -1]])  # ends fixed
    gap = np.linalg.norm(X[0] - obstacle, axis=1).min()
    assert gap > 1.5 + r_ob  # pushed clear of the obstacle (uninflated)
    assert X[0, 4, 1] < -0.5  # bent away from it
    length = np.linalg.norm(np.diff(X[0], axis=0), axis=1).sum()
    assert abs(length / 80.0 - 1) < 0.02


def _unit_gaps(lk, ch, Xa):
    """Independent: per chain pair of one unit, the in-plane distance from each bar's
    endpoint particle to the other bar's inner particles, minus the mechanical reach."""
    C, P = Xa.shape[:2]
    reach = HW.joint_radius + HW.bar_width / 2 + HW.clearance
    gaps = []
    for c in range(C):
        for o in range(C):
            if ch.arm[o, 3] != ch.arm[c, 3] or ch.arm[o, 2] == ch.arm[c, 2]:
                continue
            n = lk.plane_normal[ch.arm[c, 3]]
            d = Xa[o, 1:-1] - Xa[c, 0]
            d = d - np.outer(d @ n, n)
            gaps.append(np.linalg.norm(d, axis=1).min() - reach)
    return np.array(gaps)


@pytest.mark.parametrize("layers", [False, True])
def test_deform_run_is_collision_free_at_every_step(layers):
    """Independent check: every accepted step has no overlapping particles that count
    (bars of one unit: no endpoint joint within the mechanical reach of the other bar,
    in the unit plane) and chains within 2% of their rest length; ends never move."""
    lk = builtin_linkage("cube")
    off = rods.layer_offsets(lk, HW)[0] if layers else None
    ch, res = solve.deform(lk, HW, steps=40, segments=6, max_nfev=30, bar_offset=off)
    assert res.alpha <= res.straight_alpha + 1e-12
    assert np.allclose(res.X[:, [0, -1]], ch.X0[:, [0, -1]])
    from linkcad.linkage.mechanics import joint_limit

    alphas = solve.step_alphas(lk, 40, min(joint_limit(lk, HW), lk.alpha_range[0]))
    for a in alphas[:res.step + 1]:
        Xa = rods.posed(ch, res.X, bar_motion(lk, ch.alpha_max, a))
        flat, rad = Xa.reshape(-1, 3), ch.radius.ravel()
        P = Xa.shape[1]
        # brute force over all particle pairs that count
        d = np.linalg.norm(flat[:, None] - flat[None], axis=2)
        ci = np.repeat(np.arange(Xa.shape[0]), P)
        ok = ~rods.never_count(ch, ci[:, None].repeat(len(ci), 1).ravel(),
                               np.tile(ci, len(ci))).reshape(len(ci), len(ci))
        need = rad[:, None] + rad[None]
        assert not np.any(ok & (d < need - 1e-9)), a
        assert _unit_gaps(lk, ch, Xa).min() >= -1e-9, a
    rest = np.linalg.norm(np.diff(ch.X0, axis=1), axis=2).sum(axis=1)
    now = np.linalg.norm(np.diff(res.X, axis=1), axis=2).sum(axis=1)
    assert np.all(np.abs(now / rest - 1) < 0.02)
    # no bar leaves its layer by more than half the axial gap (its neighbour's room)
    off = np.abs(np.einsum("cpk,ck->cp", res.X - ch.X0, ch.normal))
    assert off.max() <= HW.axial_gap / 2 + 1e-9


def _straight_layers(lk):
    """Every bar straight on its hub layer (the kit's layers before cranks, where the
    cube's bend still has work to do)."""
    st = joints.stacking(lk, HW)
    node = lk.track_node[lk.bar_ends[:, :, 0]] >= 0
    hub = np.where(node[:, 0], st.end_z[:, 0], st.end_z[:, 1])
    return hub[:, None] * lk.plane_normal[lk.bar_unit]


def test_bars_bend_round_in_their_planes_not_into_the_next_layer():
    # `build cube --deform` once bent a bar 0.65 mm out of its plane into its unit
    # partner, 0.5 mm away on the next layer (9 mm^3 of interference in the solids). The
    # layer penalty keeps every particle within its room, and the bend gets as far
    lk = builtin_linkage("cube")
    off = _straight_layers(lk)
    # (the bends as they went: on the cube the joints end both where straight bars stop)
    _, free = solve.deform(lk, HW, steps=40, segments=12, max_nfev=30, bar_offset=off,
                           limits=rods.Limits(max_out_of_plane=np.inf), keep_straight=False)
    ch, res = solve.deform(lk, HW, steps=40, segments=12, max_nfev=30, bar_offset=off,
                           keep_straight=False)
    moved = np.abs(np.einsum("cpk,ck->cp", free.X - ch.X0, ch.normal)).max()
    assert moved > HW.axial_gap / 2, "the free bend leaves its layer's room (else: no test)"
    assert np.abs(np.einsum("cpk,ck->cp", res.X - ch.X0, ch.normal)).max() <= HW.axial_gap / 2
    assert res.alpha <= free.alpha + 1e-3
    # the residual is zero on the layers, one per particle, and its Jacobian its derivative
    assert not np.any(energies.layer(ch, ch.X0)[0])
    r0, _ = energies.layer(ch, res.X)
    X = res.X.copy()
    X[0, 2] += 0.2 * ch.normal[0]  # one particle (chain 0, free variable 1) past its room
    r, J = energies.layer(ch, X)
    assert np.count_nonzero(r != r0) == 1 and r.max() > 0
    z = X[:, 1:-1].ravel()
    e = np.zeros_like(z)
    e[3:6] = ch.normal[0]
    h = 1e-6
    Xp = rods.unpack(ch, z + h * e)
    fd = (energies.layer(ch, Xp)[0] - r) / h
    assert np.allclose(J @ e, fd, atol=1e-4)


def test_a_bend_stopped_early_keeps_the_straight_bars():
    """Contacts bend bars before straight ones would overlap (the radii are inflated
    1.1x); when a limit stops that bend first, the straight bars are the result."""
    lk = builtin_linkage("cube")
    off = _straight_layers(lk)
    ch, res = solve.deform(lk, HW, steps=400, segments=6, max_nfev=30, bar_offset=off,
                          limits=rods.Limits(1e-6, 1e-6))
    assert "kept straight" in res.stop and "bend limit" in res.stop
    assert res.alpha == res.straight_alpha < lk.alpha_range[1]
    assert np.array_equal(res.X, ch.X0)
    from linkcad.linkage.mechanics import joint_limit

    alphas = solve.step_alphas(lk, 400, min(joint_limit(lk, HW), lk.alpha_range[0]))
    assert alphas[res.step] >= res.alpha > alphas[res.step + 1]
    # where straight bars stop, to within the bisection: clear there, overlapping just past
    for a, n in ((res.alpha, 0), (np.cos(np.arccos(res.alpha) + 1e-6), 1)):
        M = bar_motion(lk, ch.alpha_max, a)
        assert (len(energies.overlaps(ch, rods.posed(ch, ch.X0, M))) > 0) == n, a


def test_deform_cli_writes_polylines_and_resumes(tmp_path):
    """The cube's bend gets no further than its straight bars (its joints end both): the
    run records the bend, writes no polylines (so the kit is the straight design's, its
    claim from the capsules) and the report says the bars stay straight; resuming gives
    the same answer. A bend kept as it went writes a polyline per bar that reads back."""
    import json

    from linkcad.cli.main import main
    from linkcad.deform.model import layers_or_planes
    from linkcad.linkage.model import Linkage, read_linkage

    run = tmp_path / "cube"
    assert main(["design", "cube", "-o", str(run)]) == 0
    straight_kit = json.loads((run / "linkage.json").read_text())["kit_contraction_ratio"]
    assert main(["deform", str(run), "--steps", "30", "--segments", "6"]) == 0
    doc = json.loads((run / "linkage.json").read_text())
    # what the bent kit answers to: the straight bars' kit by design's model
    assert doc["straight_kit_contraction_ratio"] == straight_kit
    assert doc["profile"] == {"width": HW.bar_width, "thickness": HW.bar_thickness}
    assert doc["joint_radius"] == HW.joint_radius
    for key in ("thick_collision_alpha", "deformed_contraction_ratio", "deform"):
        assert key in doc
    assert doc["deform"]["layers"] is True  # bent where the kit puts the bars
    assert set(doc["deform"]["chirality"]) <= {-1, 1}
    assert doc["deform"]["kept_straight"] is True and "kept straight" in doc["deform"]["stop"]
    lk = read_linkage(run / "linkage.json")
    assert lk.polylines == {}  # the kit builds the straight design
    assert (run / "linkage.straight.json").is_file()
    # the report says what bending gained, from these fields
    html = (run / "report.html").read_text()
    gain = 100 * (1 - doc["deformed_contraction_ratio"] / doc["straight_contraction_ratio"])
    assert 'id="bending"' in html and f'<span class="gain">{gain:.1f}%</span>' in html
    assert '<span class="bent">0</span>' in html and 'class="kept-straight"' in html
    # resume from the checkpoint: same answer, nothing re-solved past the end
    assert main(["deform", str(run), "--steps", "30", "--segments", "6", "--resume"]) == 0
    again = json.loads((run / "linkage.json").read_text())
    assert again["deformed_alpha"] == doc["deformed_alpha"]
    # the bend as it went (keep_straight=False): a polyline per bar, valid on read
    base = read_linkage(run / "linkage.straight.json")
    off, chi, _ = layers_or_planes(base, HW)
    ch, res = solve.deform(base, HW, steps=8, segments=6, bar_offset=off, keep_straight=False)
    assert not res.kept_straight
    out = solve.bent_linkage(base, HW, ch, res, 8, off, chi, None, 1.0)
    back = Linkage.from_dict(json.loads(json.dumps(out.to_dict())))
    assert len(back.polylines) == base.n_bars and back.extra["deform"]["kept_straight"] is False
    # its kit is predicted where the bend got to, no longer as the straight design
    from linkcad.collision.thick_parts import JointModel, parts_ratio

    want = parts_ratio(base, JointModel.following(base, HW), res.alpha)
    assert back.extra["kit_contraction_ratio"] == pytest.approx(want, rel=1e-12)
    assert back.extra["straight_kit_contraction_ratio"] == straight_kit != want


def test_time_budget_stops_early_and_resume_finishes_the_same():
    lk = builtin_linkage("cube")
    _, full = solve.deform(lk, HW, steps=30, segments=6, max_nfev=30)
    ch, part = solve.deform(lk, HW, steps=30, segments=6, max_nfev=30, time_budget=0.0)
    assert part.stop.startswith("time budget") and part.step < full.step
    _, rest = solve.deform(lk, HW, steps=30, segments=6, max_nfev=30,
                          start={"X": part.X, "step": part.step})
    assert rest.alpha == full.alpha and np.allclose(rest.X, full.X)


def test_time_budget_holds_inside_a_solve(monkeypatch):
    """The budget is checked at every residual evaluation, so a long solve stops
    mid-way. A fake clock ticks 1 s a reading; the torus run reads it 45 times
    (its solves bend bars), the budget allows 20."""
    lk = builtin_linkage("torus")
    _, full = solve.deform(lk, HW, steps=30, segments=6, max_nfev=30)
    clock = iter(range(10 ** 6))
    monkeypatch.setattr(solve.time, "monotonic", lambda: float(next(clock)))
    _, part = solve.deform(lk, HW, steps=30, segments=6, max_nfev=30, time_budget=20.0)
    used = next(clock)
    monkeypatch.undo()
    assert part.stop.startswith("time budget") and part.step <= full.step
    assert used == 22  # the start, 20 readings within budget, the one past it
    _, rest = solve.deform(lk, HW, steps=30, segments=6, max_nfev=30,
                          start={"X": part.X, "step": part.step})
    assert rest.alpha == full.alpha and np.allclose(rest.X, full.X)


def test_unit_joint_pairs_follow_the_mechanical_rule():
    """Straight bars: a unit's endpoint joint meets its other bar where the mechanical
    range ends (segment distance, world coordinates, computed here), not earlier."""
    from linkcad.linkage.mechanics import joint_limit

    lk = builtin_linkage("torus")  # its range ends where a joint meets a bar
    lo, hi = lk.alpha_range
    floor = joint_limit(lk, HW)
    assert floor < lo - 0.02
    ch = rods.make_chains(lk, HW)
    reach = HW.joint_radius + HW.bar_width / 2 + HW.clearance
    P = ch.X0.shape[1]
    seen_block = False
    for a in np.linspace(hi, floor, 25):
        pts = lk.bar_points(a)  # (B, 3, 3): end 0, hinge, end 1
        margin = np.inf
        for u in range(lk.n_units):
            b0, b1 = np.flatnonzero(lk.bar_unit == u)
            for j, o in ((b0, b1), (b1, b0)):
                for e in (0, 2):
                    for k in (0, 2):
                        s0, s1 = pts[o, 1], pts[o, k]
                        t = np.clip((pts[j, e] - s0) @ (s1 - s0) / ((s1 - s0) @ (s1 - s0)), 0, 1)
                        margin = min(margin, np.linalg.norm(pts[j, e] - s0 - t * (s1 - s0)) - reach)
        ov = energies.overlaps(ch, rods.posed(ch, ch.X0, bar_motion(lk, ch.alpha_max, a)))
        unit_ov = ov[ch.arm[ov[:, 0] // P, 3] == ch.arm[ov[:, 1] // P, 3]] if len(ov) else ov
        if margin >= 0:
            assert len(unit_ov) == 0, a  # the particles never block where the rule does not
        elif margin < -0.5:
            assert len(unit_ov) > 0, a  # and they see a joint well inside a bar
            seen_block = True
    assert seen_block


def test_layers_move_bars_along_their_normals_and_polylines_stay_centrelines():
    lk = builtin_linkage("cube")
    off, chi = rods.layer_offsets(lk, HW)
    assert set(np.unique(chi)) <= {-1.0, 1.0}
    flat = rods.make_chains(lk, HW, segments=12)
    ch = rods.make_chains(lk, HW, segments=12, bar_offset=off)
    N = lk.plane_normal[ch.arm[:, 3]]
    assert np.allclose(np.cross(ch.offset, N[:, None]), 0) and np.abs(ch.offset).max() > 1
    assert np.allclose(ch.X0 - ch.offset, flat.X0)
    # the particles follow the kit's layers: the node end on its hub layer, the hinge on
    # the body layer, the crank between (the layers' rows, along the normal)
    z = np.einsum("cpk,ck->cp", ch.offset, N)
    b, k = ch.arm[:, 2], np.arange(len(ch.arm)) % 2
    assert np.allclose(z[:, 0], off.z[b, k]) and np.allclose(z[:, -1], off.z[b, 2])
    cranked = [c for c in range(len(b)) if off.cranks.get(int(b[c]), (-1,))[0] == k[c]]
    assert cranked and all(np.all(np.diff(z[c]) * np.sign(off.cranks[int(b[c])][1]) <= 1e-12)
                           for c in cranked)
    got, want = rods.polylines(ch, ch.X0), rods.polylines(flat, flat.X0)
    assert all(np.allclose(got[b], want[b]) for b in want)
    # a bar turns about its unit normal: the offset rides along rigidly
    M = bar_motion(lk, ch.alpha_max, 0.8)
    assert np.allclose(rods.posed(ch, ch.X0, M) - ch.offset, rods.posed(flat, flat.X0, M))


def test_in_plane_collision_jacobian_matches_finite_differences(small):
    lk, ch = small
    rng = np.random.default_rng(2)
    z = ch.X0[:, 1:-1].ravel() + rng.normal(0, 0.3, ch.n_free * 3)
    X = rods.unpack(ch, z)
    pairs = ch.unit_pairs[::5]
    M = bar_motion(lk, ch.alpha_max, 0.5)
    old = ch.unit_reach
    ch.unit_reach = 2 * lk.size  # every planted pair active
    try:
        r, J = energies.collision(ch, X, [(pairs, M)])
        assert np.count_nonzero(r) == len(pairs)
        Jfd = _fd(lambda q: energies.collision(ch, rods.unpack(ch, q), [(pairs, M)])[0], z)
    finally:
        ch.unit_reach = old
    assert np.abs(J.toarray() - Jfd).max() < 1e-5 * max(1.0, np.abs(Jfd).max())


def test_deform_cli_bends_on_the_planes_when_the_kit_cannot_stack(tmp_path, monkeypatch, capsys):
    import json

    from linkcad.cli.main import main
    from linkcad.errors import LinkcadError
    from linkcad.linkage import layers as joints

    run = tmp_path / "cube"
    assert main(["design", "cube", "-o", str(run), "--no-report"]) == 0

    def refuse(*a, **k):
        raise LinkcadError("no hub layer offset clears them", item="node 3 (track 3)")

    monkeypatch.setattr(joints, "stacking", refuse)
    assert main(["deform", str(run), "--steps", "8", "--segments", "4"]) == 0
    err = capsys.readouterr().err
    assert "no kit layers" in err and "node 3 (track 3)" in err
    doc = json.loads((run / "linkage.json").read_text())
    assert doc["deform"]["layers"] is False and doc["deform"]["chirality"] is None


def test_joint_pairs_are_fixed_particles_on_both_sides(small):
    _, ch = small
    P = ch.X0.shape[1]  # particles per chain: 0 the endpoint joint, P - 1 the hinge
    pairs = np.array([[0, P + P - 1],          # joint - hinge of another chain: fixed
                      [P - 1, 3 * P],          # hinge - endpoint joint: fixed
                      [1, 2 * P],              # a free particle - a joint
                      [2, 3 * P + 2]])         # two free particles
    assert rods.joint_pairs(ch, pairs).tolist() == [True, True, False, False]


def test_bench_deform_optimized_reports_the_pipeline(monkeypatch, tmp_path):
    """``bench deform --optimize``: M3 design, repositioned with that hardware, bent.
    The bend is faked (its own tests are above); the repositioned ratio must
    recompute from the saved linkage, and the row must say what ends its motion."""
    import json

    from linkcad.bench import deform as bench_deform
    from linkcad.cli import main as cli
    from linkcad.collision.detector import earliest_collision
    from linkcad.collision.thick_parts import JointModel
    from linkcad.linkage.mechanics import alpha_range
    from linkcad.linkage.model import read_linkage
    from linkcad.optimize.objective import evaluate

    def fake_bend(lk, hw, steps):
        assert lk.alpha_range[0] > 0  # the hardware's range, not ideal joints
        return None, {"units": int(lk.n_units), "layers": True, "straight_ratio": 0.5,
                      "deformed_ratio": 0.25, "max_deviation_mm": 1.0, "seconds": 0.0,
                      "stop": "x", "deformed_over_straight": 0.5}

    class R:
        stop = "x"

    monkeypatch.setattr(bench_deform, "_bend", lambda lk, hw, steps: (R, fake_bend(lk, hw, steps)[1]))
    assert cli.main(["bench", "deform", "--optimize", "2s", "--shapes", "cube",
                     "-o", str(tmp_path)]) == 0
    out = json.loads((tmp_path / "deform_optimized.json").read_text())
    (row,) = out["rows"]
    assert out["hardware"] == "m3" and out["min_dihedral_deg"] == 30.0
    lk = read_linkage(tmp_path / "deform_optimized" / "cube" / "linkage.json")
    ratio = lk.extra["contraction_ratio"]
    lk.alpha_range = np.array(alpha_range(lk, HW))
    evaluate(lk, joints=JointModel.of(lk, HW))  # (on the layers it records)
    assert lk.extra["contraction_ratio"] == pytest.approx(ratio, rel=1e-9)
    assert row["repositioned_ratio"] == pytest.approx(ratio, rel=1e-12)
    assert row["deformed_over_repositioned"] == pytest.approx(0.25 / ratio)
    a_star = lk.extra["collision"]["alpha"]
    if lk.extra["collision"]["kind"] == "bars":
        assert a_star == earliest_collision(lk)[0]
    kind = lk.extra["collision"]["kind"]
    assert row["repositioned_ends"] == (f"{kind} {a_star:.4f}" if a_star is not None
                                        else f"range {lk.alpha_range[0]:.4f}")
    assert 0 <= row["joint_limit_alpha"] <= lk.alpha_range[0]


def test_bend_limits_measure_from_the_rest_arm_with_its_crank():
    """A cranked arm's rest shape (pad, ramp, body) is not a bend: its deviation and
    added curvature are zero, so the bend limits do not stop a cranked design at its
    first step (they did: 4.3 mm 'off its straight arm' at alpha 0.9945 on the cube).
    A particle moved 0.5 mm off the rest shape reads 0.5 mm, cranked or straight."""
    lk = builtin_linkage("cube")
    off, _ = rods.layer_offsets(lk, HW)
    ch = rods.make_chains(lk, HW, segments=12, bar_offset=off)
    b, k = ch.arm[:, 2], np.arange(len(ch.arm)) % 2
    cranked = [c for c in range(len(b)) if off.cranks.get(int(b[c]), (-1,))[0] == k[c]]
    assert cranked
    assert np.allclose(energies.deviation(ch, ch.X0), 0, atol=1e-9)
    assert np.allclose(energies.curvature(ch, ch.X0), 0, atol=1e-9)
    for c in (cranked[0], next(c for c in range(len(b)) if c not in cranked)):
        X = ch.X0.copy()
        seg = X[c, 7] - X[c, 6]
        side = np.cross(seg, ch.normal[c])
        X[c, 6] += 0.5 * side / np.linalg.norm(side)  # in the plane, across the arm
        assert energies.deviation(ch, X)[c] == pytest.approx(0.5, abs=1e-6)
        assert energies.curvature(ch, X)[c] > 0
