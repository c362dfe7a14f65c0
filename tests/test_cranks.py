"""Cranked bars: one definition (linkcad.linkage.cranks) serves the thick-part model that
design scores, the kit's capsules and the solids; each is checked against the next."""

import copy

import numpy as np
import pytest
from conftest import builtin_linkage

from linkcad.collision.distance import segment_distance
from linkcad.collision.joint_ccd import earliest_joint_contact
from linkcad.collision.thick_parts import JointModel, rows
from linkcad.kit.envelope import kit_capsules
from linkcad.kit.parts import build_model
from linkcad.kit.meshes import to_trimesh
from linkcad.kit.solids import part_solid
from linkcad.linkage.cranks import bar_cranks, crank_run
from linkcad.linkage.hubs import capsule_sizes
from linkcad.linkage.layers import stacking, straight_units
from linkcad.presets import load_hardware

HW = load_hardware("m3")


@pytest.fixture(scope="module")
def sphere400():
    import linkcad

    return linkcad.design("sphere", size=400, hardware="m3")


def test_crank_run_clears_the_pin_along_the_bar_and_staggers_a_units_pair():
    s = capsule_sizes(HW)
    R = s["joint"] + s["bar"] + 0.25
    pitch = HW.bar_thickness + HW.axial_gap
    for z_hub, z_body, side in [(12.45, 1.65, -1), (15.75, 4.95, 1), (12.45, -4.95, -1)]:
        a1, a2 = crank_run(z_hub, z_body, side, 80.0, HW)
        assert R <= a1 < a2 <= 80.0 - R
        # a neighbour's pin lying along the bar: from the track to its reach, at c = 0
        reach = abs(z_hub) + (pitch if side < 0 else 0.0) + s["hub"]
        ramp = np.array([[a1, z_hub, 0.0], [a2, z_body, 0.0]])
        pin = np.array([[0.0, 0.0, 0.0], [reach, 0.0, 0.0]])
        d = segment_distance(ramp[:1], ramp[1:], pin[:1], pin[1:])[0]
        assert d >= s["bar"] + s["joint"] - 1e-9, (z_hub, z_body, d)
    # the unit's side +1 bar (a pitch further out) ramps later, so the ramps stay apart
    lo, hi = crank_run(12.45, 1.65, -1, 80.0, HW), crank_run(15.75, 4.95, 1, 80.0, HW)
    beta = np.radians(60.0)
    assert hi[0] - lo[0] >= pitch * (1 / np.cos(beta) - 1) / np.tan(beta)
    # an arm too short ends the ramp a capsule short of the hinge
    a1, a2 = crank_run(12.45, 1.65, -1, 25.0, HW)
    assert a2 == pytest.approx(25.0 - R) and a1 <= a2


def test_cranked_bar_solid_is_one_watertight_solid_with_level_seats():
    import build123d as bd

    params = {"arms": [[41.0, 0.0], [-22.0, 3.0]], "holes": [True, True, True],
              "width": 6.0, "thickness": 3.0,
              "crank": {"arm": 0, "dz": -11.1, "a1": 23.9, "a2": 30.3}}
    from linkcad.kit.parts import Part

    solid = part_solid(Part("B001", "bar", params), HW)
    mesh = to_trimesh(solid)
    assert mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
    assert mesh.bounds[0][2] == pytest.approx(-11.1 - 1.5) and mesh.bounds[1][2] == pytest.approx(1.5)
    # the pad round the end hole is level on the hub layer, the body on z = 0
    for x, z in ((38.5, -11.1), (2.5, 0.0), (-19.5, 0.0)):  # 2.5 mm off each hole
        sec = mesh.section(plane_origin=[x, 0, 0], plane_normal=[1, 0, 0])
        assert sec is not None and sec.bounds[:, 2] == pytest.approx([z - 1.5, z + 1.5], abs=1e-6)
    holes = [f for f in solid.faces() if f.geom_type == bd.GeomType.CYLINDER
             and abs(f.radius - HW.clearance_hole / 2) < 1e-6]
    assert len(holes) == 3 and all(abs(abs(f.axis_of_rotation.direction.Z) - 1) < 1e-9
                                   for f in holes)
    # on the plate the body lies on the bed and the pad rises from it (crank below: turned)
    from linkcad.kit.bom import print_note
    from linkcad.kit.plates import lay_flat

    flat = lay_flat(mesh, "bar")
    assert flat.bounds[0][2] == pytest.approx(0.0) and flat.bounds[1][2] == pytest.approx(14.1)
    bed = flat.triangles_center[:, 2] < 1e-6  # the body's top face (the label is below)
    top = mesh.triangles_center[:, 2] > 1.5 - 1e-6
    assert flat.area_faces[bed].sum() == pytest.approx(mesh.area_faces[top].sum(), rel=1e-6)
    assert not np.any(flat.vertices[:, 2] < -1e-6)
    # the label faces up once turned: its floor is cut into the body's bottom face
    floor = (np.abs(mesh.triangles_center[:, 2] - (-1.5 + HW.label_depth)) < 1e-6) & \
        (mesh.face_normals[:, 2] < -0.99)
    assert mesh.area_faces[floor].sum() > 1.0
    assert "support the raised pad" in print_note(Part("B001", "bar", params))


def test_kit_capsules_contain_every_cranked_bar_solid(sphere400):
    """The envelope's capsules (what the kit claims from) hold the solids they stand for:
    every vertex of each bar's mesh, placed, lies within one of its bar's capsules."""
    lk = sphere400.linkage
    st = stacking(lk, HW)
    cr = bar_cranks(lk, st, HW)
    assert len(cr) == lk.n_bars  # the sphere's every bar is cranked
    model = build_model(lk, st, HW)
    caps = kit_capsules(model, lk, HW)
    seen = set()
    for ins in model.instances:
        b = ins.moves_with.get("bar")
        if b is None or ins.label in seen:
            continue
        seen.add(ins.label)
        part = model.parts[ins.label]
        assert "crank" in part.params
        v = to_trimesh(part_solid(part, HW, engraved=False)).vertices
        X = v @ ins.placement[:3, :3].T + ins.placement[:3, 3]
        mine = [i for i, e in enumerate(caps.ends) if e[0][0] == "bar" and e[0][1] == b
                or ("bar", b) in caps.group[i] and e[0][0] != "bar"]
        best = np.full(len(X), np.inf)
        for i in mine:
            p0, p1 = (np.asarray(e[3] if e[0] == "bar" else _at_max(lk, e), float)
                      for e in caps.ends[i])
            d = segment_distance(X, X, np.broadcast_to(p0, X.shape), np.broadcast_to(p1, X.shape))
            best = np.minimum(best, d - caps.radius[i])
        assert best.max() <= 1e-6, (ins.label, best.max())


def _at_max(lk, spec):
    kind, idx, side, off = spec
    a = lk.alpha_range[1]
    base = lk.endpoints(a)[idx, (side + 1) // 2] if kind == "endpoint" else lk.hinges(a)[idx]
    return base + off


def test_design_model_has_the_cranks_and_ends_where_the_kit_claim_does(sphere400):
    """Design scores the cranked parts (the sphere at 400 mm folds to 0.41, where straight
    bars on their hub layers met at alpha 0.83, 0.79 of the volume), and the kit's
    capsules end at the same alpha."""
    from linkcad.kit.build import best_stacking, model_floor

    lk = sphere400.linkage
    assert lk.extra["kit_contraction_ratio"] <= 0.45
    model = JointModel.of(lk, HW)
    O, A, B, edge, joint, seg, seg_r, n_arms, K, seg_bar, _ = rows(lk, model)
    assert n_arms == 4 * lk.n_bars  # pad, ramp, body and the flat arm of every bar
    _, claim, blocker = best_stacking(lk, HW, model_floor(lk))
    assert claim is not None, blocker
    assert claim[0] == pytest.approx(lk.extra["collision"]["alpha"], abs=1e-6)
    # the straight-bar model folds far less: the cranks are what the gain comes from
    straight = JointModel.of(lk, HW, kit=False)
    a_straight, _, _ = earliest_joint_contact(lk, straight)
    assert a_straight is not None


def test_units_stay_straight_where_a_crank_cannot_be_made():
    """A unit keeps straight bars on its hub layers where an arm is too short for its crank
    (the built-in cube at 120 mm), and then its edge's layers still differ by a pitch."""
    from linkcad.graph.shapes import builtin_shape
    from linkcad.linkage.design import design_linkage

    mesh, graph = builtin_shape("cube")
    lk, _ = design_linkage(mesh, graph, None)
    small = lk.scaled(0.45)
    st = stacking(small, HW)
    flat = straight_units(small, st)
    assert flat.any()
    z = st.z_rows
    assert np.allclose(np.ptp(z[np.isin(small.bar_unit, np.flatnonzero(flat))], axis=1), 0)
    N = small.plane_normal[small.bar_unit]
    for e in range(small.n_units // 2):
        bars = np.flatnonzero(small.bar_unit // 2 == e)
        zz = np.sort(st.bar_z[bars] * np.sign(N[bars] @ N[bars[0]]))
        assert np.all(np.diff(zz) >= st.pitch - 1e-9)


def test_partner_limit_closed_form_equals_dense_sampling(sphere400):
    """The crank-partner contact is solved in closed form (the bars turn rigidly about
    their hinge); an independent dense sampling of the arms' angle finds the same
    alpha, on the sphere and on the automatic graphs of two shared meshes."""
    from conftest import shared_mesh

    import linkcad
    from linkcad.linkage.cranks import partner_arms, partner_limit

    designs = [copy.deepcopy(sphere400.linkage)] + [  # (the fixture is shared)
        linkcad.design(str(shared_mesh(n)), size=400, hardware="m3", nodes=k).linkage
        for n, k in (("beanbag", 12), ("bob", 10))]
    for lk in designs:
        lk.extra["cranks"] = True
        z = JointModel.following(lk, HW).layer_rows(lk)
        lo, hi = lk.alpha_range
        got, bars = partner_limit(lk, z, HW, lo, hi)
        lb, lk_end, ub, uf, rho = partner_arms(lk, z, HW)
        rho = np.maximum(rho, HW.bar_width)
        reach = 2 * np.arcsin(np.minimum(1, (HW.bar_width + HW.clearance) / 2 / rho))
        ends = lk.bar_ends

        def touching(a):
            e, h = lk.endpoints(a), lk.hinges(a)[lk.bar_hinge[lb]]
            p = e[ends[lb, lk_end, 0], (ends[lb, lk_end, 1] + 1) // 2] - h
            q = e[ends[ub, uf, 0], (ends[ub, uf, 1] + 1) // 2] - h
            cos = np.sum(p * q, 1) / np.linalg.norm(p, axis=1) / np.linalg.norm(q, axis=1)
            far = np.linalg.norm(q, axis=1) + (HW.bar_width + HW.clearance) / 2 >= rho
            return far & (np.arccos(np.clip(cos, -1, 1)) <= reach)

        grid = np.cos(np.linspace(2 * np.arccos(hi), 2 * np.arccos(lo), 3001) / 2)
        hit = next((a for a in grid if touching(a).any()), None)
        assert (got is None) == (hit is None)
        if got is not None:  # first sample at or past the contact, within one step
            step = np.arccos(lo) - np.arccos(hi)
            assert np.arccos(got) <= np.arccos(hit) + 1e-12
            assert np.arccos(hit) - np.arccos(got) <= step / 1500
            assert touching(np.cos(np.arccos(got) + 1e-9)).any() and lb.size


def test_compiled_partner_limit_equals_the_numpy_reference(sphere400):
    """partner_thetas (numba) holds to partner_thetas_reference (numpy) per pair, and
    partner_limit's answer with it, on the sphere and on samples of it with lengths
    scaled by up to 15% (as the annealer makes them), over whole and partial ranges."""
    from linkcad.linkage.crank_kernels import partner_thetas
    from linkcad.linkage.cranks import partner_arms, partner_limit, partner_thetas_reference
    from linkcad.optimize.problem import rebuild_linkage

    base = copy.deepcopy(sphere400.linkage)
    base.extra["cranks"] = True
    rng = np.random.default_rng(3)
    met = 0
    nn = int(np.count_nonzero(base.track_node >= 0))
    assert np.all(base.track_node[:nn] >= 0)  # node tracks first, as rebuild_linkage takes them
    for k in range(6):
        lk = base
        if k:
            L = base.L[:nn] * np.exp(rng.normal(0, 0.05, nn))
            lk = rebuild_linkage(base, base.p[:nn], base.n[:nn], L)
            lk.extra["cranks"] = True
        z = JointModel.following(lk, HW).layer_rows(lk)
        if z is None:
            continue
        lb, lk_end, ub, uf, rho = partner_arms(lk, z, HW)
        assert len(lb)
        for lo, hi in ((0.0, 1.0), tuple(base.alpha_range), (0.55, 0.7), (0.6, 0.605)):
            want = partner_thetas_reference(lk, lb, lk_end, ub, uf, rho, HW, lo, hi)
            got = partner_thetas(lk.p, lk.n, lk.L, lk.v, np.asarray(lk.center, float),
                                 lk.bar_ends, lk.bar_hinge, lk.plane_normal, lk.bar_unit,
                                 lb, lk_end, ub, uf, rho, HW.bar_width, HW.clearance, lo, hi)
            fin = np.isfinite(want)
            assert np.array_equal(np.isfinite(got), fin) and fin.any()
            assert np.allclose(got[fin], want[fin], rtol=0, atol=1e-12)
            a, bars = partner_limit(lk, z, HW, lo, hi)
            b, bars_ref = partner_limit(lk, z, HW, lo, hi, compiled=False)
            assert bars == bars_ref and (a is None) == (b is None)
            if a is not None:
                assert a == pytest.approx(b, abs=1e-12)
                met += 1
    assert met >= 4  # contacts were there to find


def test_an_angulated_bars_other_end_stays_flat_beside_the_crank():
    """The octopus's bar B064 (thickened 18 mm, 400 mm): its mid-track end folds back
    alongside the cranked node arm's ramp, and cutting the whole plate to the crank's
    side profile left that end 9 mm deep, through its own bolt stack's washer and nut."""
    params = {"arms": [[62.36465663828267, 0.0], [5.920332280480373, 27.44117202566027]],
              "holes": [True, True, True], "width": 6.0, "thickness": 3.0,
              "crank": {"arm": 1, "dz": -8.65, "a1": 9.639559216605985, "a2": 14.63363904509625}}
    from linkcad.kit.parts import Part

    mesh = to_trimesh(part_solid(Part("B064", "bar", params), HW, engraved=False))
    assert mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
    v = mesh.vertices
    far = np.linalg.norm(v[:, :2] - [62.36, 0.0], axis=1) <= 3.0 + 1e-6  # the other end
    assert far.sum() > 10
    assert v[far, 2].min() == pytest.approx(-1.5) and v[far, 2].max() == pytest.approx(1.5)
    pad = np.linalg.norm(v[:, :2] - [5.92, 27.44], axis=1) <= 3.0 + 1e-6  # the cranked end
    assert v[pad, 2].min() == pytest.approx(-8.65 - 1.5) and v[pad, 2].max() == pytest.approx(-8.65 + 1.5)
    # the volume is the flat outline's plus the ramp's rise, nothing else
    flat = to_trimesh(part_solid(Part("F", "bar", {k: v for k, v in params.items()
                                                     if k != "crank"}), HW, engraved=False))
    assert abs(mesh.volume - flat.volume) < 0.15 * flat.volume


def test_crank_clashes_kept_between_samples_equal_asking_afresh():
    """An optimiser's memo (a node whose bars' features are its last call's keeps its
    answer) gives what a fresh call gives, over samples that change one node's offset at a
    time, revert, and leave some nodes clashing and others not."""
    import linkcad
    from linkcad.linkage import cranks
    from linkcad.linkage.layers import body_layers, hub_layers
    from linkcad.linkage.nodes import node_arms, node_sides

    d = linkcad.design("ellipsoid", size=300, hardware="m3")
    lk = d.linkage
    m = JointModel.following(lk, d.hardware)
    chi, D0 = m.chirality, m.offsets(lk)
    node_tracks = np.flatnonzero(lk.track_node >= 0)
    rng = np.random.default_rng(2)
    scale = np.where(rng.random(lk.n_tracks) < 0.5, 0.2, 1.0)
    memo, asked, answers, states = {}, [], set(), []
    gaps = cranks.crank_gaps

    def spy(phis, el, i, j):
        asked.append(len(i))
        return gaps(phis, el, i, j)

    cranks.crank_gaps = spy
    try:
        for step in range(14):
            if step % 5 == 4:
                scale = states[-3].copy()  # back to an earlier sample
            else:
                t = rng.choice(node_tracks)
                scale = scale.copy()
                scale[t] = 1.2 - scale[t]
            states.append(scale)
            D = D0 * scale
            args = (lk, chi, hub_layers(lk, D, m.pitch, chi, None),
                    body_layers(lk, m.pitch, chi), node_sides(lk), node_arms(lk),
                    np.zeros(lk.n_units, bool), d.hardware)
            kept = cranks.crank_clashes(*args, memo=memo)
            fresh = cranks.crank_clashes(*args)
            assert np.array_equal(kept, fresh), step
            answers.add(fresh.tobytes())
    finally:
        cranks.crank_gaps = gaps
    assert len(answers) > 3  # the samples differ in which nodes clash
    assert 0 < min(asked[2::2]) < max(asked[1::2])  # kept nodes were not asked again


def _bob_cranked_unit(unit=0):
    """Bob's flagged linkage (``tests/data/bob-cranked-unit.linkage.json``, from a CC0
    mesh), the kit's model and claim of it, and a function giving the overlap (mm^3) and
    the gap (mm, up to 1) of a unit's two bar solids, posed by the kit's motion at an
    alpha."""
    from pathlib import Path

    from linkcad.kit.build import best_stacking, model_floor
    from linkcad.kit.make import make_part
    from linkcad.kit.parts import poses
    from linkcad.linkage.model import read_linkage
    from linkcad.surface.mesh import manifold_of

    link = read_linkage(Path(__file__).parent / "data" / "bob-cranked-unit.linkage.json")
    model, claim, _ = best_stacking(link, HW, model_floor(link, HW))
    bars = [int(b) for b in link.unit_bars[unit]]
    ins = [i for i in model.instances if i.moves_with.get("bar") in bars
           and i.label.startswith("B")]
    assert len(ins) == 2
    meshes = [make_part(model.parts[i.label], HW)[1] for i in ins]

    def overlap(alpha, gap=False):
        T = poses([i.placement for i in ins], [i.moves_with for i in ins], link,
                  model.alpha_max, alpha)
        a, b = (manifold_of(mesh.copy().apply_transform(t)) for mesh, t in zip(meshes, T))
        return (a ^ b).volume() if not gap else a.min_gap(b, 1.0)

    return link, model, claim, overlap


def test_a_units_two_cranked_ramps_at_one_track_clear_across_the_claim():
    """Bob's 5-minute kit of 2026-12-24 (:func:`_bob_cranked_unit`): unit 0's two bars are
    both cranked at track 0, whose two ends meet as the linkage opens. Their ramps are
    staggered to stay a pitch apart when the bars are aligned; turned by theta about
    the hinge they were not: the solids overlapped from theta 14 to 24 deg (0.0011 mm^3
    at 20.6, just over the kit's ``VOLUME_TOL``), while the claim starts at 20.6. The
    upper ramp now starts later by the turn's shift (``cranks.turn_shift``): on this
    arm the two cranks no longer fit, and unit 5, the shortest arm still cranked on
    both bars (25.7 mm), keeps its pitch's gap at every theta."""
    _, _, claim, overlap = _bob_cranked_unit()
    assert claim is not None
    top = claim[1]
    for alpha in np.linspace(top, top - 0.05 * (top - claim[0]), 4):
        assert overlap(alpha) == 0.0  # (mates at the hinge: no gap asked, no overlap)
    link, model, _, pose5 = _bob_cranked_unit(5)
    z = model.stacking.z_rows[link.unit_bars[5]]
    assert np.all(np.abs(z[:, 0] - z[:, 2]) > 1)  # both cranked at track 0's end
    for theta in (0.5, 8.0, 14.0, 18.0, 22.0, 28.0, 36.0):
        assert pose5(np.cos(np.radians(theta) / 2), gap=True) >= HW.axial_gap - 0.01, theta
