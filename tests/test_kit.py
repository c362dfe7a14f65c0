"""The fabrication kit: parts, layers, solids, clearance proof and the written files."""

import csv
import json
from collections import Counter
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import builtin_linkage

from linkcad.errors import LinkcadError
from linkcad.kit.clearance import check
from linkcad.kit.envelope import theta_grid
from linkcad.kit.parts import build_model, instance_poses
from linkcad.linkage.hubs import TOUCH, hub_clearance, hub_offset_table
from linkcad.linkage.layers import stacking
from linkcad.linkage.nodes import hub_azimuths
from linkcad.presets import known_presets, load_hardware

HW = load_hardware("m3")


@pytest.fixture(scope="module")
def cube_doc(cube_build):
    out, code, _ = cube_build
    return json.loads((out / "kit" / "parts.json").read_text())


def test_build_cube_whole_kit_within_three_minutes(cube_build):
    out, code, seconds = cube_build
    assert code == 0
    assert seconds <= 180, f"linkcad build cube took {seconds:.0f} s"
    kit = out / "kit"
    for name in ("parts.json", "assembly.step", "assembly_contracted.step", "bom.csv", "bom.md",
                 "labels.svg", "assembly.md"):
        assert (kit / name).is_file() and (kit / name).stat().st_size > 0, name
    assert list((kit / "plates").glob("*.stl"))
    assert not [p for p in out.iterdir() if p.name.startswith(".kit")]  # no temp leftovers


def test_the_kit_summary_says_the_ratio_the_design_predicted(cube_build):
    """build and kit print the ratio linkage.json was scored to fold to beside the solids'
    one, only for the hardware it was scored with (another preset's kit was not)."""
    from linkcad.cli.kit import _summary, predicted
    from linkcad.linkage.model import read_linkage

    out, code, _ = cube_build
    lk = read_linkage(out / "linkage.json")
    want = lk.extra["kit_contraction_ratio"]
    assert predicted(lk, HW) == pytest.approx(want, abs=0)
    assert predicted(lk, load_hardware("m2")) is None
    doc = json.loads((out / "kit" / "parts.json").read_text())
    kit = SimpleNamespace(
        model=SimpleNamespace(parts={}), claim=(0.5, 0.9), ratio_solids=0.31, ratio_model=0.3,
        true_range=None, notes=[], messages=[],
        report=SimpleNamespace(alphas=doc["clearance"]["alphas"], pairs_checked=1,
                               pairs_congruent=0, pairs_swept=0, seconds=1.0, ok=True))
    assert f"; predicted {want:.3f})" in _summary(out / "kit", kit, predicted(lk, HW))
    assert "predicted" not in _summary(out / "kit", kit, None)


def test_parts_json_counts_and_schema(cube_doc):
    doc = cube_doc
    assert doc["format"] == "linkcad.parts/1" and doc["units"] == "mm"
    assert doc["linkage"].endswith("linkage.json")
    q = {p["label"]: p["quantity"] for p in doc["parts"]}
    assert Counter(i["label"] for i in doc["instances"]) == Counter(q)
    for ins in doc["instances"]:
        M = np.array(ins["placement"]).reshape(4, 4)
        assert np.allclose(M[3], [0, 0, 0, 1])
        assert np.allclose(M[:3, :3] @ M[:3, :3].T, np.eye(3), atol=1e-9)
        assert np.isclose(np.linalg.det(M[:3, :3]), 1.0)
        (key,) = ins["moves_with"].keys()
        assert key in ("bar", "endpoint", "hinge")
    lo, hi = doc["alpha_range"]
    assert 0 < lo < hi < 1
    assert doc["clearance"]["ok"] and not doc["flagged"]
    assert len(doc["clearance"]["alphas"]) >= 32
    assert doc["true_alpha_range"][0] <= lo + 1e-12


def test_step_and_stl_files_are_valid_solids(cube_build, cube_doc):
    import build123d as bd
    import trimesh

    kit = cube_build[0] / "kit"
    for p in cube_doc["parts"]:
        shape = bd.import_step(str(kit / p["step"]))
        assert shape.label == p["label"]  # the part's name travels with its STEP
        solids = shape.solids()
        assert len(solids) == 1 and solids[0].is_valid, p["label"]
        assert abs(solids[0].volume - p["volume_mm3"]) < 1e-3 * p["volume_mm3"]
        mesh = trimesh.load(str(kit / p["stl"]), force="mesh")
        assert mesh.is_watertight and mesh.volume > 0, p["label"]
        assert abs(mesh.volume - p["volume_mm3"]) < 0.02 * p["volume_mm3"]
    asm = bd.import_step(str(kit / "assembly.step"))
    names = Counter(c.label.split("#")[0] for c in asm.children)
    assert names == Counter({p["label"]: p["quantity"] for p in cube_doc["parts"]})
    assert len(asm.solids()) == len(cube_doc["instances"])


def test_bom_counts_match_parts_and_holes_match_preset(cube_build, cube_doc):
    import build123d as bd

    kit = cube_build[0] / "kit"
    rows = list(csv.DictReader((kit / "bom.csv").read_text().splitlines()))
    bom = {r["label"]: int(r["quantity"]) for r in rows if r["section"] != "total"}
    assert bom == {p["label"]: p["quantity"] for p in cube_doc["parts"]}
    total = [r for r in rows if r["section"] == "total"][0]
    assert int(total["quantity"]) == len(cube_doc["instances"])
    bar = next(p for p in cube_doc["parts"] if p["kind"] == "bar")
    solid = bd.import_step(str(kit / bar["step"])).solids()[0]
    radii = sorted({round(f.radius, 4) for f in solid.faces()  # (a crank's corners: across)
                    if f.geom_type == bd.GeomType.CYLINDER and f.radius < HW.bar_width / 2 - 0.1
                    and abs(abs(f.axis_of_rotation.direction.Z) - 1) < 1e-9})
    assert radii == [round(HW.clearance_hole / 2, 4)]
    holes = [f for f in solid.faces() if f.geom_type == bd.GeomType.CYLINDER
             and abs(f.radius - HW.clearance_hole / 2) < 1e-6]
    assert len(holes) == sum(bar["params"]["holes"])
    for f in holes:  # hole axes along the joint axis (the bar frame's z)
        assert abs(abs(f.axis_of_rotation.direction.Z) - 1) < 1e-9


def test_bars_follow_the_linkage_over_the_motion():
    lk = builtin_linkage("cube")
    st = stacking(lk, HW)
    model = build_model(lk, st, HW)
    N = lk.plane_normal[lk.bar_unit]
    for a in theta_grid(lk.alpha_range[0], lk.alpha_range[1], 9):
        poses = instance_poses(model, lk, a)
        pts = lk.bar_points(a)
        for ins, T in zip(model.instances, poses):
            if "bar" not in ins.moves_with:
                continue
            b = ins.moves_with["bar"]
            (ax, _), (bx, by) = model.parts[ins.label].params["arms"]
            local = np.array([[ax, 0, 0, 1], [0, 0, 0, 1], [bx, by, 0, 1]])
            world = (T @ local.T).T[:, :3]
            want = pts[b] + st.bar_z[b] * N[b]
            # the hinge and both ends, in some order of the ends
            assert np.allclose(world[1], want[1], atol=1e-8)
            ends = sorted(map(tuple, np.round(world[[0, 2]], 6)))
            assert np.allclose(ends, sorted(map(tuple, np.round(want[[0, 2]], 6))), atol=1e-5)


@pytest.mark.parametrize("name", ["cube", "sphere", "torus"])
def test_stacking_rule(name):
    lk = builtin_linkage(name)
    st = stacking(lk, HW)
    # four bars of each graph edge on four distinct layers (in the edge's frame)
    N = lk.plane_normal[lk.bar_unit]
    for e in range(lk.n_units // 2):
        bars = np.flatnonzero(lk.bar_unit // 2 == e)
        ref = N[bars[0]]
        z = np.sort(st.bar_z[bars] * np.sign(N[bars] @ ref))
        assert np.all(np.diff(z) >= st.pitch - 1e-9), (e, z)
    for j in st.joints:
        if j.kind == "stack":
            assert np.all(np.diff(np.sort(j.z)) >= st.pitch - 1e-9)
    chi = np.ones(lk.n_tracks)
    for (t, s), (bars, phis) in hub_azimuths(lk, chi).items():
        ends = lk.bar_ends[bars]
        k = np.where((ends[:, 0, 0] == t) & (ends[:, 0, 1] == s), 0, 1)
        assert hub_clearance(phis, np.abs(st.end_z[bars, k]), HW) >= HW.clearance - 1e-9
    # a unit's two bars keep their order along its normal from hub layers to bodies (else
    # their cranks, which leave the track together, would cross)
    node = lk.track_node[lk.bar_ends[:, :, 0]] >= 0
    hub = np.where(node[:, 0], st.end_z[:, 0], st.end_z[:, 1])
    for u in range(lk.n_units):
        b0, b1 = lk.unit_bars[u]
        assert np.sign(hub[b0] - hub[b1]) == np.sign(st.bar_z[b0] - st.bar_z[b1]), u


@pytest.mark.parametrize("preset", known_presets())
def test_joint_capsules_contain_the_hardware_check_meshes(preset):
    # the capsules that design scores and the kit claims with must contain what the
    # clearance check meshes (circumscribed polygons), else the claim's end has less
    # than the clearance (the bunny's washer and spacer once met 0.48 mm apart)
    from linkcad.kit.meshes import hardware_check_mesh
    from linkcad.linkage.hubs import capsule_sizes

    hw = load_hardware(preset)
    lk = builtin_linkage("cube")
    model = build_model(lk, stacking(lk, hw), hw)
    reach = capsule_sizes(hw)["joint"] - hw.clearance / 2
    kinds = set()
    for part in model.parts.values():
        if part.printed:
            continue
        v = np.asarray(hardware_check_mesh(part).vertices)
        assert np.hypot(v[:, 0], v[:, 1]).max() <= reach + 1e-6, part.label  # float32 mesh
        kinds.add(part.kind)
    assert {"washer", "nut"} <= kinds


def test_hub_clearance_equals_its_pair_by_pair_reference():
    from linkcad.linkage.hubs import hub_clearance_reference, poly_distance, poly_distances

    rng = np.random.default_rng(3)
    for _ in range(150):
        d = int(rng.integers(2, 6))
        phis, off = rng.uniform(0, 2 * np.pi, d), rng.uniform(4.0, 40.0, d)
        assert hub_clearance(phis, off, HW) == pytest.approx(
            hub_clearance_reference(phis, off, HW), abs=1e-12)
    P, Q = rng.normal(size=(2, 200, 3, 2)) * 5 + rng.normal(size=(2, 200, 1, 2)) * 8
    from scipy.spatial import ConvexHull  # random triangles: convex, either winding
    ref = [poly_distance(p[ConvexHull(p).vertices], q[ConvexHull(q).vertices])
           for p, q in zip(P, Q)]
    assert np.allclose(poly_distances(P, Q), ref, atol=1e-12)
    assert (np.asarray(ref) == 0).any() and (np.asarray(ref) > 0).any()


def test_hub_check_sees_units_too_close():
    # two units 20 degrees apart around a track cannot clear at a small offset
    d = hub_clearance(np.radians([0.0, 20.0]), [10.0, 10.0], HW)
    assert d < HW.clearance
    assert hub_clearance(np.radians([0.0, 120.0]), [12.0, 12.0], HW) >= HW.clearance


def test_clearance_check_finds_planted_interference():
    from linkcad.kit.build import model_floor
    from linkcad.kit.meshes import check_mesh

    lk = builtin_linkage("cube")
    model = build_model(lk, stacking(lk, HW), HW)
    meshes = {k: check_mesh(p, HW) for k, p in model.parts.items()}
    a = float(lk.alpha_range[1])
    clean = check(model, lk, meshes, [a], HW.clearance)
    assert clean.ok
    # plant: move a hub onto the middle of a bar it is not attached to
    hub = next(i for i, ins in enumerate(model.instances) if model.parts[ins.label].kind == "hub")
    bar = next(i for i, ins in enumerate(model.instances) if "bar" in ins.moves_with
               and model.joints[model.instances[hub].joint].bars.count(ins.moves_with["bar"]) == 0)
    P = model.instances[bar].placement
    (ax, _), _ = model.parts[model.instances[bar].label].params["arms"]
    model.instances[hub].placement = model.instances[hub].placement.copy()
    model.instances[hub].placement[:3, 3] = (P @ [ax / 2, 0, 0, 1])[:3]
    planted = check(model, lk, meshes, [a], HW.clearance)
    assert not planted.ok
    hit = {(f.a, f.b) for f in planted.interferences}
    assert (min(hub, bar), max(hub, bar)) in hit
    f = next(f for f in planted.interferences if {f.a, f.b} == {hub, bar})
    assert f.volume > 1.0
    # a near miss (a washer 0.2 mm above the bar's face) is a clearance violation
    model.instances[hub].placement = model.instances[hub].placement.copy()
    model.instances[hub].placement[:3, 3] = (P @ [ax / 2, 0, -50 * ax, 1])[:3]  # out of the way
    washer = next(i for i, ins in enumerate(model.instances) if ins.label.startswith("WASHER"))
    T = np.eye(4)
    T[:3, 3] = [ax / 2, 0, HW.bar_thickness / 2 + 0.2]
    model.instances[washer].placement = P @ T
    near = check(model, lk, meshes, [a], HW.clearance)
    assert any({f.a, f.b} == {washer, bar} and 0.15 < f.gap < 0.25 and f.volume <= 1e-3
               for f in near.clearance_violations)
    assert model_floor(lk) >= lk.alpha_range[0]


def test_congruent_pairs_checked_once_find_what_every_pair_finds():
    # the cube's symmetric copies: below its claim (0.432) the solids collide in many
    # congruent places; checking one of each names every one of them all the same
    from linkcad.kit.meshes import check_mesh

    lk = builtin_linkage("cube")
    model = build_model(lk, stacking(lk, HW), HW)
    meshes = {k: check_mesh(p, HW) for k, p in model.parts.items()}
    alphas = [float(lk.alpha_range[1]), 0.42, 0.38]
    fast = check(model, lk, meshes, alphas, HW.clearance)
    every = check(model, lk, meshes, alphas, HW.clearance, congruent=False)
    assert fast.pairs_congruent > 0.3 * every.pairs_checked
    assert fast.pairs_checked + fast.pairs_congruent + fast.pairs_swept == every.pairs_checked
    assert fast.pairs_swept > 0 and every.pairs_swept == 0  # (the oracle sweeps nothing)
    for kind in ("interferences", "clearance_violations"):
        a = sorted((f.alpha, f.a, f.b, round(f.volume, 6), round(f.gap, 6))
                   for f in getattr(fast, kind))
        b = sorted((f.alpha, f.a, f.b, round(f.volume, 6), round(f.gap, 6))
                   for f in getattr(every, kind))
        assert a == b, kind
    assert len(every.interferences) > 4


def test_congruent_places_of_a_symmetric_linkage_get_congruent_frames():
    # the 10x5 torus turns onto itself by 72 deg: its hubs (symmetric ones have two
    # canonical frames) and hardware (x from the hub or lowest bar, not the world axes)
    # must turn with it, or the check proves each copy of a pair again (it flips onto
    # itself too: ten copies of most pairs)
    from scipy.spatial import cKDTree

    from linkcad.bench.kit import _linkage
    from linkcad.kit.clearance import bodies, body_shapes, pair_key
    from linkcad.kit.parts import poses

    lk = _linkage("torus 10x5", 700.0)
    model = build_model(lk, stacking(lk, HW), HW)
    members, _, _ = bodies(model)
    P = np.array([i.placement for i in model.instances])
    first = [m[0] for m in members]
    shape = body_shapes(P, model.instance_labels(), members)
    assert all(n % 5 == 0 for n in Counter(shape.tolist()).values())
    for a in (model.alpha_max, float(np.mean(lk.alpha_range))):
        F = poses(P[first], [model.instances[i].moves_with for i in first], lk,
                  model.alpha_max, a)
        pairs = [tuple(p) for p in cKDTree(F[:, :3, 3]).query_pairs(60.0, output_type="ndarray")]
        keys = {pair_key(shape, F, p, False) for p in pairs}
        assert len(pairs) > 1000 and len(keys) * 5 <= len(pairs), (len(keys), len(pairs))


def _findings(report):
    return {kind: sorted((f.alpha, f.a, f.b, round(f.volume, 6), round(f.gap, 6))
                         for f in getattr(report, kind))
            for kind in ("interferences", "clearance_violations")}


def test_prepared_check_asked_again_finds_what_a_fresh_check_finds():
    # the kit's walk down asks one prepared check alpha after alpha (pairs it proved
    # clean are not intersected again); each answer is a fresh every-pair check's
    from linkcad.kit.clearance import Clearance, bodies
    from linkcad.kit.meshes import check_mesh

    lk = builtin_linkage("cube")
    model = build_model(lk, stacking(lk, HW), HW)
    meshes = {k: check_mesh(p, HW) for k, p in model.parts.items()}
    top = float(lk.alpha_range[1])
    with Clearance(model, lk, meshes, HW.clearance) as exact:
        skipped = 0
        for k, a in enumerate((top, 0.42, top, 0.38, 0.42)):
            got = exact.check([a])
            ref = check(model, lk, meshes, [a], HW.clearance, congruent=False)
            assert _findings(got) == _findings(ref), a
            seen = got.pairs_checked + got.pairs_congruent  # (fixed pairs: the first call)
            assert seen == ref.pairs_checked if k == 0 else seen < ref.pairs_checked
            skipped += got.pairs_congruent
        assert exact.check([top]).pairs_checked == 0  # all proven before
        assert skipped > 0
    # parts inside joint bodies, checked once per body shape: a washer too thick for
    # its place clashes in every body that holds one, and each is named
    fat = meshes["WASHER-M3"].copy()
    fat.apply_scale(1.6)
    meshes = dict(meshes, **{"WASHER-M3": fat})
    fast = check(model, lk, meshes, [top], HW.clearance)
    every = check(model, lk, meshes, [top], HW.clearance, congruent=False)
    assert _findings(fast) == _findings(every)
    _, of, _ = bodies(model)
    inner = {int(of[f.a]) for f in fast.interferences if of[f.a] == of[f.b]}
    assert len(inner) > 8  # the bodies of a shape, each one named


def test_failed_kit_leaves_no_directory(tmp_path, monkeypatch):
    from linkcad.cli.kit import write_kit
    from linkcad.kit import export

    lk = builtin_linkage("cube")

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(export, "write_plates", boom)
    args = SimpleNamespace(samples=2, workers=1, kit_dir=str(tmp_path / "kit"))
    with pytest.raises(RuntimeError):
        write_kit(tmp_path, lk, HW, args)
    assert not (tmp_path / "kit").exists()
    assert not list(tmp_path.glob(".kit*"))


def test_bad_hardware_preset_is_named(tmp_path):
    from linkcad.presets import templates_dir

    text = (templates_dir() / "hardware" / "m3.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("engagement = 6.0", ""))
    with pytest.raises(LinkcadError, match="engagement"):
        load_hardware(str(bad))
    bad.write_text(text.replace("pilot_hole = 2.5", "pilot_hole = 3.5"))
    with pytest.raises(LinkcadError, match="pilot_hole"):
        load_hardware(str(bad))


def test_touching_parts_are_modelled_apart():
    assert 0 < TOUCH < HW.axial_gap


def _builtin_at(name, size):
    from linkcad.graph.shapes import builtin_shape
    from linkcad.linkage.design import design_linkage

    mesh, graph = builtin_shape(name, size=size)
    return design_linkage(mesh, graph, HW)[0]


@pytest.mark.slow
def test_sphere_kit_passes_over_its_claim():
    """The Hoberman-like sphere at 400 mm: capsules claim a range, the solids honour it."""
    from linkcad.kit.build import build_kit

    kit = build_kit(_builtin_at("sphere", 400.0), HW, samples=32, workers=2, extend=0)
    assert kit.claim is not None and kit.claim[1] - kit.claim[0] > 0.1
    assert kit.report.ok and not kit.flagged and len(kit.report.alphas) >= 32
    assert kit.ratio_solids < 0.85  # measured 0.785 (model joints 0.781)


@pytest.mark.slow
def test_node_narrower_than_one_offset_clears_gets_a_kit_that_folds():
    """The cube at 400 mm with a ninth node on a face, joined so that node 3's units are
    25 deg apart (one offset for all clears from 26): its hub is staggered, and the kit
    is clean, watertight and folds as predicted."""
    from linkcad.graph.model import LinkageGraph
    from linkcad.graph.shapes import builtin_shape
    from linkcad.kit.build import build_kit
    from linkcad.linkage.design import design_linkage
    from linkcad.linkage.nodes import hub_gaps, node_track_of_units, node_units

    mesh, graph = builtin_shape("cube", size=400.0)
    nodes = np.vstack([graph.nodes, [[-200.0, -160.0, 80.0]]])
    edges = np.vstack([graph.edges, [[8, 3], [8, 2]]])
    lk = design_linkage(mesh, LinkageGraph(nodes, edges), HW)[0]
    gaps = np.degrees(hub_gaps(lk, node_units(lk)))
    assert 24 < gaps[3].min() < 26 and not np.isfinite(hub_offset_table(HW)[int(gaps[3].min())])
    kit = build_kit(lk, HW, samples=16, workers=2, extend=0)
    st = kit.model.stacking
    staggered = lk.track_node[node_track_of_units(lk)[st.stagger > 0]]
    assert 3 in staggered
    assert any(n.startswith("node 3: ") and "staggered" in n for n in kit.notes)
    assert kit.report.ok and not kit.flagged and len(kit.report.alphas) >= 16
    assert all(m.is_watertight for m in kit.meshes.values())
    assert kit.ratio_solids < 0.7  # measured 0.642 (model 0.637)
    assert abs(kit.ratio_solids - kit.ratio_model) < 0.1 * kit.ratio_model


@pytest.mark.slow
def test_sphere_kit_at_200mm_is_flagged_with_parts_named():
    """With M3 hardware the 200 mm sphere's offset bars meet already expanded: said, not hidden."""
    from linkcad.kit.build import build_kit

    kit = build_kit(_builtin_at("sphere", 200.0), HW, samples=32, workers=2, extend=0)
    assert kit.flagged and kit.claim is None
    assert kit.report.interferences
    text = " ".join(kit.messages)
    assert "alpha" in text and "B0" in text
    # the model's parts meet there too: not reported as a miss of the model
    assert "already expanded, as the model's parts do" in text
    assert "where the model said they would not" not in text


def _bent(lk, bars, bulge, out_of_plane, points=7):
    pts = lk.bar_points(lk.alpha_range[1])
    N = lk.plane_normal[lk.bar_unit]
    s = np.linspace(0.0, 1.0, points)[:, None]
    for b in bars:
        arms = []
        for a, c in ((pts[b, 0], pts[b, 1]), (pts[b, 1], pts[b, 2])):
            d = N[b] if out_of_plane else np.cross(N[b], c - a) / np.linalg.norm(c - a)
            arms.append(a + s * (c - a) + bulge * np.sin(np.pi * s) * d)
        lk.polylines[b] = np.vstack([arms[0], arms[1][1:]])
    return lk


def test_a_finely_bent_bar_is_one_watertight_engraved_solid():
    # what `linkcad deform` writes: 91 points, 0.65 mm out of the plane, a corner at
    # the hinge. A smooth loft through it made shells OCC could not close ("not one
    # closed solid"), and a label cutter short of the curved face a sealed void
    from copy import deepcopy

    from linkcad.kit.meshes import to_trimesh
    from linkcad.kit.solids import part_solid

    lk = deepcopy(builtin_linkage("cube"))
    lk.polylines = {}
    _bent(lk, [1], -0.65, True, points=46)
    model = build_model(lk, stacking(lk, HW), HW)
    part = next(model.parts[i.label] for i in model.instances if i.moves_with.get("bar") == 1)
    mesh = to_trimesh(part_solid(part, HW, engraved=True))
    assert mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
    flat = to_trimesh(part_solid(part, HW, engraved=False))
    engraved = flat.volume - mesh.volume
    assert 0.1 < engraved < 0.05 * flat.volume  # the label is cut, and only the label


@pytest.mark.parametrize("out_of_plane", [False, True])
def test_bent_bars_become_valid_solids(out_of_plane):
    """Bent bars (polyline in linkage.json) keep their joints, holes and thickness."""
    from copy import deepcopy

    from linkcad.kit.solids import part_solid
    from linkcad.linkage.model import Linkage

    lk = deepcopy(builtin_linkage("cube"))
    lk.polylines = {}
    _bent(lk, [0, 5], 4.0, out_of_plane)
    again = Linkage.from_dict(json.loads(json.dumps(lk.to_dict())))
    assert set(again.polylines) == {0, 5}
    assert np.allclose(again.polylines[5], lk.polylines[5])
    model = build_model(again, stacking(again, HW), HW)
    bent = [i for i in model.instances if i.moves_with.get("bar") in (0, 5)]
    straight = next(i for i in model.instances if i.moves_with.get("bar") == 1)
    for ins in bent:
        part = model.parts[ins.label]
        assert "polyline" in part.params and part.label != straight.label
        solid = part_solid(part, HW)
        assert solid.is_valid
        ref = part_solid(model.parts[straight.label], HW)
        assert 1.0 < solid.volume / ref.volume < 1.2  # longer centreline, same section
        bb = solid.bounding_box()
        if not out_of_plane:
            assert abs(bb.max.Z - HW.bar_thickness / 2) < 1e-6  # still flat
        else:
            assert max(bb.max.Z, -bb.min.Z) > HW.bar_thickness / 2 + 3.0
        import build123d as bd

        holes = [f for f in solid.faces() if f.geom_type == bd.GeomType.CYLINDER
                 and f.radius is not None and abs(f.radius - HW.clearance_hole / 2) < 1e-6]
        assert len(holes) == sum(part.params["holes"])


def test_polyline_off_its_joints_is_refused():
    from copy import deepcopy

    from linkcad.linkage.model import Linkage

    lk = deepcopy(builtin_linkage("cube"))
    data = lk.to_dict()
    pts = lk.bar_points(lk.alpha_range[1])[3]
    data["bars"][3]["polyline"] = (pts + [0.0, 0.0, 1.0]).tolist()
    with pytest.raises(LinkcadError, match=r"bars\[3\]\.polyline"):
        Linkage.from_dict(data)


@pytest.mark.slow
def test_a_clearance_worker_killed_is_a_warning_and_the_same_answer():
    """A worker of the check's pool killed (the OOM killer) breaks the pool: the check
    says so and finishes in this process, finding what one process finds."""
    import os

    psutil = pytest.importorskip("psutil")
    from linkcad.errors import LinkcadWarning
    from linkcad.kit.clearance import Clearance
    from linkcad.kit.meshes import check_mesh

    lk = builtin_linkage("cube")
    model = build_model(lk, stacking(lk, HW), HW)
    meshes = {k: check_mesh(p, HW) for k, p in model.parts.items()}
    alphas = [float(lk.alpha_range[1]), 0.42, 0.38]
    with Clearance(model, lk, meshes, HW.clearance, workers=2) as c:
        c.check(alphas[:2])  # (the pool is up)
        workers = [k for k in psutil.Process().children(recursive=True)
                   if k.ppid() != os.getpid()]  # (the forkserver's children)
        assert workers
        for k in workers:
            k.kill()
        psutil.wait_procs(workers, timeout=30)
        with pytest.warns(LinkcadWarning, match="worker processes stopped; checking here"):
            got = c.check(alphas)
    want = check(model, lk, meshes, alphas, HW.clearance)
    for kind in ("interferences", "clearance_violations"):
        a = sorted((f.alpha, f.a, f.b, round(f.volume, 6)) for f in getattr(got, kind))
        b = sorted((f.alpha, f.a, f.b, round(f.volume, 6)) for f in getattr(want, kind))
        assert a == b and (a or kind == "clearance_violations"), kind


def test_bent_bar_tilting_into_its_washer_is_flagged():
    """Bars bent out of plane right from their joints tilt into their own washers: the
    envelope exempts own pins, the exact check of the solids catches and names it. The
    same bend kept in plane is clean by the same exact check at the same alphas."""
    from copy import deepcopy

    from linkcad.kit.build import best_stacking, build_kit, model_floor
    from linkcad.kit.clearance import Clearance
    from linkcad.kit.make import make_parts

    tilted = deepcopy(builtin_linkage("cube"))
    tilted.polylines = {}
    _bent(tilted, range(0, 48, 3), 1.5, out_of_plane=True)
    kit = build_kit(tilted, HW, samples=8, workers=2, extend=0)
    assert kit.flagged and "WASHER" in " ".join(kit.messages)
    failed = sorted({f.alpha for f in kit.report.interferences + kit.report.clearance_violations})
    assert failed
    flat = deepcopy(builtin_linkage("cube"))
    flat.polylines = {}
    _bent(flat, range(0, 48, 3), 1.5, out_of_plane=False)
    lo = model_floor(flat, HW)
    model = best_stacking(flat, HW, lo)[0]
    _, meshes = make_parts(model.parts, HW, workers=2)
    alphas = sorted(set(failed) | set(theta_grid(lo, model.alpha_max, 8)[:3]))
    with Clearance(model, flat, meshes, HW.clearance, workers=2) as exact:
        rep = exact.check(alphas)
    assert rep.ok and rep.pairs_checked > 0, (rep.interferences, rep.clearance_violations)


def test_fit_size_is_the_smallest_at_which_the_kit_folds():
    """The sphere with M3 does not fold at 200 mm; the folding size does (kit's parts below
    0.9 of their volume), and a size 5% smaller does not (the search is refined). Within
    1.25x of it, --fit-size takes the smallest size that folds below 0.7 (no optimisation
    needed: the sphere's kit stays symmetric); none within reach keeps the folding size."""
    import linkcad
    from linkcad.cli.kit import fitted_size
    from linkcad.optimize.objective import RESCUE_ABOVE, WELL_REACH

    args = SimpleNamespace(shape_or_mesh="sphere", graph=None, nodes=None, max_valence=4,
                           surface_tol=None, allow_components=False)
    size, folds = fitted_size(args, HW, 200.0)
    assert WELL_REACH == 1.25 and 250 < folds < size <= WELL_REACH * folds
    assert linkcad.folding_size("sphere", HW) == folds

    def folded(s):  # on the built-in graph, which --fit-size keeps
        own = linkcad.api.surface("sphere", s)[1]
        return linkcad.design("sphere", size=s, graph=own).linkage.extra["kit_contraction_ratio"]

    assert folded(folds) < 0.9 <= folded(folds / 1.05)
    assert folded(size) < RESCUE_ABOVE <= folded(size / 1.02)
    assert linkcad.api.fitted_size("sphere", HW, well=RESCUE_ABOVE, reach=1.01) == (folds, folds)
    args.shape_or_mesh = "cube"
    assert fitted_size(args, HW, 200.0) == (200.0, 200.0)  # folds (well) as it is


def test_fit_size_of_a_mesh_counts_every_automatic_graph():
    """A mesh's automatic graph is chosen at the size it is built at, so --fit-size asks
    every candidate graph: the bunny's finer graph at 200 mm folds only at 576 mm, its
    8-node one at about 310 mm; the fitted size is the latter, design there folds, and
    at 0.95 of it no candidate does."""
    import linkcad
    from conftest import shared_mesh

    from linkcad.api import automatic_candidates, folding_size, surface
    from linkcad.optimize.objective import FOLDS_BELOW, folded_at

    path = str(shared_mesh("bunny"))
    size = folding_size(path, HW)
    assert size < 400
    d = linkcad.design(path, size=size, hardware=HW)
    assert d.linkage.extra["kit_contraction_ratio"] < FOLDS_BELOW
    mesh = surface(path, 0.95 * size)[0]
    for _, link in automatic_candidates(mesh, HW):
        r = folded_at(link, HW)
        assert r is None or r >= FOLDS_BELOW


def test_narrow_node_is_staggered_and_the_optimiser_holds_it():
    """An automatic graph on the bird has two units 16 deg apart at a node: no one offset
    clears them (the flat-plate hub needs 26 deg), so the kit staggers them: the two
    hubs of that node clear by the loop oracle on the layers the kit builds, and the
    optimiser's model holds those layers (the kit's own) while the node stays clear."""
    from conftest import shared_mesh

    from linkcad.collision.thick_parts import JointModel
    from linkcad.graph.autograph import propose_graph
    from linkcad.linkage.design import design_linkage
    from linkcad.linkage.hubs import hub_clearance_reference
    from linkcad.linkage.nodes import hub_azimuths, node_track_of_units
    from linkcad.surface.mesh import load_mesh, prepare_mesh

    mesh = prepare_mesh(load_mesh(shared_mesh("bird")), size=450.0)
    lk = design_linkage(mesh, propose_graph(mesh), HW)[0]
    st = stacking(lk, HW)
    assert st.stagger is not None
    k = node_track_of_units(lk)
    tracks = np.unique(k[st.stagger > 0])
    narrowest = []
    for (t, s), (bars, phis) in hub_azimuths(lk, np.ones(lk.n_tracks)).items():
        if t not in tracks:
            continue
        a = np.sort(np.mod(phis, 2 * np.pi))
        narrowest.append(np.degrees(np.diff(np.r_[a, a[0] + 2 * np.pi]).min()))
        ends = lk.bar_ends[bars]
        z = st.z_rows[bars, np.where((ends[:, 0, 0] == t) & (ends[:, 0, 1] == s), 0, 1)]
        assert hub_clearance_reference(phis, np.abs(z), HW) >= HW.clearance - 1e-9
    assert min(narrowest) < 20  # the node one offset cannot clear, and wider ones
    model = JointModel.following(lk, HW)
    assert model.chirality is not None and np.all(np.isfinite(model.held[tracks]))
    held = np.isin(lk.bar_unit, np.flatnonzero(np.isin(k, tracks)))
    assert np.allclose(model.layer_rows(lk)[held], st.z_rows[held])
    rec = model.record(lk)
    assert np.allclose(np.asarray(rec["stagger"])[st.stagger > 0], st.stagger[st.stagger > 0])
    flat = model.stagger.copy()
    model.stagger[:] = 0.0  # the narrow node on one offset: its units meet
    assert model.offsets(lk) is None and model.layer_rows(lk) is None
    model.stagger = flat
    # with offsets up to 25 mm nothing clears the 16 deg node (staggered: 26.5 and 33.5 mm)
    with pytest.raises(LinkcadError, match=r"node \d+ \(track \d+\).*deg apart.*staggered.*"
                       r"neighbours"):
        stacking(lk, HW, max_offset=25.0)


def test_bent_bar_capsules_contain_every_particle():
    """A bent bar of many particles gets few capsules, grown so they still contain it."""
    from linkcad.collision.distance import segment_distance
    from linkcad.kit.envelope import BEND_TOL, simplify_polyline

    t = np.linspace(0, 1, 91)
    q = np.column_stack([100 * t, 3.0 * np.sin(np.pi * t), 0.4 * np.sin(3 * np.pi * t)])
    keep = simplify_polyline(q, BEND_TOL)
    assert keep[0] == 0 and keep[-1] == 90 and len(keep) < 20
    a, b = q[keep[:-1]], q[keep[1:]]
    d = segment_distance(q[:, None], q[:, None], a[None], b[None]).min(axis=1)
    assert d.max() <= BEND_TOL + 1e-12


def test_capsule_points_at_once_equal_each_capsule_posed_alone():
    """The envelope poses every capsule end at once; each is where its own spec puts it
    (bar ends by their bar's motion, joint ends on their endpoint or hinge), on straight
    and bent bars, at alphas across the range."""
    from copy import deepcopy

    from linkcad.kit.envelope import candidate_pairs, kit_capsules, theta_grid
    from linkcad.linkage.motion import bar_motion

    straight = builtin_linkage("cube")
    bent = deepcopy(straight)
    bent.polylines = {}
    _bent(bent, [0, 5, 9], 3.0, out_of_plane=False)
    seen = set()
    for lk in (straight, bent):
        model = build_model(lk, stacking(lk, HW), HW)
        caps = kit_capsules(model, lk, HW)
        alphas = theta_grid(lk.alpha_range[0], model.alpha_max, 5)
        _, P = candidate_pairs(caps, lk, alphas)
        for a, got in zip(alphas, P):
            e, h = lk.endpoints(a), lk.hinges(a)
            M = bar_motion(lk, lk.alpha_range[1], a)
            for i, pair in enumerate(caps.ends):
                for k, (kind, idx, side, off) in enumerate(pair):
                    seen.add(kind)
                    want = M[idx, :3, :3] @ off + M[idx, :3, 3] if kind == "bar" else \
                        (e[idx, (side + 1) // 2] if kind == "endpoint" else h[idx]) + off
                    assert np.allclose(got[i, k], want, rtol=0, atol=1e-9), (kind, i, k, a)
    assert seen == {"bar", "endpoint", "hinge"}


def test_envelope_margin_in_chunks_equals_whole():
    from linkcad.kit.envelope import _margin, candidate_pairs, kit_capsules, theta_grid

    lk = builtin_linkage("cube")
    model = build_model(lk, stacking(lk, HW), HW)
    caps = kit_capsules(model, lk, HW)
    pairs, P = candidate_pairs(caps, lk, theta_grid(lk.alpha_range[0], model.alpha_max, 12))
    whole = _margin(caps, P, pairs, chunk=10 ** 9)
    parts = _margin(caps, P, pairs, chunk=12 * 7)
    assert np.array_equal(whole[0], parts[0]) and np.array_equal(whole[1], parts[1])


def test_hub_label_stays_on_its_boss_and_off_the_others():
    """The ellipsoid's H03 (pins along -x, +x and +-60 deg): the label's flat went through
    another boss and split the hub. It must land on one boss's side, leave one solid and
    cut nothing within a boss radius of any other boss's axis."""
    from linkcad.kit.meshes import to_trimesh
    from linkcad.kit.solids import hub_label_place, hub_solid

    c, s = np.cos(np.radians(60)), np.sin(np.radians(60))
    pins = [[-1, 0, 0], [c, s, 0], [c, -s, 0], [1, 0, 0]]
    r = HW.joint_radius
    params = {"pins": pins, "boss_lengths": [12.0] * 4, "boss_radius": r,
              "pilot_hole": HW.pilot_hole, "pilot_depth": 6.5}
    place = hub_label_place(params, HW)
    assert place is not None
    plain, labelled = hub_solid(params, None, HW), hub_solid(params, "H03", HW)
    assert len(labelled.solids()) == 1 and labelled.is_valid
    assert to_trimesh(labelled).is_watertight
    removed = plain - labelled
    assert 0 < removed.volume < 0.05 * plain.volume
    k = int(np.argmax([np.dot(place[1], p) for p in pins]))  # the labelled boss
    pts = np.array([tuple(v) for v in removed.vertices()])
    for j, q in enumerate(np.asarray(pins, float)):
        if j != k:
            t = np.clip(pts @ q, 0, 12.0)
            assert np.linalg.norm(pts - t[:, None] * q, axis=1).min() >= r - 1e-6


def test_a_label_flat_that_splits_the_hub_moves_to_the_next_side():
    """A hub of a rounded box's kit (bosses 179.14 deg apart): OCC's cut of the first flat
    split it in two (845 + 226 mm^3 where 1,154 mm^3 was), and the kit failed. The label
    goes to the next flat that cuts whole, one the label sheet also counts as engraved."""
    from linkcad.kit.meshes import to_trimesh
    from linkcad.kit.parts import Part
    from linkcad.kit.solids import engraved, hub_label_places, hub_solid

    a = np.radians(180 - 0.86)
    params = {"pins": [[np.cos(a), -np.sin(np.radians(0.86)), 0.0], [-0.044, 0.999, 0.0],
                       [1.0, 0.0, 0.0]], "boss_lengths": [11.8] * 3, "boss_radius": 3.5,
              "pilot_hole": 2.5, "pilot_depth": 6.38}
    bd = pytest.importorskip("build123d")
    plain = hub_solid(params, None, HW)
    (cx, cy, cz), xd, zd, length, _ = next(hub_label_places(params, HW))
    first = plain - bd.Plane(origin=(cx, cy, cz), x_dir=xd, z_dir=zd) * bd.Pos(0, 0, 5) * \
        bd.Box(length, 9, 10)
    assert len(first.solids()) == 2  # (what OCC does with the first flat here)
    labelled = hub_solid(params, "H10", HW)
    assert len(labelled.solids()) == 1 and labelled.is_valid
    assert 0 < plain.volume - labelled.volume < 0.05 * plain.volume
    assert to_trimesh(labelled).is_watertight
    part = Part("H10", "hub", params, 1)
    assert engraved(part, HW)  # (no bag tag: the hub carries it)


def test_triangulation_is_occs_own_as_build123d_reads_it():
    """``triangulation`` (OCC's STL writer) against build123d's ``tessellate`` (each node
    read through Python) on an engraved labelled hub: the same triangles, to float32."""
    from OCP.BRepTools import BRepTools

    from linkcad.kit.meshes import triangulation
    from linkcad.kit.solids import hub_solid

    c, s = np.cos(np.radians(60)), np.sin(np.radians(60))
    params = {"pins": [[-1, 0, 0], [c, s, 0], [c, -s, 0], [1, 0, 0]], "boss_lengths": [12.0] * 4,
              "boss_radius": HW.joint_radius, "pilot_hole": HW.pilot_hole, "pilot_depth": 6.5}
    hub = hub_solid(params, "H03", HW)
    V, F = triangulation(hub, (0.05, 0.2))
    BRepTools.Clean_s(hub.wrapped)
    v, f = hub.tessellate(0.05, 0.2)
    ref = np.array([tuple(p) for p in v])[np.array(f)]  # (m, 3, 3), float64
    assert len(F) == len(ref) > 1000
    # each triangle's corners, in order, within float32 rounding of the reference's
    from scipy.spatial import cKDTree

    d, k = cKDTree(V[F].mean(axis=1)).query(ref.mean(axis=1))
    assert d.max() < 1e-4 and len(np.unique(k)) == len(F)
    for m, t in zip(V[F][k], ref):
        m = np.roll(m, -int(np.argmin(np.linalg.norm(m - t[0], axis=1))), axis=0)
        assert np.allclose(m, t, atol=1e-4)
    # outward: the enclosed volume is the solid's
    vol = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6
    assert vol == pytest.approx(hub.volume, rel=2e-3)


def test_a_hub_with_no_room_gets_a_bag_tag():
    from linkcad.kit.solids import hub_label_place

    params = {"pins": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "boss_lengths": [4.0] * 3,
              "boss_radius": HW.joint_radius, "pilot_hole": HW.pilot_hole, "pilot_depth": 3}
    assert hub_label_place(params, HW) is None  # bosses too short for three characters


def test_bench_kit_meshes_rows_and_their_bugs(monkeypatch, tmp_path):
    """A row whose solids stray >10% from the prediction, or with a leaky part, is a bug,
    and the bench then exits 1."""
    from linkcad.bench import kit_meshes, run

    ok = {"shape": "a", "kit": True, "watertight": True, "predicted": 0.50, "solids": 0.52}
    assert kit_meshes.disagreements(ok) == []
    assert kit_meshes.disagreements(dict(ok, solids=0.60))
    assert kit_meshes.disagreements(dict(ok, watertight=False))
    monkeypatch.setattr(kit_meshes, "bench_kit_meshes",
                        lambda *a, **k: [dict(ok, disagrees=["solids 0.60 vs 0.50"])])
    assert run.run("kit", tmp_path, meshes=True) == 1
    monkeypatch.setattr(kit_meshes, "bench_kit_meshes", lambda *a, **k: [dict(ok, disagrees=[])])
    assert run.run("kit", tmp_path, meshes=True) == 0


@pytest.mark.slow
def test_bench_kit_meshes_row_of_the_cube():
    from linkcad.bench.kit_meshes import disagreements, one

    row = one("cube", "cube", 200.0, samples=4, workers=1)
    assert row["kit"] and row["watertight"] and not disagreements(row), row
    assert row["nodes"] == 8 and row["min_angle_deg"] == pytest.approx(120.0, abs=1e-6)
    assert row["annealed_samples"] == 0 and row["designed"] == row["predicted"]  # as designed


def test_a_bar_longer_than_the_plate_prints_along_its_diagonal():
    # cube.obj's 237 mm bar on a 220 x 220 plate: no kit before, though it fits turned
    from linkcad.kit.plates import plate_turn

    def bar(L, w):
        return np.array([[0, 0], [L, 0], [L, w], [0, w]], float)

    def extents(p, turn):
        c, s = np.cos(turn), np.sin(turn)
        q = p @ np.array([[c, s], [-s, c]])
        return np.ptp(q, axis=0)

    assert plate_turn(bar(100, 20), 220, 220) == 0.0
    assert plate_turn(bar(20, 100), 220, 220) == pytest.approx(np.pi / 2)
    assert plate_turn(bar(20, 100), 220, 50) == pytest.approx(np.pi / 2)
    turn = plate_turn(bar(237, 12), 220, 220)
    assert turn is not None and 0.1 < turn % (np.pi / 2) < 1.47
    assert np.all(extents(bar(237, 12), turn) <= 220 + 1e-9)
    assert plate_turn(bar(300, 12), 220, 220) is None  # the diagonal is 311 mm, the bar's 12 mm wide
    assert plate_turn(bar(237, 12), 200, 100) is None


def test_plates_hold_every_printed_instance_inside_and_apart():
    import trimesh

    from linkcad.kit.plates import PLATE_GAP, pack_plates

    lk = builtin_linkage("cube")
    model = build_model(lk, stacking(lk, HW), HW)
    meshes = {}
    for label, part in model.parts.items():
        if part.printed:  # a stand-in box of the part's own size
            ext = (230.0, 10.0, 5.0) if part.kind == "bar" else (30.0, 30.0, 20.0)
            meshes[label] = trimesh.creation.box(ext)
    kit = SimpleNamespace(model=model, meshes=meshes)
    hw = SimpleNamespace(plate=(220.0, 220.0))
    flat, plates = pack_plates(kit, hw)
    placed = [lab for plate in plates for lab, _, _ in plate]
    assert Counter(placed) == Counter(i.label for i in model.instances
                                      if model.parts[i.label].printed)
    for plate in plates:
        boxes = []
        for lab, x, y in plate:
            m = flat[lab]
            lo, hi = m.bounds[0, :2] + (x, y), m.bounds[1, :2] + (x, y)
            assert np.all(lo >= -1e-9) and np.all(hi <= 220 + 1e-6), (lab, lo, hi)
            boxes.append((lo, hi))
        for i in range(len(boxes)):
            for j in range(i):
                (a0, a1), (b0, b1) = boxes[i], boxes[j]
                assert np.any(a0 >= b1 + PLATE_GAP - 1e-6) or np.any(b0 >= a1 + PLATE_GAP - 1e-6)


def test_a_part_no_plate_holds_fails_the_kit_before_its_clearance_proof(monkeypatch):
    """The cube's bars on an 80 x 80 mm plate: the kit stops, naming the part and the plate,
    as soon as its parts are made; the proof (minutes on a large kit) does not run."""
    from dataclasses import replace

    from linkcad.kit import build
    from linkcad.kit.clearance import Clearance

    def no_proof(*a, **k):
        raise AssertionError("the clearance proof ran for a kit that cannot be printed")

    monkeypatch.setattr(Clearance, "__init__", no_proof)
    small = replace(HW, plate=(80.0, 80.0))
    with pytest.raises(LinkcadError, match=r"fits the 80 x 80 mm build plate at no turn") as e:
        build.build_kit(builtin_linkage("cube"), small, samples=4, workers=1, extend=0)
    assert e.value.item.startswith("B")


def test_parts_made_once_equal_the_parts_built_whole(tmp_path, monkeypatch):
    """The kit builds each printed part once, meshes it for the check and engraves it
    (kit.make), here and in worker processes: the same solids as building each
    whole, engraved, and the same check meshes."""
    from linkcad.kit.make import make_parts
    from linkcad.kit.meshes import check_mesh
    from linkcad.kit.solids import part_solid

    lk = builtin_linkage("cube")
    model = build_model(lk, stacking(lk, HW), HW)
    kinds = {}
    for label, part in model.parts.items():
        kinds.setdefault((part.kind, "crank" in part.params), label)
    parts = {k: model.parts[k] for k in kinds.values()}
    assert {"bar", "hub", "washer"} <= {k for k, _ in kinds}
    here = make_parts(parts, HW)
    there = make_parts(parts, HW, workers=2)
    for label, part in parts.items():
        whole = part_solid(part, HW, engraved=True)
        for solids, meshes in (here, there):
            got = solids[label]
            assert got.label == label
            assert got.volume == pytest.approx(whole.volume, rel=1e-9)
            assert np.allclose(tuple(got.bounding_box().min), tuple(whole.bounding_box().min))
            ref = check_mesh(part, HW)
            assert meshes[label].volume == pytest.approx(ref.volume, rel=1e-9)
    bar = next(k for (kind, _), k in kinds.items() if kind == "bar")
    assert here[0][bar].volume < here[1][bar].volume - 0.1  # engraved, checked unengraved
    # and their files, written here and in worker processes: the same STL bytes, and the
    # same STEP entities with numbers equal to 1e-12 (a BRep round trip, as the workers
    # get the solids, can turn 0 into 3e-33) but for the header's time stamp
    import re

    from linkcad.kit.export import write_parts

    from linkcad.kit import export

    kit = SimpleNamespace(solids=here[0])
    a, b = tmp_path / "here", tmp_path / "there"
    paths = write_parts(kit, a, 1)
    monkeypatch.setattr(export, "WRITE_IN_WORKERS_FROM", 2)  # (a large kit's way)
    assert write_parts(kit, b, 2) == paths and set(paths) == set(parts)
    for step, stl in paths.values():
        assert (a / stl).read_bytes() == (b / stl).read_bytes() and (a / stl).stat().st_size
        num = r"-?\d+\.\d*(?:E[-+]?\d+)?"
        text = [[ln for ln in (d / step).read_text().splitlines() if "FILE_NAME" not in ln]
                for d in (a, b)]
        assert [re.sub(num, "#", ln) for ln in text[0]] == \
            [re.sub(num, "#", ln) for ln in text[1]] and len(text[0]) > 50
        x, y = ([float(v) for ln in t for v in re.findall(num, ln)] for t in text)
        assert np.allclose(x, y, rtol=0, atol=1e-12)


def test_bent_bars_may_be_claimed_below_the_straight_range():
    """The bend goes on below alpha_min, where a joint blocks its unit's other straight
    bar, down to where the unit's endpoint joints meet; the kit's claim and walk must
    be allowed as far, or a bend's gain never reaches the kit (an optimised bunny at
    400 mm was bent to 0.6293 and its kit stopped at alpha_min, 0.6339)."""
    from copy import deepcopy

    from linkcad.kit.build import model_floor, range_floor
    from linkcad.linkage.mechanics import joint_limit

    lk = deepcopy(builtin_linkage("torus"))
    lk.polylines = {}
    assert range_floor(lk, HW) == float(lk.alpha_range[0])  # straight bars: alpha_min
    _bent(lk, [0], 1.0, False)
    low = joint_limit(lk, HW)
    assert low < lk.alpha_range[0] - 0.02
    assert range_floor(lk, HW) == pytest.approx(low)
    # the bars' own first collision still ends it (the cube's, 0.359, below alpha_min)
    assert model_floor(lk, HW) == pytest.approx(model_floor(lk))  # (the torus's: 0.7256)
    cube = deepcopy(builtin_linkage("cube"))
    cube.polylines = {}
    _bent(cube, [0], 1.0, False)
    assert model_floor(cube) == float(cube.alpha_range[0])
    assert model_floor(cube, HW) < model_floor(cube) - 0.01


def test_a_mesh_fitted_far_past_the_base_size_hears_of_thickening(monkeypatch, capsys):
    """``build MESH`` with no size fits the surface as it is (a dog on thin legs: 991 mm),
    and says that a smaller --size designs on a thickened surface (at 400 mm the same dog
    builds thickened 7 mm, 0.565 by the solids); a built-in shape, a size near the base,
    --thicken 0 or a given graph do not hear it."""
    from linkcad.cli import common, kit
    from linkcad.cli.main import main

    def stop(args):  # (the design is not what this asks about)
        raise LinkcadError("stopped after sizing", item="test", fix="none needed")

    monkeypatch.setattr(common, "run_design", stop)
    for spec, fitted, extra, said in (("dog.obj", 991.0, [], True), ("dog.obj", 300.0, [], False),
                                      ("dog.obj", 991.0, ["--thicken", "0"], False),
                                      ("sphere", 991.0, [], False)):
        monkeypatch.setattr(kit, "fitted_size", lambda args, hw, base, f=fitted: (f, f))
        assert main(["build", spec, *extra]) == 2
        err = capsys.readouterr().err
        assert f"size: {fitted:.0f} mm, the smallest from 200 mm" in err
        assert ("designs on the surface offset outwards" in err) == said, (spec, fitted, extra)


def test_a_finely_bent_cranked_bar_is_one_watertight_solid():
    """A cranked bar bent in its plane as `linkcad deform` writes it (a point a particle,
    77 here): its outline is made from the points it bends at, not a slot per particle,
    whose union OCC meshed into no closed solid (a mug's kit at 400 mm, "NotManifold")."""
    from copy import deepcopy

    from linkcad.kit.meshes import to_trimesh
    from linkcad.kit.solids import part_solid

    lk = deepcopy(builtin_linkage("cube"))
    lk.polylines = {}
    model = build_model(lk, stacking(lk, HW), HW)
    cranked = [i.moves_with["bar"] for i in model.instances
               if "bar" in i.moves_with and model.parts[i.label].params.get("crank")]
    assert cranked
    b = cranked[0]
    _bent(lk, [b], 0.8, False, points=39)
    model = build_model(lk, stacking(lk, HW), HW)
    part = next(model.parts[i.label] for i in model.instances if i.moves_with.get("bar") == b)
    assert part.params.get("crank") and len(part.params["polyline"]) == 77
    mesh = to_trimesh(part_solid(part, HW, engraved=True))
    assert mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
