"""Bad input gets a clear message naming the item; the CLI runs every built-in."""

import json

import numpy as np
import pytest
from conftest import BUILTINS

from linkcad.cli.main import main
from linkcad.errors import LinkcadError
from linkcad.files import write_json
from linkcad.graph.model import LinkageGraph, read_graph, validate_graph
from linkcad.graph.shapes import builtin_shape
from linkcad.linkage.model import read_linkage


def graph(edges, nodes=None):
    nodes = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 0]], float) if nodes is None else nodes
    return LinkageGraph(nodes, edges)


@pytest.mark.parametrize("edges, words", [
    ([[0, 0], [0, 1]], "edges[0]: [0, 0] joins node 0 to itself"),
    ([[0, 1], [1, 0], [1, 2], [2, 3]], "edges[1]: [1, 0] duplicates edges[0]"),
    ([[0, 1], [1, 7], [2, 3]], "edges[1]: node 7 does not exist"),
    ([[0, 1], [2, 3]], "not connected: 2 components"),
    ([[0, 1], [1, 2]], "nodes[3]: node has no edges"),
])
def test_bad_graph_messages(edges, words):
    with pytest.raises(LinkcadError, match=None) as err:
        validate_graph(graph(edges), source="g.json")
    assert words in str(err.value) and "g.json" in str(err.value)


def test_zero_length_and_valence():
    nodes = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0]], float)
    with pytest.raises(LinkcadError, match=r"edges\[0\]: nodes 0 and 1 coincide"):
        validate_graph(graph([[0, 1], [1, 2]], nodes))
    star = LinkageGraph(np.eye(3).tolist() + [[0, 0, 0], [2, 2, 2], [-1, 0, 0]],
                        [[3, 0], [3, 1], [3, 2], [3, 4], [3, 5]])
    with pytest.raises(LinkcadError, match=r"nodes\[3\]: valence 5 > max valence 4"):
        validate_graph(star)


def test_off_surface_refused_and_near_projected():
    mesh, g = builtin_shape("sphere")
    far = g.nodes.copy()
    far[4] *= 1.2
    with pytest.raises(LinkcadError, match=r"nodes\[4\]: .* mm from the surface"):
        validate_graph(LinkageGraph(far, g.edges), mesh)
    near = g.nodes.copy()
    near[4] *= 1.01
    with pytest.warns(UserWarning, match="projected 1 node"):
        out = validate_graph(LinkageGraph(near, g.edges), mesh)
    assert abs(np.linalg.norm(out.nodes[4]) - 100) < 0.2


def test_wrong_format_and_missing_key(tmp_path):
    p = tmp_path / "linkage.json"
    write_json(p, {"format": "other/1"})
    with pytest.raises(LinkcadError, match="'format' must be 'linkcad.linkage/1'"):
        read_linkage(p)
    mesh, g = builtin_shape("cube")
    from linkcad.linkage.design import design_linkage

    data = design_linkage(mesh, g, None)[0].to_dict()
    del data["hinges"]
    write_json(p, data)
    with pytest.raises(LinkcadError, match="missing key 'hinges'"):
        read_linkage(p)
    q = tmp_path / "graph.json"
    q.write_text('{"format": "linkcad.graph/1", "nodes": [[0,0,0]]')
    with pytest.raises(LinkcadError, match="not valid JSON"):
        read_graph(q)
    write_json(q, {"format": "linkcad.graph/1", "nodes": [[0, 0, 0]]})
    with pytest.raises(LinkcadError, match="missing key 'edges'"):
        read_graph(q)


def test_graph_round_trip(tmp_path):
    _, g = builtin_shape("torus")
    write_json(tmp_path / "g.json", g.to_dict())
    back = read_graph(tmp_path / "g.json")
    assert np.array_equal(back.nodes, g.nodes) and np.array_equal(back.edges, g.edges)
    assert back.to_dict() == g.to_dict()


def test_hardware_too_big_names_the_size(tmp_path, capsys):
    rc = main(["design", "torus", "--size", "120", "-o", str(tmp_path / "t")])
    err = capsys.readouterr().err
    assert rc == 2 and "--size" in err and "Traceback" not in err
    assert not (tmp_path / "t").exists()  # nothing half-written


def test_a_run_keeps_the_hardware_file_it_was_designed_with(tmp_path):
    """A preset from a file, named as no built-in preset is: the run records its sizes,
    so its later stages (optimise, kit, deform) use them after the file is gone."""
    from linkcad.api import load_design as api_load
    from linkcad.cli.common import run_hardware
    from linkcad.presets import load_hardware, templates_dir, to_toml
    from linkcad.runs import load_design

    text = (templates_dir() / "hardware" / "m3.toml").read_text()
    path = tmp_path / "mine.toml"
    path.write_text(text.replace('name = "m3"', 'name = "mine"').replace(
        "width = 6.0 ", "width = 6.6 "))
    hw = load_hardware(str(path))
    assert hw.name == "mine" and hw.bar_width == 6.6
    again = tmp_path / "again.toml"  # what the editor hands the optimiser
    again.write_text(to_toml(hw))
    assert load_hardware(str(again)) == hw
    assert main(["design", "cube", "--hardware", str(path), "--no-report",
                 "-o", str(tmp_path / "run")]) == 0
    path.unlink()
    assert run_hardware(tmp_path / "run") == hw
    assert load_design(tmp_path / "run")[3] == hw
    assert api_load(tmp_path / "run").hardware == hw
    assert run_hardware(tmp_path / "run", "m3") == load_hardware("m3")
    spec = json.loads((tmp_path / "run" / "linkage.json").read_text())
    spec["hardware_spec"]["bar"]["width"] = 1.0  # narrower than its hole: refused, named
    (tmp_path / "run" / "linkage.json").write_text(json.dumps(spec))
    with pytest.raises(LinkcadError, match=r"hardware_spec.*\[bar\] width"):
        run_hardware(tmp_path / "run")


def test_mesh_errors(tmp_path, capsys):
    assert main(["design", str(tmp_path / "missing.obj")]) == 2
    assert "file not found" in capsys.readouterr().err
    assert main(["design", str(tmp_path)]) == 2
    assert f"{tmp_path}: is a folder, not a mesh file (fix: " in capsys.readouterr().err
    bad = tmp_path / "two.obj"
    import trimesh

    a = trimesh.creation.box()
    b = trimesh.creation.box()
    b.apply_translation([5, 0, 0])
    trimesh.util.concatenate([a, b]).export(bad)
    assert main(["design", str(bad)]) == 2
    assert "not one connected surface" in capsys.readouterr().err


def test_a_small_loose_part_is_dropped_with_a_word():
    """A body with a tail modelled apart (2% of the area, not touching): the body is
    kept, and the warning says how much was dropped; two parts of a size are refused
    (above)."""
    import trimesh

    from linkcad.surface.mesh import prepare_mesh

    body = trimesh.creation.icosphere(3, radius=1.0)
    tail = trimesh.creation.icosphere(2, radius=0.14).apply_translation([1.5, 0, 0])
    both = trimesh.util.concatenate([body, tail])
    with pytest.warns(UserWarning, match=r"kept the largest \(98\.[0-9]% of the area\), dropped"):
        mesh = prepare_mesh(both, size=200.0)
    assert len(mesh.faces) == len(body.faces)


@pytest.mark.parametrize("name", BUILTINS)
def test_gallery_design(name, tmp_path, capsys):
    """Every built-in shape runs end to end through the CLI."""
    out = tmp_path / name
    assert main(["design", name, "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "scissor units" in text and "contraction ratio" in text
    link = read_linkage(out / "linkage.json")
    assert link.extra["contraction_ratio"] > 0
    assert read_graph(out / "graph.json").meta["shape"] == name


def test_auto_graph_on_shared_mesh(tmp_path):
    from conftest import shared_mesh

    path = shared_mesh("bunny")
    assert main(["graph", str(path), "--nodes", "27", "-o", str(tmp_path / "g.json")]) == 0
    g = read_graph(tmp_path / "g.json")
    assert len(g.nodes) == 27 and g.valence.max() <= 4 and g.components().max() == 0
    assert main(["design", str(path), "--graph", str(tmp_path / "g.json"), "--hardware", "none",
                 "-o", str(tmp_path / "run")]) == 0
    data = json.loads((tmp_path / "run" / "linkage.json").read_text())
    assert data["coplanarity_residual"] <= 1e-9 * 200


def test_automatic_graph_on_bob_has_hubs_that_stack_and_folds():
    # bob at 400 mm with M3: the 30-node graph had a node 1.3 deg wide (no hub at any
    # size), so the design must pick one whose hubs stack; with straight bars none
    # folded here (from 650 mm), with cranked ones it folds
    import warnings

    import linkcad
    from conftest import shared_mesh
    from linkcad.linkage.hubs import hub_min_angle
    from linkcad.linkage.nodes import hub_gaps, node_units
    from linkcad.presets import load_hardware

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "does not fold" warning
        d = linkcad.design(str(shared_mesh("bob")), size=400, hardware="m3")
    gaps = np.degrees(hub_gaps(d.linkage, node_units(d.linkage)))
    assert gaps.min() >= hub_min_angle(load_hardware("m3"), margin=0.0)
    assert d.linkage.extra["kit_contraction_ratio"] < 0.9


def test_auto_graph_joins_groups_the_surface_leaves_apart():
    # bird, 15 nodes: every straight edge from one group of nodes to the rest left the
    # surface by more than a quarter of its length ("could not connect 15 nodes (2
    # groups left)"); the pairs that leave it least now join them
    from conftest import shared_mesh

    from linkcad.graph.autograph import BRIDGE_GAP, graph_with_nodes
    from linkcad.surface.mesh import load_mesh, prepare_mesh, project

    mesh = prepare_mesh(load_mesh(shared_mesh("bird")), size=400.0)
    g = graph_with_nodes(mesh, 15, min_angle=26.0)
    assert len(g.nodes) == 15 and g.components().max() == 0 and g.valence.max() <= 4
    a, b = g.nodes[g.edges[:, 0]], g.nodes[g.edges[:, 1]]
    t = np.linspace(0.1, 0.9, 9)
    seg = a[:, None] + t[None, :, None] * (b - a)[:, None]
    gap = project(mesh, seg.reshape(-1, 3))[1].reshape(len(a), -1).max(axis=1)
    ratio = gap / np.linalg.norm(b - a, axis=1)
    assert (ratio > 0.25).any()  # a bridge was needed (else this test tests nothing)
    assert ratio.max() <= BRIDGE_GAP * 0.25 + 1e-9
    assert (ratio > 0.25).sum() < len(g.nodes) // 3  # bridges only, not the graph
    from linkcad.graph.autograph import crowded_pairs
    from linkcad.surface.mesh import surface_normals

    bridge = set(np.flatnonzero(ratio > 0.25).tolist())  # none makes a node too narrow
    crowded = crowded_pairs(g.nodes, g.edges, surface_normals(mesh, g.nodes), 26.0)
    assert not any(bridge & set(pair) for pair in crowded)


def test_builtin_graph_that_does_not_fold_at_the_size_gives_way():
    # the built-in ellipsoid's 30-node graph does not fold at 400 mm with M3 (its arms are
    # too short); an automatic graph does, and the design says so
    import linkcad
    from linkcad.errors import LinkcadWarning

    with pytest.warns(LinkcadWarning, match="built-in graph's kit would not fold at 400 mm"):
        d = linkcad.design("ellipsoid", size=400, hardware="m3")
    assert len(d.graph.nodes) < 30
    assert d.linkage.extra["kit_contraction_ratio"] < 0.75
    asked = linkcad.design("ellipsoid", size=400, hardware="m3", nodes=12)
    assert len(asked.graph.nodes) == 12  # --nodes on a built-in shape: what was asked
    own = linkcad.api.surface("ellipsoid", 400)[1]
    with pytest.warns(LinkcadWarning, match="design at --size"):  # asked for: kept
        kept = linkcad.design("ellipsoid", size=400, hardware="m3", graph=own)
    assert len(kept.graph.nodes) == 30


def test_builtin_torus_takes_its_grid_that_folds():
    # the built-in torus's 6 x 4 grid does not fold at 400 mm with M3 (its parts meet as it
    # opens); its 7 x 3 grid does: design takes that, on the same surface, and says so
    import linkcad
    from linkcad.errors import LinkcadWarning
    from linkcad.graph.shapes import builtin_alternatives
    from linkcad.optimize.objective import FOLDS_BELOW

    with pytest.warns(LinkcadWarning, match=r"using the torus's 7 x 3 grid \(21 nodes\)"):
        d = linkcad.design("torus", size=400, hardware="m3")
    assert len(d.graph.nodes) == 21 and len(d.graph.edges) == 38
    assert d.linkage.extra["kit_contraction_ratio"] < FOLDS_BELOW
    assert d.mesh.nearest.on_surface(d.graph.nodes)[1].max() < 0.5  # mm: on the torus
    own = linkcad.api.surface("torus", 400)[1]
    assert len(own.nodes) == 24
    assert {g.meta["grid"][0] * g.meta["grid"][1] for _, g in builtin_alternatives("torus")} \
        >= {21, 32}
    assert builtin_alternatives("sphere") == []


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".off", ".glb"])
def test_every_mesh_format_loads_and_scales(tmp_path, suffix):
    import trimesh

    from linkcad.surface.mesh import load_mesh, prepare_mesh

    src = trimesh.creation.icosphere(subdivisions=2, radius=3.0)
    path = tmp_path / f"ball{suffix}"
    src.export(path)
    mesh = prepare_mesh(load_mesh(path), size=150.0, source=str(path))
    assert np.isclose(mesh.extents.max(), 150.0)
    assert len(mesh.faces) == len(src.faces)
    assert np.allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-9)


def test_degenerate_faces_repaired_with_warning(tmp_path):
    import warnings

    import trimesh

    from linkcad.errors import LinkcadWarning
    from linkcad.surface.mesh import load_mesh, prepare_mesh

    src = trimesh.creation.icosphere(subdivisions=2)
    v, f = src.vertices, src.faces
    bad = np.vstack([f, [[0, 0, 1], [2, 3, 3]], f[:4]])  # two zero-area, four duplicates
    path = tmp_path / "bad.obj"
    trimesh.Trimesh(v, bad, process=False).export(path)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        mesh = prepare_mesh(load_mesh(path), size=100.0, source=str(path))
    text = " ".join(str(w.message) for w in rec if issubclass(w.category, LinkcadWarning))
    assert "degenerate" in text and "duplicate" in text
    assert len(mesh.faces) == len(f) and mesh.is_watertight


@pytest.mark.parametrize("name", ["bunny", "bird", "whale", "bob", "octopus"])
def test_auto_graph_units_never_start_in_one_plane(name):
    """No two edges leave a node within 15 deg around its track, so no bars meet as soon
    as the linkage folds (measured before: whale, bunny, bird, bob, octopus did)."""
    from conftest import shared_mesh

    from linkcad.collision.detector import earliest_collision
    from linkcad.graph.autograph import crowded_pairs, propose_graph
    from linkcad.linkage.design import design_linkage
    from linkcad.surface.mesh import load_mesh, prepare_mesh

    mesh = prepare_mesh(load_mesh(shared_mesh(name)), size=200.0)
    graph = propose_graph(mesh)
    link, graph = design_linkage(mesh, graph, None)
    node_n = link.n[:len(graph.nodes)]
    from linkcad.graph.model import LinkageGraph

    for pair in crowded_pairs(graph.nodes, graph.edges, node_n):  # only bridges may stay
        for e in pair:
            rest = LinkageGraph(graph.nodes, np.delete(graph.edges, e, axis=0))
            assert rest.components().max() > 0 or (rest.valence == 0).any(), (name, pair)
    alpha, _ = earliest_collision(link)
    assert alpha is None or alpha < 1 - 1e-6


def test_a_files_warning_is_said_once_per_run(tmp_path, capsys):
    """``build`` reloads the mesh through the run's relative path: the same warning about
    the same file, however spelt, is printed once; another warning still is."""
    from linkcad.cli.main import warning_printer
    from linkcad.errors import LinkcadWarning

    mesh = tmp_path / "m.obj"
    mesh.write_text("")
    (tmp_path / "run").mkdir()
    show = warning_printer()
    for src in (str(mesh), str(tmp_path / "run" / ".." / "m.obj"), str(mesh)):
        show(LinkcadWarning(f"{src}: the surface is open"), LinkcadWarning, "", 0)
    show(LinkcadWarning(f"{mesh}: 2 duplicate faces"), LinkcadWarning, "", 0)
    err = capsys.readouterr().err.splitlines()
    assert err == [f"linkcad: warning: {mesh}: the surface is open",
                   f"linkcad: warning: {mesh}: 2 duplicate faces"]


def test_a_mesh_with_nan_vertices_gets_one_line_with_a_fix(tmp_path, capsys):
    """A vertex with NaN coordinates: one line naming the file, the count and the fix."""
    from linkcad.cli.main import main

    mesh = tmp_path / "nan.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n")
    assert main(["design", str(mesh), "-o", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"linkcad: error: {mesh}: 1 of ")
    assert "NaN or infinite" in err[0] and "(fix: repair or re-export the mesh)" in err[0]
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("text", ["v 1 2\nf 1 2 3 4 5\nxyz\n", "v 0 0 0\nf 1 2 3\n"])
def test_a_corrupt_mesh_file_gets_one_line_with_a_fix(tmp_path, capsys, text):
    """A truncated OBJ (trimesh's own error, whatever its type) is one line with the
    file, the problem and the fix; nothing is written."""
    from linkcad.cli.main import main

    mesh = tmp_path / "bad.obj"
    mesh.write_text(text)
    assert main(["design", str(mesh), "-o", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"linkcad: error: {mesh}: "), err
    assert "(fix: " in err[0] and err[0].endswith(")")
    assert not (tmp_path / "run").exists()


def test_a_malformed_graph_file_says_how_to_mend_it(tmp_path, capsys):
    from linkcad.cli.main import main

    g = tmp_path / "graph.json"
    g.write_text(json.dumps({"format": "linkcad.graph/1", "nodes": [[0, 0, 0], ["x", 1, 2]],
                             "edges": [[0, 1]]}))
    assert main(["design", "sphere", "--graph", str(g), "-o", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{g}: nodes: must be a list of [x, y, z] triples" in err[0], err
    assert "(fix: correct it to the linkcad.graph/1 format" in err[0]
