"""Thickening a surface (linkcad.surface.thicken) against Steiner's formula, and a mesh
with limbs too thin for the hardware getting a design on its thickened surface."""

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from linkcad.cli.main import main
from linkcad.errors import LinkcadError
from linkcad.surface.mesh import prepare_mesh
from linkcad.surface.thicken import offset_surface, thickened

SHARED = Path(__file__).resolve().parents[2] / "shared" / "meshes"


@pytest.mark.parametrize("extents, r", [((40.0, 30.0, 20.0), 5.0), ((100.0, 8.0, 8.0), 6.0)])
def test_offset_of_a_box_has_steiners_volume_and_reach(extents, r):
    """The parallel body of a box: V = abc + 2r(ab + bc + ca) + pi r^2 (a + b + c)
    + 4/3 pi r^3; the ball's facets keep it a little inside (1.5% here)."""
    a, b, c = extents
    box = trimesh.creation.box(extents)
    out = offset_surface(box, r)
    assert out.is_watertight and out.is_volume
    steiner = a * b * c + 2 * r * (a * b + b * c + c * a) + np.pi * r ** 2 * (a + b + c) \
        + 4 / 3 * np.pi * r ** 3
    assert 0.97 * steiner < out.volume <= steiner * (1 + 1e-9)
    assert np.ptp(out.vertices, axis=0) == pytest.approx(np.array(extents) + 2 * r, abs=1e-6)
    # every point of the offset lies within r of the box, and no further
    d = np.linalg.norm(np.maximum(np.abs(out.vertices) - np.array(extents) / 2, 0), axis=1)
    assert d.max() <= r + 1e-6 and d.min() >= 0.95 * r


def test_thickened_keeps_the_size_and_fills_a_thin_limb():
    rod = prepare_mesh(trimesh.creation.box((400.0, 16.0, 16.0)), size=400)
    fat = thickened(rod, 12.0)
    assert fat.is_watertight
    ext = np.ptp(fat.vertices, axis=0)
    assert ext.max() == pytest.approx(400.0)
    # scaled to 376 then grown 12 mm each side: 16 * 376 / 400 + 24
    assert ext[1] == pytest.approx(16 * 376 / 400 + 24, abs=0.05)
    with pytest.raises(LinkcadError, match="--thicken"):
        thickened(rod, 0.0)
    with pytest.raises(LinkcadError, match="--thicken"):
        thickened(rod, 150.0)


def test_one_process_offsets_a_surface_once(monkeypatch):
    """``build`` loads the thickened surface once per stage: the second load is the first
    offset's copy (a copy: changing it changes nothing kept), another radius or another
    mesh is offset afresh."""
    from linkcad.surface import thicken

    calls = []
    real = thicken.offset_surface
    monkeypatch.setattr(thicken, "offset_surface", lambda m, r, **kw: calls.append(r) or
                        real(m, r, **kw))
    monkeypatch.setattr(thicken, "_OFFSETS", {})
    rod = prepare_mesh(trimesh.creation.box((400.0, 16.0, 16.0)), size=400)
    a = thickened(rod, 12.0)
    a.apply_translation([5.0, 0.0, 0.0])
    b = thickened(rod.copy(), 12.0)
    assert calls == [12.0]
    assert np.ptp(b.vertices, axis=0).max() == pytest.approx(400.0)
    assert b.bounds[0, 0] == pytest.approx(a.bounds[0, 0] - 5.0)
    thickened(rod, 10.0)
    other = rod.copy()
    other.apply_scale([1.0, 1.2, 1.0])
    thickened(other, 12.0)
    assert calls == [12.0, 10.0, 12.0]


def test_an_open_surface_is_refused_with_its_fix():
    box = trimesh.creation.box((10.0, 10.0, 10.0))
    box.update_faces(np.arange(len(box.faces)) != 0)
    with pytest.raises(LinkcadError, match="close the mesh"):
        offset_surface(box, 1.0)


def jack(path, arm=16.0, size=400.0):
    """Three thin orthogonal bars through the origin: limbs too thin for M3 at 400 mm."""
    import manifold3d as m3

    bars = [m3.Manifold.cube([size, arm, arm], center=True),
            m3.Manifold.cube([arm, size * 0.6, arm], center=True),
            m3.Manifold.cube([arm, arm, size * 0.6], center=True)]
    m = m3.Manifold.batch_boolean(bars, m3.OpType.Add).refine_to_length(arm / 2).to_mesh()
    mesh = trimesh.Trimesh(m.vert_properties[:, :3], m.tri_verts)  # vertices for the nodes
    mesh.export(path)
    return path


def test_explicit_thicken_is_recorded_and_rebuilt(tmp_path, capsys):
    from linkcad.runs import load_surface

    path = jack(tmp_path / "jack.obj", arm=40.0)
    run = tmp_path / "run"
    assert main(["design", str(path), "--size", "400", "--thicken", "10", "--hardware", "none",
                 "--nodes", "12", "-o", str(run), "--no-report"]) == 0
    g = json.loads((run / "graph.json").read_text())
    assert g["thicken"] == 10.0
    again = load_surface(run / "graph.json")
    assert np.ptp(again.vertices, axis=0).max() == pytest.approx(400.0)
    # the nodes lie on the thickened surface, not the thin one
    d = np.abs(trimesh.proximity.signed_distance(again, np.asarray(g["nodes"])))
    assert d.max() < 1e-3 * 400
    # the editor opens it on the same surface and saves the offset with the graph
    from linkcad.cli.edit import open_editor

    class Args:
        target, graph, output, hardware, size, max_valence, nodes = str(run), None, None, \
            "none", 400.0, 4, None

    ed, save = open_editor(Args)
    assert ed.graph().meta["thicken"] == 10.0
    assert ed.mesh.volume == pytest.approx(again.volume, rel=1e-9)
    from linkcad.report.page import write_report

    page = write_report(run)[0].read_text()
    assert "offset outwards by 10 mm" in page
    assert main(["design", "cube", "--thicken", "5", "-o", str(tmp_path / "c")]) == 2
    assert "--thicken: a built-in shape is not thickened" in capsys.readouterr().err


def test_a_run_keeps_its_thickened_surface_for_later_commands(tmp_path, monkeypatch):
    """The design stage writes the offset surface beside graph.json (thickened.npz): a
    later command (a new process: nothing kept in memory) reads it instead of offsetting
    again, and the same surface comes back, exactly. Another offset, another mesh file
    or a damaged file is not that surface: it is offset afresh."""
    import linkcad
    from linkcad.runs import load_surface
    from linkcad.surface import thicken

    path = jack(tmp_path / "jack.obj", arm=40.0)
    run = tmp_path / "run"
    assert main(["design", str(path), "--size", "400", "--thicken", "10", "--hardware", "none",
                 "--nodes", "12", "-o", str(run), "--no-report"]) == 0
    assert (run / thicken.KEPT_FILE).is_file()
    designed = load_surface(run / "graph.json")
    calls = []
    real = thicken.offset_surface
    monkeypatch.setattr(thicken, "offset_surface", lambda m, r, **kw: calls.append(r) or
                        real(m, r, **kw))
    monkeypatch.setattr(thicken, "_OFFSETS", {})  # (a new process)
    again = load_surface(run / "graph.json")
    assert calls == []
    assert np.array_equal(again.vertices, designed.vertices)
    assert np.array_equal(again.faces, designed.faces) and again.is_watertight
    d = linkcad.load_design(run)  # the API's design keeps the offset when saved again
    d.save(tmp_path / "copy")
    assert json.loads((tmp_path / "copy" / "graph.json").read_text())["thicken"] == 10.0
    assert load_surface(tmp_path / "copy" / "graph.json").volume == pytest.approx(again.volume)
    assert calls == []
    g = json.loads((run / "graph.json").read_text())
    g["thicken"] = 12.0
    (run / "graph.json").write_text(json.dumps(g))
    assert np.ptp(load_surface(run / "graph.json").vertices, axis=0).max() == \
        pytest.approx(400.0)
    assert calls == [12.0]
    g["thicken"] = 10.0
    (run / "graph.json").write_text(json.dumps(g))
    (run / thicken.KEPT_FILE).write_bytes(b"not an npz")
    monkeypatch.setattr(thicken, "_OFFSETS", {})
    assert load_surface(run / "graph.json").volume == pytest.approx(again.volume, rel=1e-9)
    assert calls == [12.0, 10.0]


@pytest.mark.slow
def test_a_mesh_with_limbs_too_thin_for_the_joints_is_designed_thickened(tmp_path, capsys):
    """A jack of 16 mm bars at 400 mm: no automatic graph's kit comes near folding with M3
    on it; the design goes on the surface offset by the least step that brings one within
    RESCUE_SCALE, and says so. ``thicken=0`` keeps the thin surface."""
    from linkcad.api import hardware_preset, surface, surface_and_graph
    from linkcad.optimize.graphs import RESCUE_SCALE, graph_choice, thicken_steps

    hw = hardware_preset("m3")
    path = jack(tmp_path / "jack.obj")
    with pytest.warns(UserWarning, match="offset outwards by"):  # (only when the thin fails)
        fat, meta, graph, _ = surface_and_graph(path, 400, hw)
    r = meta["thicken"]
    assert r in thicken_steps(hw)
    assert np.ptp(fat.vertices, axis=0).max() == pytest.approx(400.0)
    assert graph_choice(fat, hw)[2] <= RESCUE_SCALE
    thin = surface(path, 400)[0]
    assert all(graph_choice(thickened(thin, s), hw)[2] is None
               for s in thicken_steps(hw) if s < r)  # the least step that does
    # --thicken 0 keeps the surface: nothing offset, nothing recorded
    mesh, _, meta = surface(path, 400, thicken=0)
    assert "thicken" not in meta and mesh.volume == pytest.approx(thin.volume)


@pytest.mark.slow
@pytest.mark.skipif(not (SHARED / "octopus.obj").is_file(), reason="needs ../shared/meshes")
def test_the_octopus_at_400_mm_is_designed_on_a_thickened_surface(tmp_path, capsys):
    run = tmp_path / "oct"
    assert main(["design", str(SHARED / "octopus.obj"), "--size", "400", "-o", str(run),
                 "--no-report"]) == 0
    assert "offset outwards by 14 mm" in capsys.readouterr().err
    assert json.loads((run / "graph.json").read_text())["thicken"] == 14.0


def boxes(extents_list, path):
    """Separate closed boxes (centred) in one file, as a modeller exports overlapping
    shells."""
    parts = [trimesh.creation.box(e) for e in extents_list]
    trimesh.util.concatenate(parts).export(path)
    return path


def test_overlapping_closed_shells_are_joined_into_their_union(tmp_path, capsys):
    """Three bars through one another, exported as three shells (a character's limbs
    through its body): prepared as their union, whose volume inclusion-exclusion gives,
    w^2 (L1 + L2 + L3) - 2 w^3; shells apart are still refused."""
    from linkcad.surface.mesh import load_mesh

    L, w = (200.0, 120.0, 120.0), 30.0
    path = boxes([(L[0], w, w), (w, L[1], w), (w, w, L[2])], tmp_path / "jack.stl")
    with pytest.warns(UserWarning, match="joined 3 overlapping closed surfaces into 1"):
        mesh = prepare_mesh(load_mesh(path), size=200.0)
    assert mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
    assert mesh.volume == pytest.approx(w ** 2 * sum(L) - 2 * w ** 3, rel=1e-9)
    apart = trimesh.util.concatenate([trimesh.creation.box((10, 10, 10)),
                                      trimesh.creation.box((10, 10, 10)).apply_translation(
                                          [30, 0, 0])])
    with pytest.raises(LinkcadError, match="not one connected surface: 2 parts"):
        prepare_mesh(apart, size=200.0)


def test_thicken_option_takes_auto_a_length_or_zero():
    import argparse

    from linkcad.cli.common import thicken_option

    assert thicken_option("auto") == "auto" and thicken_option("0") == 0.0
    assert thicken_option("12.5") == 12.5
    for bad in ("-1", "nan", "x"):
        with pytest.raises(argparse.ArgumentTypeError):
            thicken_option(bad)
