"""Joint CCD: where two joints (the bend's fixed particles) first overlap, checked
against an independent dense search over the rods' own particles; the layers
the optimiser scores and the kit reuses."""

import copy

import numpy as np
import pytest
from conftest import builtin_linkage, move_sequence

from linkcad.collision import hardware_axes
from linkcad.collision import joint_ccd as jc
from linkcad.collision import joint_kernels as jk
from linkcad.collision import thick_parts
from linkcad.deform import model as rods
from linkcad.errors import LinkcadError
from linkcad.linkage import hubs
from linkcad.linkage import layers as joints
from linkcad.linkage import nodes
from linkcad.linkage.motion import bar_motion
from linkcad.optimize import problem as samples
from linkcad.presets import load_hardware

HW = load_hardware("m3")


def _g(c, phi):
    return c[0] + c[1] * np.cos(phi) + c[2] * np.sin(phi) + c[3] * np.cos(2 * phi) + \
        c[4] * np.sin(2 * phi)


def test_first_negative_matches_dense_sampling():
    rng = np.random.default_rng(0)
    phi = np.linspace(0.1, 1.5, 200001)
    found = 0
    for _ in range(300):
        c = rng.normal(size=5)
        c[0] += rng.uniform(0.5, 3.0)  # mostly positive, some brief dips
        got = jk.first_negative(c, 0.1, 1.5, 1e-11)
        neg = np.flatnonzero(_g(c, phi) < 0)
        if len(neg) == 0:  # a root the grid misses is narrower than its step
            assert not np.isfinite(got) or _g(c, got) <= 1e-9
            continue
        found += 1
        assert got <= phi[neg[0]] + 1e-12
        assert got >= phi[neg[0]] - np.ptp(phi[:2]) - 1e-12
        assert _g(c, got) <= 1e-9
    assert found > 50


def test_first_negative_finds_a_brief_dip():
    # g = 1 + tiny - cos(phi - 1): negative only within ~1e-4 rad of phi = 1
    eps = 1e-9
    c = np.array([1 + eps, -np.cos(1.0), -np.sin(1.0), 0.0, 0.0])
    c[0] -= 2 * eps
    got = jk.first_negative(c, 0.0, 1.5, 1e-12)
    assert abs(got - (1.0 - np.sqrt(2 * eps))) < 1e-6
    assert not np.isfinite(jk.first_negative(np.array([1 + 1e-6, *c[1:]]), 0.0, 1.5, 1e-12))


@pytest.mark.parametrize("points", [3, 4])
def test_first_contact_of_moving_segments_matches_dense_sampling(points):
    """first_touch (particle 0 and segment 1-2) and first_cross (segments 0-1, 2-3)."""
    rng = np.random.default_rng(points)
    phi = np.linspace(0.2, 1.4, 50001)
    c, s_ = np.cos(phi)[:, None], np.sin(phi)[:, None]
    found = 0
    for _ in range(200):
        O, A, B = rng.normal(0, 1, (3, points, 3)) * np.array([1.0, 4.0, 4.0])[:, None, None]
        X = O[:, None] + c * A[:, None] + s_ * B[:, None]  # (points, phi, 3)
        reach = rng.uniform(0.3, 3.0)
        if points == 3:
            d = _seg_dist(X[0], X[1], X[2])
            got = jk.first_touch(O, A, B, 0, 1, 2, reach, 0.2, 1.4, 1e-11)
        else:
            d = _seg_seg_dist(X[0], X[1], X[2], X[3])
            got = jk.first_cross(O, A, B, 0, 1, 2, 3, reach, 0.2, 1.4, 1e-11)
        neg = np.flatnonzero(d < reach)
        if len(neg) == 0:  # a contact the grid misses is briefer than its step
            assert not np.isfinite(got) or d.min() < reach + 1e-3
            continue
        found += 1
        assert phi[neg[0]] - np.ptp(phi[:2]) - 1e-9 <= got <= phi[neg[0]] + 1e-9
    assert found > 30


def _rod_fixed(lk, model):
    """The rods' fixed particles: (ids into the flat chain array, their chains)."""
    off = model.bar_z(lk)[:, None] * lk.plane_normal[lk.bar_unit]
    ch = rods.make_chains(lk, HW, segments=4, bar_offset=off)
    P = ch.X0.shape[1]
    C = ch.X0.shape[0]
    ids = np.concatenate([np.arange(C) * P, np.arange(C) * P + P - 1])
    return ch, ids


def _seg_dist(p, a, b):
    d = b - a
    u = np.clip(np.sum((p - a) * d, axis=-1) / np.sum(d * d, axis=-1), 0, 1)
    return np.linalg.norm(p - a - u[..., None] * d, axis=-1)


def _seg_seg_dist(p1, q1, p2, q2):
    """Exact segment-segment distance, vectorised: the closest pair is at an end of
    one segment, or interior to both (then the lines' closest points)."""
    cands = [_seg_dist(p1, p2, q2), _seg_dist(q1, p2, q2), _seg_dist(p2, p1, q1),
             _seg_dist(q2, p1, q1)]
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, b = (np.sum(x * y, axis=-1) for x, y in ((d1, d1), (d2, d2), (d1, d2)))
    c, f = np.sum(d1 * r, axis=-1), np.sum(d2 * r, axis=-1)
    den = a * e - b * b
    ok = den > 1e-12 * a * e  # not parallel
    safe = np.where(ok, den, 1.0)
    u, t = np.where(ok, (b * f - c * e) / safe, -1.0), np.where(ok, (a * f - b * c) / safe, -1.0)
    inside = ok & (u > 0) & (u < 1) & (t > 0) & (t < 1)
    u, t = np.clip(u, 0, 1), np.clip(t, 0, 1)
    x = p1 + u[..., None] * d1 - p2 - t[..., None] * d2
    cands.append(np.where(inside, np.linalg.norm(x, axis=-1), np.inf))
    return np.min(cands, axis=0)


def _brute_first_overlap(lk, model, n=3000):
    """Largest alpha on a dense theta grid where two counted fixed particles overlap
    or (with ``model.bar_radius``) a fixed particle comes within reach of a counted
    chain's centreline, or two counted centrelines within two bar radii; from the
    rods' own chains and exclusions."""
    ch, ids = _rod_fixed(lk, model)
    P, C = ch.X0.shape[1], ch.X0.shape[0]
    i, j = np.triu_indices(len(ids), 1)
    keep = ~rods.never_count(ch, ids[i] // P, ids[j] // P)
    i, j = ids[i[keep]], ids[j[keep]]
    reach = 2 * model.radius
    pi, pc = np.meshgrid(np.arange(len(ids)), np.arange(C), indexing="ij")
    pi, pc = pi.ravel(), pc.ravel()
    keep = ~rods.never_count(ch, ids[pi] // P, pc)
    pi, pc = ids[pi[keep]], pc[keep]
    ca, cb = np.triu_indices(C, 1)
    keep = ~rods.never_count(ch, ca, cb)
    ca, cb = ca[keep], cb[keep]
    lo, hi = lk.alpha_range
    for a in np.cos(np.linspace(np.arccos(hi), np.arccos(lo), n)):
        Xa = rods.posed(ch, ch.X0, bar_motion(lk, ch.alpha_max, a))
        X = Xa.reshape(-1, 3)
        if np.any(np.linalg.norm(X[i] - X[j], axis=1) < reach):
            return a
        if model.bar_radius and np.any(_seg_dist(X[pi], Xa[pc, 0], Xa[pc, -1])
                                       < model.radius + model.bar_radius):
            return a
        if model.bar_radius and model.bar_pairs and np.any(_seg_seg_dist(Xa[ca, 0], Xa[ca, -1], Xa[cb, 0],
                                                     Xa[cb, -1]) < 2 * model.bar_radius):
            return a
    return None


@pytest.fixture(scope="module")
def cube():
    lk = builtin_linkage("cube")
    return lk, thick_parts.JointModel.of(lk, HW, kit=False)


@pytest.fixture(scope="module", params=["joints", "joints and bars", "thick bars"])
def cube_models(request, cube):
    """M3 joints without and with the bars; tiny joints on thick bars, bar pairs off
    (a joint meets a bar first)."""
    from dataclasses import replace

    lk, model = cube
    return lk, request.param, {"joints": replace(model, bar_radius=0.0), "joints and bars": model,
                               "thick bars": replace(model, radius=0.01, bar_radius=6.0,
                                                     bar_pairs=False)}[
        request.param]


def test_thick_bars_meet_on_their_layers():
    """The repositioned-like case: bars layered far off their planes cross."""
    from dataclasses import replace

    lk = builtin_linkage("cube")
    model = replace(thick_parts.JointModel.of(lk, HW, kit=False), radius=1e-3, bar_radius=4.0)
    a, bars, kind = jc.earliest_joint_contact(lk, model)
    assert kind == "bar-bar" and a is not None
    step = np.sin(np.arccos(a)) * (np.arccos(lk.alpha_range[0]) - np.arccos(lk.alpha_range[1])) / 2999
    assert _brute_first_overlap(lk, model) == pytest.approx(a, abs=1.5 * step)
    X = thick_parts.positions(lk, model.bar_z(lk), a - 1e-7).reshape(-1, 3, 3)
    d = min(_seg_seg_dist(X[bars[0], k], X[bars[0], 2], X[bars[1], m], X[bars[1], 2])
            for k in (0, 1) for m in (0, 1))
    assert d < 2 * model.bar_radius


def test_particles_are_the_rods_fixed_particles(cube):
    lk, model = cube
    ch, _ = _rod_fixed(lk, model)
    for a in (lk.alpha_range[1], 0.7, lk.alpha_range[0]):
        Xa = rods.posed(ch, ch.X0, bar_motion(lk, ch.alpha_max, a))
        X = thick_parts.positions(lk, model.bar_z(lk), a).reshape(-1, 3, 3)
        assert np.abs(Xa[:, 0].reshape(-1, 2, 3) - X[:, :2]).max() < 1e-9 * lk.size
        assert np.abs(Xa[0::2, -1] - X[:, 2]).max() < 1e-9 * lk.size


def test_earliest_joint_contact_matches_brute_force(cube_models):
    lk, case, model = cube_models
    a, bars, kind = jc.earliest_joint_contact(lk, model)
    assert a is not None and lk.alpha_range[0] < a < lk.alpha_range[1]
    assert kind == {"joints": "joints", "thick bars": "joint-bar"}.get(case, kind)
    # the grid's step in alpha near a bounds the difference
    step = np.sin(np.arccos(a)) * (np.arccos(lk.alpha_range[0]) - np.arccos(lk.alpha_range[1])) / 2999
    assert _brute_first_overlap(lk, model) == pytest.approx(a, abs=1.5 * step)
    # just below it the named parts overlap; above it nothing does
    X = thick_parts.positions(lk, model.bar_z(lk), a - 1e-7).reshape(-1, 3, 3)
    if kind == "joints":
        d = np.linalg.norm(X[bars[0]][:, None] - X[bars[1]][None], axis=-1)
        assert d.min() < 2 * model.radius
    else:
        arms = X[bars[1]]
        d = [_seg_dist(X[bars[0]], arms[k], arms[2]) for k in (0, 1)]
        assert np.min(d) < model.radius + model.bar_radius
    assert jc.earliest_joint_contact(lk, model, floor=a + 1e-6) == (None, None, None)


def test_a_shifted_layer_moves_the_contact(cube):
    """The offsets count: with every bar on its unit plane the contact changes."""
    lk, model = cube
    planes = thick_parts.JointModel(model.radius)
    a0 = jc.earliest_joint_contact(lk, model)[0]
    a1 = jc.earliest_joint_contact(lk, planes)[0]
    assert a0 != a1
    b = _brute_first_overlap(lk, planes)
    if a1 is None:
        assert b is None
    else:
        assert b == pytest.approx(a1, abs=2e-3)


def test_hub_gaps_match_the_kits_hub_azimuths():
    lk = builtin_linkage("torus")
    g = nodes.hub_gaps(lk, nodes.node_units(lk))
    hubs = nodes.hub_azimuths(lk, np.ones(lk.n_tracks))
    assert hubs
    for (t, _), (_, phis) in hubs.items():
        ang = np.sort(np.mod(phis, 2 * np.pi))
        ref = np.sort(np.diff(np.r_[ang, ang[0] + 2 * np.pi]))
        row = np.sort(g[lk.track_node[t]])
        assert np.allclose(row[:len(ref)], ref, atol=1e-9) and np.all(np.isinf(row[len(ref):]))


def test_hub_offset_table_is_the_smallest_clearing_offset():
    T = hubs.hub_offset_table(HW)
    pitch = HW.bar_thickness + HW.axial_gap
    lo = joints.min_offset(HW, pitch)

    def clears(g, d):
        return min(joints.hub_clearance([0.0, g], [d, d], HW),
                   joints.hub_clearance([0.0, g], [d + pitch, d + pitch], HW)) >= HW.clearance - 1e-9

    finite = np.flatnonzero(np.isfinite(T))
    assert finite[0] > 10 and T[-1] == pytest.approx(lo, abs=0.05)
    for k in finite[:: max(1, len(finite) // 8)]:
        g = np.radians(k)
        assert clears(g, T[k])
        if T[k] > lo + 0.05:
            assert not clears(g, T[k] - 0.1)
    assert not any(clears(np.radians(finite[0] - 1), d) for d in np.arange(lo, 80, 0.5))


def test_recorded_layers_are_kept_where_they_clear(cube):
    lk, model = cube
    rec = model.record(lk)
    raised = dict(rec, D=[d + 1.0 for d in rec["D"]])  # more than needed: still clears
    lk2 = copy.deepcopy(builtin_linkage("cube"))  # (the designs are cached: do not touch)
    lk2.extra["layers"] = raised
    st, chi = joints.first_stacking(lk2, HW)
    node = lk2.track_node >= 0
    assert np.allclose(st.D[node], np.asarray(raised["D"])[node])
    off, _ = rods.layer_offsets(lk2, HW)
    assert np.allclose(off.z, st.z_rows)
    lk2.extra["layers"] = {"chirality": [1] * 3, "D": [1.0] * 3}
    with pytest.raises(LinkcadError, match="layers"):
        joints.first_stacking(lk2, HW)


def test_optimiser_with_hardware_scores_the_joints():
    from linkcad.graph.shapes import builtin_shape
    from linkcad.linkage.design import design_linkage
    from linkcad.optimize import anneal
    from linkcad.optimize import runner as chains

    mesh, graph = builtin_shape("cube")
    lk, graph = design_linkage(mesh, graph, HW)
    p = samples.Problem(mesh, graph, lk, HW)
    assert p.joints is not None and p.joints.table is not None
    off = samples.Problem(mesh, graph, lk, HW, samples.Limits(joint_contacts=False))
    s0, s1 = anneal.initial_sample(p, "volume"), anneal.initial_sample(off, "volume")
    a_bars = s1.alpha
    a_j, _, _ = jc.earliest_joint_contact(s0.linkage, p.joints, floor=a_bars)
    assert s0.alpha == (a_j if a_j is not None and (a_bars is None or a_j > a_bars) else a_bars)
    st = chains.run(p, chains.new_run(p, anneal.Schedule(samples=300), 0, 1), None, segment=300)
    best = chains.best_chain(st)["best"]
    link = anneal.final_linkage(p, best)
    col = link.extra["collision"]
    # the kit's layers of the result are the ones it was scored on
    st_kit, _ = joints.first_stacking(link, HW)
    node = link.track_node >= 0
    assert np.allclose(st_kit.D[node], p.joints.offsets(link)[node])
    assert np.allclose(link.extra["layers"]["D"], st_kit.D)
    # (the written range is sampled finer than the samples': the last digits differ)
    assert (col["alpha"] is None) == (best["alpha"] is None)
    assert col["alpha"] is None or col["alpha"] == pytest.approx(best["alpha"], abs=1e-6)
    # an independent search finds no joints overlapping above that alpha
    model = thick_parts.JointModel.of(link, HW, kit=False)
    a_brute = _brute_first_overlap(link, model, n=1500)
    assert a_brute is None or a_brute <= col["alpha"] + 1e-3


def test_overlap_depth_sums_the_overlaps_at_a_pose():
    """The sphere's design overlaps mid-track stacks at alpha_max (layers +-16 mm)."""
    lk = builtin_linkage("sphere")
    model = thick_parts.JointModel.following(lk, HW, kit=False)
    a = float(lk.alpha_range[1])
    assert jc.earliest_joint_contact(lk, model)[0] == a
    ch, _ = _rod_fixed(lk, model)
    P, C = ch.X0.shape[1], ch.X0.shape[0]
    Xa = rods.posed(ch, ch.X0, bar_motion(lk, ch.alpha_max, a))
    # each fixed particle once, with the chains it ends (a hinge ends two)
    pos = np.concatenate([Xa[:, 0], Xa[0::2, -1]])
    chains = [[c] for c in range(C)] + [[c, c + 1] for c in range(0, C, 2)]

    def counts(ca, cb):
        return any(not rods.never_count(ch, np.array([x]), np.array([y]))[0]
                   for x in ca for y in cb)

    want = 0.0
    for k in range(len(pos)):
        for m in range(k + 1, len(pos)):
            d = np.linalg.norm(pos[k] - pos[m])
            if d < 2 * model.radius and counts(chains[k], chains[m]):
                want += 2 * model.radius - d
        d = _seg_dist(pos[k][None], Xa[:, 0], Xa[:, -1])
        for c in np.flatnonzero(d < model.radius + model.bar_radius):
            if counts(chains[k], [c]):
                want += model.radius + model.bar_radius - d[c]
    ca, cb = np.triu_indices(C, 1)
    keep = ~rods.never_count(ch, ca, cb)
    d = _seg_seg_dist(Xa[ca[keep], 0], Xa[ca[keep], -1], Xa[cb[keep], 0], Xa[cb[keep], -1])
    want += np.sum(np.clip(2 * model.bar_radius - d, 0, None))
    assert want > 0
    assert jc.overlap_depth(lk, model, a) == pytest.approx(want, rel=1e-9)


def test_stuck_start_is_scored_by_its_overlap():
    from linkcad.graph.shapes import builtin_shape
    from linkcad.linkage.design import design_linkage
    from linkcad.optimize import anneal

    mesh, graph = builtin_shape("sphere")
    lk, graph = design_linkage(mesh, graph, HW)
    p = samples.Problem(mesh, graph, lk, HW, samples.Limits(surface_distance=1.0))
    s = anneal.initial_sample(p, "ratio")
    a_hi = s.linkage.alpha_range[1]
    assert s.alpha == a_hi and s.ratio == pytest.approx(1.0)
    depth = jc.overlap_depth(s.linkage, p.joints, a_hi)
    assert s.energy == pytest.approx(1.0 + depth / (2 * p.joints.radius), rel=1e-12)


def test_overlap_at_start_is_a_lower_bound_that_decides_as_the_whole_sum():
    """A stuck sample is rejected on the overlap of the pairs its search found at
    alpha_max when that alone passes the limit: a lower bound of the whole sum (the
    sum over every pair of boxes equals the sweep's), so every decision is the same."""
    from linkcad.graph.shapes import builtin_shape
    from linkcad.linkage.design import design_linkage
    from linkcad.optimize import anneal

    mesh, graph = builtin_shape("sphere")
    lk, graph = design_linkage(mesh, graph, HW)
    p = samples.Problem(mesh, graph, lk, HW, samples.Limits(surface_distance=1.0))
    s = anneal.initial_sample(p, "ratio")
    a_hi, d = s.linkage.alpha_range[1], 2 * p.joints.radius
    st = s.contact.rows
    whole = jc.overlap_depth(s.linkage, p.joints, a_hi, st=st)
    low = samples.overlap_at_start(p, s.contact)
    assert 0 < low * d <= whole * (1 + 1e-12)
    i, j = np.triu_indices(st[8] + len(st[5]), 1)
    every = jk.pairs_depth(*st[:9], p.joints.radius, p.joints.bar_pairs, True,
                           np.stack([i, j], axis=1), s.contact.p0)
    assert every == pytest.approx(whole, rel=1e-12)

    def chain(bound):
        sch = anneal.Schedule(samples=400, objective="ratio")
        calls = []

        def counted(problem, contact):
            calls.append(bound(problem, contact))
            return calls[-1]
        samples.overlap_at_start, keep = counted, samples.overlap_at_start
        try:
            out = anneal.run_chain(p, anneal.new_chain(p, sch, 3), sch, sch.samples)
        finally:
            samples.overlap_at_start = keep
        return out, sum(c > p.stuck_limit for c in calls)

    got, cut = chain(samples.overlap_at_start)
    want, none = chain(lambda problem, contact: 0.0)  # always the whole sum
    assert cut > 10 and none == 0 and got["stats"]["joints"] == want["stats"]["joints"]
    assert got["best"] == want["best"] and got["current"] == want["current"]


def test_design_with_hardware_reports_thick_contacts(tmp_path, capsys):
    """``linkcad design sphere`` (M3): its layered mid-track stacks meet expanded,
    and the summary says so, with what to do."""
    import json

    from linkcad.cli import main as cli

    assert cli.main(["design", "sphere", "-o", str(tmp_path / "s"), "--no-report"]) == 0
    out = capsys.readouterr().out
    col = json.loads((tmp_path / "s" / "linkage.json").read_text())["collision"]
    assert col["kind"] in ("joints", "joint-bar", "bar-bar")
    assert "overlap already expanded" in out and "linkcad optimize" in out
    assert cli.main(["design", "sphere", "--hardware", "none", "-o", str(tmp_path / "n"),
                     "--no-report"]) == 0
    col = json.loads((tmp_path / "n" / "linkage.json").read_text())["collision"]
    assert col["kind"] in ("bars", None)


def test_no_sample_overlaps_deeper_than_the_start():
    """From a free start, a sample whose parts overlap expanded is rejected (the
    volume objective would otherwise take a shrunken, unfoldable linkage)."""
    from dataclasses import replace

    from linkcad.graph.shapes import builtin_shape
    from linkcad.linkage.design import design_linkage
    from linkcad.optimize import anneal

    mesh, graph = builtin_shape("cube")
    lk, graph = design_linkage(mesh, graph, HW)
    p = samples.Problem(mesh, graph, lk, HW)
    assert p.stuck_limit == 0.0
    s = anneal.initial_sample(p, "volume")
    p.joints = replace(p.joints, radius=40.0)  # every joint now overlaps its neighbours
    assert anneal.evaluate(p, s.P, s.L, s.n, "volume") == (None, "joints")
    p.stuck_limit = np.inf
    assert anneal.evaluate(p, s.P, s.L, s.n, "volume")[0] is not None


@pytest.mark.parametrize("name, size", [("cube", 200.0), ("torus", 500.0)])
def test_kit_model_contact_is_where_the_kits_claim_ends(name, size):
    """With the kit's sizes the thick-part CCD is the kit's capsule model: its first
    contact is the claimed range's end, found independently by the kit's envelope
    (capsule distances on a dense grid, then bisection)."""
    from linkcad.kit.build import model_floor
    from linkcad.kit.envelope import envelope_range
    from linkcad.kit.parts import build_model
    from linkcad.linkage.layers import stacking
    from linkcad.linkage.mechanics import alpha_range

    lk = builtin_linkage(name).scaled(size / 200.0)
    lk.alpha_range = np.array(alpha_range(lk, HW))
    model = thick_parts.JointModel.of(lk, HW)
    a = jc.earliest_joint_contact(lk, model, floor=model_floor(lk))[0]
    st = stacking(lk, HW, chirality=model.chirality)
    claim, _ = envelope_range(build_model(lk, st, HW), lk, HW, model_floor(lk))
    assert a is not None and claim is not None
    assert a == pytest.approx(claim[0], abs=1e-6)


@pytest.mark.slow
def test_kit_model_contact_matches_dense_sampling():
    """The first contact of the kit-size model (joints, arms and hardware axes) against
    a dense search of all its counted pairs with exact segment distances."""
    from linkcad.collision.distance import segment_distance

    lk = builtin_linkage("cube")
    model = thick_parts.JointModel.of(lk, HW)
    a = jc.earliest_joint_contact(lk, model)[0]
    O, A, B, edge, joint, seg, seg_r, n_arms, K = thick_parts.rows(lk, model)[:9]
    # every piece as a segment (a joint: a degenerate one) with its radius
    P = np.vstack([np.column_stack([np.arange(K), np.arange(K)]), seg])
    rad = np.concatenate([np.full(K, model.radius), seg_r])
    i, j = np.triu_indices(len(P), 1)
    arm = np.r_[np.zeros(K, bool), np.arange(len(seg)) < n_arms]
    # the kit envelope's exemptions, written out: two arms of one edge or sharing a joint;
    # an arm and a joint it is attached to; two parts of one joint or of one track's ends
    ends = joint[P]  # (pieces, 2): an arm's endpoint and hinge joints, else the joint twice
    share = (ends[i][:, :, None] == ends[j][:, None, :]).any(axis=(1, 2))
    ji, jj = ends[i, 0], ends[j, 0]
    track = (ji >= 0) & (jj >= 0) & (ji // 2 == jj // 2)
    both = arm[i] & arm[j]
    keep = np.where(both, ~share & (edge[P[i, 0]] != edge[P[j, 0]]),
                    np.where(arm[i] | arm[j], ~share, ~share & ~track))
    keep &= ~both | model.bar_pairs
    i, j = i[keep], j[keep]
    lo, hi = lk.alpha_range
    grid = np.cos(np.linspace(np.arccos(hi), np.arccos(lo), 3000))

    def at(al):
        return lk.center + O + al * A + np.sqrt(1 - al * al) * B

    # 3000 samples; at every 10th, the pairs within what a point moves in 10 steps
    # (twice, for the arcs) of contact: only those can touch at the next 10
    move = 2 * max(np.linalg.norm(at(x) - at(y), axis=1).max() for x, y in zip(grid, grid[10:]))
    found, r = None, rad[i] + rad[j]
    for k in range(0, len(grid), 10):
        X = at(grid[k])
        near = segment_distance(X[P[i, 0]], X[P[i, 1]], X[P[j, 0]], X[P[j, 1]]) < r + move
        si, sj = i[near], j[near]
        for al in grid[k:k + 10]:
            X = at(al)
            if np.any(segment_distance(X[P[si, 0]], X[P[si, 1]], X[P[sj, 0]], X[P[sj, 1]])
                      < r[near]):
                found = al
                break
        if found is not None:
            break
    step = np.sin(np.arccos(a)) * (np.arccos(lo) - np.arccos(hi)) / 2999
    assert found == pytest.approx(a, abs=1.5 * step)


def test_design_predicts_the_kits_solids_ratio(cube_build):
    """What design reports for the kit (its parts' bounding box at the claim's end) is
    what the solids give, within 10%."""
    import json

    run = cube_build[0]
    lk = json.loads((run / "linkage.json").read_text())
    kit = json.loads((run / "kit" / "parts.json").read_text())
    assert kit["alpha_range"][0] == pytest.approx(lk["collision"]["alpha"], abs=1e-6)
    assert kit["contraction_ratio"]["solids"] == pytest.approx(lk["kit_contraction_ratio"],
                                                               rel=0.10)


@pytest.mark.slow
def test_kit_model_contact_is_where_the_bunnys_kit_claim_ends():
    """On the bunny at 400 mm the two joints at a track's ends overlapped as capsules
    at alpha_max (design's model leaves them to the exact check): the claim then rested
    on exact samples only. Now the claim's end is design's first contact."""
    import linkcad
    from conftest import shared_mesh
    from linkcad.kit.build import best_stacking, model_floor

    d = linkcad.design(str(shared_mesh("bunny")), size=400, hardware="m3")
    lk = d.linkage
    _, claim, blocker = best_stacking(lk, d.hardware, model_floor(lk))
    assert claim is not None, blocker
    assert claim[0] == pytest.approx(lk.extra["collision"]["alpha"], abs=1e-6)


@pytest.mark.parametrize("name", ["sphere", "cube", "bunny"])
def test_incremental_joint_contact_equals_the_full_search(name):
    """Each sample's thick-part search reuses what its base proved for the pairs that did
    not move; on random move sequences it finds the full search's contact (sphere and
    cube at 400 mm with cranked bars, the bunny's automatic graph)."""
    import linkcad

    spec = str(__import__("conftest").shared_mesh("bunny")) if name == "bunny" else name
    d = linkcad.design(spec, size=400, hardware="m3", **({"nodes": 8} if name == "bunny" else {}))
    problem = samples.Problem(d.mesh, d.graph, d.linkage, HW)
    start = samples.initial_sample(problem, "ratio")
    pairs = move_sequence(problem, start, 60, seed=3)
    assert len(pairs) >= 20
    reused = relaid = 0
    for base, s in pairs:
        z = problem.joints.layer_rows(s.linkage)
        floor = s.detector.earliest()[0]
        full = jc.earliest_joint_contact(s.linkage, problem.joints, floor=floor, bar_z=z)
        inc = jc.earliest_joint_contact(s.linkage, problem.joints, floor=floor, bar_z=z,
                                        base=base.contact)
        assert (full[0] is None) == (inc[0] is None)
        if full[0] is not None:
            assert inc[0] == pytest.approx(full[0], abs=1e-9)
            assert inc[2] == full[2]
        st = thick_parts.rows(s.linkage, problem.joints, z)
        corr = base.contact.moved(st)
        twin = base.contact.moved(st, compiled=False)  # the numpy form
        assert (corr is None) == (twin is None)
        if corr is not None:
            assert np.array_equal(corr[0], twin[0]) and np.array_equal(corr[1], twin[1])
        reused += corr is not None and not corr[0].all()
        relaid += len(st[0]) != len(base.contact.rows[0])  # a bar end cranked or straightened
    assert reused >= 0.9 * len(pairs)  # the cache was used, not bypassed, across layouts too
    if name == "sphere":
        assert relaid >= 5


def test_mechanical_range_ends_where_the_kits_capsules_clear():
    """Where a unit's own joint-to-bar rule sets alpha_max, the kit's capsules (that
    design, the optimiser and the kit's claim check) must find that joint clear of the
    unit's other bar there. With the rule's bare sizes (joint radius, half the bar
    width) they met at alpha_max: half the sphere's node moves at 400 mm were
    rejected as "parts overlap expanded"."""
    import linkcad
    from linkcad.linkage.model import rebuild_linkage
    from linkcad.linkage.mechanics import unit_frames

    d = linkcad.design("sphere", size=400, hardware="m3")
    problem = samples.Problem(d.mesh, d.graph, d.linkage, HW)
    start = samples.initial_sample(problem, "ratio")
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(30):
        i = int(rng.integers(len(problem.P0)))
        P = start.P.copy()
        P[i] = problem.project((P[i] + problem.tangent_step(i, rng, 0.3 * problem.radius[i]))[None])[0]
        link = rebuild_linkage(start.linkage, P, start.n, start.L)
        rng_ = samples.sampled_alpha_range(unit_frames(link), HW)[2]
        if rng_ is None:
            continue
        link.alpha_range = rng_
        z = problem.joints.layer_rows(link)
        a, bars, kind = jc.earliest_joint_contact(link, problem.joints, bar_z=z)
        checked += 1
        if a is not None and a >= link.alpha_range[1] and kind == "joint-bar":
            assert link.bar_unit[bars[0]] != link.bar_unit[bars[1]], (i, bars)
    assert checked >= 20


def test_design_model_holds_every_bolt_stack_of_the_kit():
    """One bolt passes through all the bars of a joint off the graph nodes (the two
    coplanar units of an edge at its mid track, on layers either side of their plane):
    design's model holds each of the kit's stack capsules, end to end. It had one
    short segment per unit, so an optimised bob kit's claim ended at alpha 0.731
    (0.513 of the volume) where design's model said 0.416."""
    from linkcad.kit.envelope import kit_capsules
    from linkcad.kit.parts import build_model

    lk = copy.deepcopy(builtin_linkage("cube"))  # (the cached one is shared)
    lk.extra["cranks"] = False  # straight bars: stacks that span two layers far apart
    st, chi = joints.first_stacking(lk, HW)
    model = thick_parts.JointModel.on(st, chi, HW)
    O, A, B, edge, joint, seg, seg_r, n_arms, K = thick_parts.rows(lk, model, st.z_rows)[:9]
    a = lk.alpha_range[1]
    X = lk.center + O + a * A + np.sqrt(1 - a * a) * B
    caps = kit_capsules(build_model(lk, st, HW), lk, HW)
    checked = 0
    for k, (e0, e1) in enumerate(caps.ends):
        if e0[0] != "endpoint" or lk.track_node[e0[1]] >= 0:
            continue  # a stack at a mid track
        jid = 2 * e0[1] + (e0[2] > 0)
        mine = np.flatnonzero(joint[seg[n_arms:, 0]] == jid) + n_arms
        assert len(mine)
        base = lk.endpoints(a)[e0[1], (e0[2] + 1) // 2]
        for t in np.linspace(0, 1, 21):  # along it: the bolt between the bars too
            p = (base + (1 - t) * e0[3] + t * e1[3])[None]
            d = min(float(seg_distance(p, p, X[seg[q, 0]][None], X[seg[q, 1]][None])[0]
                          - (seg_r[q] - caps.radius[k])) for q in mine)
            assert d <= 1e-6, (k, d)
        checked += 1
    assert checked >= 12


def seg_distance(p0, p1, q0, q1):
    from linkcad.collision.distance import segment_distance

    return segment_distance(p0, p1, q0, q1)


def test_sweep_of_a_few_changed_boxes_solves_every_pair_they_are_in():
    """With few boxes changed the sweep enumerates only their pairs (forward and back
    along the sorted axis). Oracle: every pair of boxes meeting in all three axes with
    a changed box, found by numpy and solved one by one, on the 400 mm sphere with M3
    over three of its intervals, for masks of 1-8% of the boxes scattered, and of the
    boxes near one (as a sample moves them: the sweep then sorts only the boxes that
    meet the changed ones' union box)."""
    import linkcad

    d = linkcad.design("sphere", size=400, hardware="m3")
    model = thick_parts.JointModel.following(d.linkage, HW)
    O, A, B, edge, joint, seg, seg_r, n_arms, K = thick_parts.rows(d.linkage, model)[:9]
    p_hi, p_lo = (np.arccos(a) for a in d.linkage.alpha_range)
    rng = np.random.default_rng(5)
    kit, coef = model.stack is not None, np.empty(5)
    found = subsets = 0
    for u in np.linspace(p_lo, p_hi, 4)[1:]:
        w = u + 0.08
        lo, hi = jk.joint_boxes(O, A, B, K, seg, seg_r, u, w, model.radius)
        N = len(lo)
        meet = np.all((lo[:, None] <= hi[None]) & (lo[None] <= hi[:, None]), axis=-1)
        centre = 0.5 * (lo + hi)
        for frac in (0.01, 0.03, 0.08, 5.0, 15.0):
            if frac < 1:
                ch = rng.random(N) < frac
            else:  # within frac mm of a box
                ch = np.linalg.norm(centre - centre[rng.integers(N)], axis=1) < frac
                near = jk.near_changed(lo, hi, ch)
                assert set(np.flatnonzero(meet[ch].any(0))) <= set(near.tolist())
                assert np.all(np.diff(near) > 0)
                subsets += len(near) < N / 2
            got = jk.sweep(O, A, B, lo, hi, edge, joint, seg, seg_r, n_arms, model.radius,
                            model.bar_pairs, u, w, jc.PHI_TOL, False, kit, ch, np.empty((0, 3)))[:3]
            hits = np.empty((4096, 3))
            nh = jk.sweep(O, A, B, lo, hi, edge, joint, seg, seg_r, n_arms, model.radius,
                          model.bar_pairs, u, w, jc.PHI_TOL, False, kit, ch, hits)[3]
            i, j = np.nonzero(np.triu(meet & (ch[:, None] | ch[None]), 1))
            want, pairs = (np.inf, -1, -1), set()
            for a, b in zip(i, j):
                phi = jk.pair_contact(O, A, B, edge, joint, seg, seg_r, n_arms, K, N, model.radius,
                               model.bar_pairs, a, b, u, w, jc.PHI_TOL, False, kit, 0.0, 0.0,
                               coef, jk.new_work())
                if (phi, a * N + b) < (want[0], want[1] * N + want[2]):
                    want = (phi, a, b)
                if np.isfinite(phi):
                    pairs.add((a, b))
            assert 0 <= nh < len(hits)  # every contact recorded: each pair's, once
            assert sorted(map(tuple, hits[:nh, 1:].astype(int).tolist())) == sorted(pairs)
            if not np.isfinite(want[0]):
                assert not np.isfinite(got[0])
                continue
            # the bisection's end depends on the interval it is given (to PHI_TOL)
            assert got[0] == pytest.approx(want[0], abs=4 * jc.PHI_TOL) and got[1:] == want[1:]
            found += np.isfinite(want[0])
    assert found >= 3  # contacts were there to find
    assert subsets >= 3  # and clusters whose union box leaves most boxes out


def test_compiled_part_boxes_equal_the_numpy_reference():
    """joint_boxes (numba) holds to swept_part_boxes (numpy) on the 400 mm sphere's
    parts with M3, over short and long intervals and a single pose."""
    import linkcad

    d = linkcad.design("sphere", size=400, hardware="m3")
    model = thick_parts.JointModel.following(d.linkage, HW)
    O, A, B, edge, joint, seg, seg_r, n_arms, K = thick_parts.rows(d.linkage, model)[:9]
    for u, w in ((0.2, 0.3), (0.1, 1.4), (0.7, 0.7), (0.0, np.pi / 2)):
        want = jc.swept_part_boxes(O, A, B, K, seg, seg_r, u, w, model.radius)
        got = jk.joint_boxes(O, A, B, K, seg, seg_r, u, w, model.radius)
        for g, x in zip(got, want):
            np.testing.assert_allclose(g, x, rtol=0, atol=1e-9)
    # the parts' box at a pose (the kit's ratio), compiled and numpy
    st = thick_parts.rows(d.linkage, model)
    alphas = [0.3, 0.65, float(d.linkage.alpha_range[1]), 1.0]
    got = thick_parts.parts_boxes(d.linkage, model, alphas, st)
    want = thick_parts.parts_boxes(d.linkage, model, alphas, st, compiled=False)
    for (g0, g1), (w0, w1) in zip(got, want):
        np.testing.assert_allclose(g0, w0, rtol=0, atol=1e-9)
        np.testing.assert_allclose(g1, w1, rtol=0, atol=1e-9)
    assert not np.allclose(got[0][1] - got[0][0], got[2][1] - got[2][0])  # it folds
    # the hardware axes' rows, compiled and numpy (bolt stacks, hubs, hinges)
    z = model.layer_rows(d.linkage)
    got, want = hardware_axes.axes(d.linkage, z, *model.stack), \
        hardware_axes.axes(d.linkage, z, *model.stack, compiled=False)
    assert all(np.array_equal(g, w) for g, w in zip(got, want))
    g = hardware_axes.axis_groups(d.linkage)
    assert g["hub"].any() and (~g["hub"] & g["end"]).any() and (~g["end"]).any()


@pytest.mark.parametrize("name", ["cube", "sphere"])
def test_a_base_proves_its_pairs_past_its_range_once_for_the_samples_that_ask(name):
    """A sample that opens further than its base (a larger alpha_max) and folds further
    (a lower floor) gets its pairs there from the base's own proofs, made once and
    kept: the same contact as the full search, unmoved and moved."""
    import linkcad

    d = linkcad.design(name, size=400, hardware="m3")
    lk = d.linkage
    model = thick_parts.JointModel.following(lk, HW)
    z = model.layer_rows(lk)
    full = jc.earliest_joint_contact(lk, model, bar_z=z)
    lo, hi = (float(a) for a in lk.alpha_range)
    assert full[0] is not None and full[0] < hi - 0.05
    narrow = copy.copy(lk)
    narrow.alpha_range = np.array([lo, hi - 0.02])
    floor = 0.5 * (full[0] + hi - 0.02)  # the base stops above the contact
    found, _, _, base = jc.earliest_joint_contact(narrow, model, floor=floor, bar_z=z,
                                                  state=True)
    assert found is None and base.end < np.arccos(full[0])
    for _ in range(2):  # the second sample finds the proofs made
        inc = jc.earliest_joint_contact(lk, model, bar_z=z, base=base)
        assert inc[0] == pytest.approx(full[0], abs=1e-9) and inc[1:] == full[1:]
        assert base.above is not None and base.above[1] is not None and len(base.below) >= 1
    made = (base.above, dict(base.below))
    jc.earliest_joint_contact(lk, model, bar_z=z, base=base)
    assert base.above is made[0] and base.below.keys() == made[1].keys()
    # a base that opens less than where the first contact is: the sample's contact
    # lies in the base's proof above its range
    closed = copy.copy(lk)
    closed.alpha_range = np.array([lo, full[0] - 0.01])
    base2 = jc.earliest_joint_contact(closed, model, bar_z=z, state=True)[3]
    inc = jc.earliest_joint_contact(lk, model, bar_z=z, base=base2)
    assert inc[0] == pytest.approx(full[0], abs=1e-9) and inc[1:] == full[1:]
    assert len(base2.above[1])
    # a sample that moved some parts: its own pairs solved, the rest from the proofs
    problem = samples.Problem(d.mesh, d.graph, lk, HW)
    start = samples.initial_sample(problem, "ratio")
    for _, s in move_sequence(problem, start, 12, seed=5)[:6]:
        zs = problem.joints.layer_rows(s.linkage)
        want = jc.earliest_joint_contact(s.linkage, problem.joints, bar_z=zs)
        got = jc.earliest_joint_contact(s.linkage, problem.joints, bar_z=zs, base=base)
        assert (got[0] is None) == (want[0] is None)
        if want[0] is not None:
            assert got[0] == pytest.approx(want[0], abs=1e-9) and got[2] == want[2]


def test_a_pair_at_its_reach_all_along_is_bounded_and_counts_as_contact():
    """A particle sliding along a long bar at 1e-12 mm more than its reach: the Lipschitz
    bound can never prove an interval wider than 2e-14 rad clear, so bisection alone would
    split 1.4 rad down to the 1e-11 tolerance (about 1e11 leaves: a 1e9 mm sphere's design
    ran an hour so). After ``MAX_SPLITS`` the first unproven phi counts as the contact: at
    or before any true one, quickly."""
    import time

    reach = 3.5
    O = np.array([[0.0, reach + 1e-12, 0.0], [-1000.0, 0, 0], [1000.0, 0, 0]])
    A = np.array([[100.0, 0, 0], [0, 0, 0], [0, 0, 0]])
    B = np.zeros((3, 3))
    t = time.perf_counter()
    phi = jk.first_touch(O, A, B, 0, 1, 2, reach, 0.1, 1.5, 1e-11)
    assert time.perf_counter() - t < 5.0
    assert 0.1 <= phi < 1.5  # said early: a kit claims less, never more
    # 0.1 mm clear is proved at once, and 0.1 mm inside is found at the start
    O[0, 1] = reach + 0.1
    assert jk.first_touch(O, A, B, 0, 1, 2, reach, 0.1, 1.5, 1e-11) == np.inf
    O[0, 1] = reach - 0.1
    assert jk.first_touch(O, A, B, 0, 1, 2, reach, 0.1, 1.5, 1e-11) == 0.1


@pytest.mark.parametrize("case", ["spread", "flat", "one", "points"])
def test_slabs_report_every_meeting_pair_once(case):
    """The full sweep's slabs (:func:`linkcad.collision.sweep_kernels.slabs`): each pair of
    boxes that meet is in one slab at the higher of their lower ends, as brute force says."""
    from linkcad.collision.sweep_kernels import slabs

    rng = np.random.default_rng(len(case))
    n = {"one": 1}.get(case, 300)
    lo = rng.uniform(0, 100, (n, 3))
    size = rng.uniform(0, 12, (n, 3)) * (case != "points")
    if case == "points":
        lo = np.round(lo / 25)  # zero-size boxes, many at one place
    if case == "flat":
        lo[:, 1] = 5.0  # one y for all (one slab)
        size[:, 1] = 0.0
    hi = lo + size
    order, sb = jk._sorted_boxes(lo, hi, np.arange(n))
    start, entries, first = slabs(sb)
    assert start[0] == 0 and start[-1] == len(entries) and np.all(np.diff(start) >= 0)
    found = []
    for s in range(len(start) - 1):
        ent = entries[start[s]:start[s + 1]]
        assert np.all(np.diff(sb[ent, 0]) >= 0)  # in sweep order
        for x, a in enumerate(ent):
            for b in ent[x + 1:]:
                meet = sb[b, 0] <= sb[a, 1] and sb[b, 2] <= sb[a, 3] and sb[a, 2] <= sb[b, 3] \
                    and sb[b, 4] <= sb[a, 5] and sb[a, 4] <= sb[b, 5]
                if meet and (first[a] if sb[a, 2] >= sb[b, 2] else first[b]) == s:
                    found.append(tuple(sorted((order[a], order[b]))))
    meets = np.all((lo[:, None] <= hi[None]) & (hi[:, None] >= lo[None]), axis=2)
    want = {(int(i), int(j)) for i, j in zip(*np.nonzero(np.triu(meets, 1)))}
    assert len(found) == len(set(found)) and set(found) == want
    assert case == "one" or len(want) > 0
