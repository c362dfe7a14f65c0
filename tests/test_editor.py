"""The editor's model without a browser: every edit, every rule, undo, symmetry."""

import itertools
import json

import numpy as np
import pytest

from linkcad.editor.model import GraphEditor
from linkcad.editor.rules import EditRefused
from linkcad.graph.model import LinkageGraph, validate_graph
from linkcad.graph.shapes import builtin_shape
from linkcad.graph.symmetry import detect_symmetry, mirror_map
from linkcad.graph.tracks import TracksError, expanding_directions
from linkcad.linkage.design import design_linkage
from linkcad.optimize.objective import scored
from linkcad.presets import load_hardware
from linkcad.surface.mesh import project

HW = load_hardware("m3")


def cube(hardware=HW, **kw):
    mesh, graph = builtin_shape("cube")
    return GraphEditor(mesh, graph, hardware, meta={"shape": "cube", "size": 200.0}, **kw)


def edge_set(ed):
    return {tuple(sorted(e)) for e in ed.edges.tolist()}


def refused(fn, *args, match):
    with pytest.raises(EditRefused, match=match):
        fn(*args)


def test_add_and_delete_edge():
    ed = cube()
    ed.add_edge(0, 3)  # a diagonal of the face x = -100
    assert (0, 3) in edge_set(ed) and len(ed.edges) == 13
    ed.delete_edge(3, 0)
    assert (0, 3) not in edge_set(ed) and len(ed.edges) == 12


def test_edge_rules_refuse_and_leave_graph_unchanged():
    ed = cube()
    before = ed.edges.copy()
    refused(ed.add_edge, 2, 2, match="two different nodes")
    refused(ed.add_edge, 0, 1, match="already joined")
    refused(ed.add_edge, 0, 9, match="does not exist")
    refused(ed.add_edge, 1, 6, match="leave the surface")  # through the cube
    ed.add_edge(0, 3)
    before = ed.edges.copy()
    refused(ed.add_edge, 1, 2, match="cross edge 0-3")  # the face's other diagonal
    refused(ed.add_edge, 0, 5, match="valence limit 4")  # 0 has 3 cube edges and 0-3
    assert np.array_equal(ed.edges, before)
    refused(ed.delete_edge, 1, 2, match="not joined")


def test_tracks_rule_refuses_what_cannot_be_coplanar():
    mesh, graph = builtin_shape("torus")
    ed = GraphEditor(mesh, graph, None, max_valence=6)
    d = np.linalg.norm(ed.nodes[:, None] - ed.nodes[None], axis=-1)
    pairs = sorted(itertools.combinations(range(len(ed.nodes)), 2), key=lambda p: d[p])
    for i, j in pairs[:200]:
        before = ed.edges.copy()
        try:
            ed.add_edge(i, j)
        except EditRefused as exc:
            if "coplanar" in exc.message:
                assert np.array_equal(ed.edges, before)
                from linkcad.surface.mesh import surface_normals

                with pytest.raises(TracksError):  # independently: the solve fails
                    expanding_directions(ed.nodes, np.vstack([before, [[i, j]]]),
                                         surface_normals(mesh, ed.nodes))
                return
    pytest.fail("no edge was refused for its tracks")


def test_nodes_stay_on_the_surface():
    ed = cube()
    p = ed.move_node(7, [90, 80, 140])
    assert np.allclose(p, [90, 80, 100]) and np.allclose(ed.nodes[7], p)
    k = ed.add_node([0, 0, 130])
    assert k == 8 and np.allclose(ed.nodes[8], [0, 0, 100])
    assert project(ed.mesh, ed.nodes)[1].max() < 1e-9
    refused(ed.add_node, [0.5, 0.5, 101], match="too close to node 8")
    refused(ed.move_node, 6, [90, 80, 100], match="another node")


def test_move_refused_when_an_edge_would_cross():
    ed = cube()
    ed.add_edge(0, 3)
    # node 1 pulled across the diagonal 0-3 on the face x = -100
    refused(ed.move_node, 1, [-100, 60, -20], match="cross")


def test_delete_node_reindexes():
    ed = cube()
    ed.delete_node(0)
    assert len(ed.nodes) == 7 and len(ed.edges) == 9
    assert ed.edges.max() == 6
    mesh, graph = builtin_shape("cube")
    want = {tuple(sorted(graph.nodes[e].round(6).ravel().tolist()))
            for e in graph.edges.tolist() if 0 not in e}
    got = {tuple(sorted(ed.nodes[e].round(6).ravel().tolist())) for e in ed.edges.tolist()}
    assert got == want


def test_undo_redo_restore_exact_states():
    ed = cube()
    s0 = (ed.nodes.copy(), ed.edges.copy())
    ed.add_edge(0, 3)
    s1 = (ed.nodes.copy(), ed.edges.copy())
    ed.move_node(7, [80, 80, 120])
    assert ed.undo() and np.array_equal(ed.nodes, s1[0]) and np.array_equal(ed.edges, s1[1])
    assert ed.undo() and np.array_equal(ed.nodes, s0[0]) and np.array_equal(ed.edges, s0[1])
    assert not ed.undo()
    assert ed.redo() and np.array_equal(ed.edges, s1[1])
    ed.delete_edge(0, 1)  # a new edit drops the redo history
    assert not ed.redo()


def test_a_drag_is_one_undo_step():
    ed = cube()
    mark = ed.mark()
    for x in (90, 80, 70, 60):
        ed.move_node(7, [x, 90, 110])
    ed.squash(mark)
    assert ed.undo() and np.allclose(ed.nodes[7], [100, 100, 100])


def test_preview_matches_design_stage():
    ed = cube()
    ed.add_edge(0, 3)
    ed.move_node(7, [70, 90, 100])
    prev = ed.preview()
    g = validate_graph(ed.graph(), ed.mesh)
    link, _ = design_linkage(ed.mesh, g, HW)
    alpha, bars, ratio = scored(link, HW)  # thick parts included, as 'design' scores it
    assert prev.kind == link.extra["collision"]["kind"]
    assert prev.ratio == pytest.approx(ratio, rel=1e-12)
    assert prev.alpha == (alpha if alpha is None else pytest.approx(alpha, rel=1e-12))
    assert np.allclose(prev.linkage.alpha_range, link.alpha_range)


def test_preview_leaves_out_nodes_without_edges():
    ed = cube()
    ed.add_node([0, 0, 120])
    prev = ed.preview()
    assert prev.linkage is not None and len(prev.nodes) == 8
    assert any("without edges" in n for n in prev.notes)


def test_suggestions_keep_the_rules_and_preview_truthfully():
    ed = cube()
    k = ed.add_node([0, 0, 130])
    sug = ed.suggestions(k, count=4, seed=1)
    assert sug, "a face centre can be joined to its corners"
    ratios = [s.preview.ratio for s in sug]
    assert ratios == sorted(ratios)
    for s in sug:
        assert all(k in e for e in s.edges)
        edges = np.vstack([ed.edges, s.edges])
        link, _ = design_linkage(ed.mesh, LinkageGraph(ed.nodes, edges), HW)
        assert scored(link, HW)[2] == pytest.approx(s.preview.ratio, rel=1e-12)
        assert ed.narrow_nodes(ed.nodes, edges) == {}  # a corner's diagonal has 0 deg: left out
    n_before = len(ed.edges)
    ed.apply(sug[0])
    assert len(ed.edges) == n_before + len(sug[0].edges)
    assert ed.undo() and len(ed.edges) == n_before


def test_symmetry_mode_mirrors_every_edit():
    ed = cube()
    plane = detect_symmetry(ed.mesh, ed.nodes)
    assert plane is not None
    ed.set_symmetry(plane)
    ed.move_node(7, [90, 70, 100])
    k = ed.add_node([50, 0, 120])
    assert len(ed.nodes) == 10
    ed.add_edge(k, 7)
    assert (3, k + 1) in edge_set(ed)  # mirrored: k + 1 is k's image, 3 is 7's
    ed.delete_edge(k, 7)
    assert len(ed.edges) == 12
    assert plane["normal"] == [1.0, 0.0, 0.0]
    refused(ed.add_edge, 0, 5, match="cross")  # its mirror 4-1 is the face's other diagonal
    ed.add_edge(0, 3)  # and 4-7 with it
    assert (4, 7) in edge_set(ed)
    P = (np.zeros(3), np.asarray(plane["normal"], float))
    m = mirror_map(ed.nodes, P, ed.size, tol=1e-9)
    assert m is not None
    assert {tuple(sorted(e)) for e in m[ed.edges].tolist()} == edge_set(ed)
    ed.delete_node(k)
    assert mirror_map(ed.nodes, P, ed.size, tol=1e-9) is not None and len(ed.nodes) == 8
    assert ed.graph().symmetry is not None


def test_symmetry_refused_on_an_asymmetric_graph():
    ed = cube()
    ed.move_node(7, [90, 70, 100])
    refused(ed.set_symmetry, {"point": [0, 0, 0], "normal": [1, 0, 0]}, match="no mirror image")
    assert ed.plane is None


def test_saved_graph_round_trips(tmp_path):
    from linkcad.files import write_json
    from linkcad.graph.model import read_graph

    ed = cube()
    ed.add_edge(0, 3)
    ed.move_node(7, [70, 90, 100])
    write_json(tmp_path / "graph.json", ed.to_dict())
    g = read_graph(tmp_path / "graph.json")
    assert np.array_equal(g.nodes, ed.nodes) and np.array_equal(g.edges, ed.edges)
    assert g.meta["shape"] == "cube"
    validate_graph(g, ed.mesh)


def test_cli_edit_opens_a_run(tmp_path):
    from linkcad.cli.edit import open_editor
    from linkcad.cli.main import main

    run = tmp_path / "run"
    assert main(["design", "cube", "-o", str(run), "--no-report"]) == 0

    class Args:
        target, graph, output, hardware, size, max_valence, nodes = str(run), None, None, \
            "m3", 200.0, 4, None

    ed, save = open_editor(Args)
    assert save == run / "graph.json" and len(ed.nodes) == 8 and ed.preview().linkage is not None


def test_missing_viser_says_what_to_install(monkeypatch):
    import sys

    from linkcad.editor.app import _viser
    from linkcad.errors import LinkcadError

    monkeypatch.setitem(sys.modules, "viser", None)  # import viser -> ImportError
    with pytest.raises(LinkcadError, match=r"pip install 'linkcad\[editor\]'"):
        _viser()


def test_preview_scores_the_thick_parts_like_design(tmp_path):
    """On the cube with M3, design reports a joint meeting a bar at alpha 0.4320 (where
    the kit's claim ends); the preview (and so the suggestions' ranking) must say the
    same, where it once showed no collision at all."""
    from linkcad.cli.main import main

    assert main(["design", "cube", "--no-report", "-o", str(tmp_path / "c")]) == 0
    col = json.loads((tmp_path / "c" / "linkage.json").read_text())["collision"]
    prev = cube().preview()
    assert col["kind"] == prev.kind == "joint-bar"  # a joint meets a bar, as the kit claims
    assert prev.alpha == pytest.approx(col["alpha"], rel=1e-12)


def test_an_edit_that_narrows_a_node_below_the_hub_limit_is_refused():
    # paper 5.2 keeps dihedral angles above a threshold; M3 hubs need 13 deg staggered
    # (one offset for all units: 26)
    ed = cube()
    assert ed.hub_limit == pytest.approx(13.0) and ed.narrow_nodes() == {}
    ed.add_node([-100, -80, 40])  # on the face x = -100, near edge 0-1
    k = len(ed.nodes) - 1
    before = ed.edges.copy()
    refused(ed.add_edge, k, 0, match=r"node 0 would have units 9\.9 deg apart .* need 13 deg")
    assert np.array_equal(ed.edges, before)
    ed.add_edge(k, 3)  # a node 25 deg wide: staggered hubs build it
    ed.add_edge(k, 2)
    assert ed.narrow_nodes() == {}
    # ideal joints have no hubs: the same edge is allowed
    free = cube(hardware=None)
    free.add_node([-100, -70, 40])
    free.add_edge(len(free.nodes) - 1, 0)
    assert free.narrow_nodes() == {}


def test_a_loaded_narrow_node_is_marked_and_may_be_widened():
    mesh, graph = builtin_shape("cube")
    nodes = np.vstack([graph.nodes, [[-100, -85, 40]]])
    edges = np.vstack([graph.edges, [[8, 0], [8, 2]]])
    ed = GraphEditor(mesh, LinkageGraph(nodes, edges), HW)
    narrow = ed.narrow_nodes()
    assert set(narrow) == {0} and narrow[0] == pytest.approx(7.4, abs=0.1)
    prev = ed.preview()
    assert prev.narrow == narrow
    assert any("node 0: units 7.3 deg apart" in n and "no kit" in n for n in prev.notes)
    ed.move_node(8, [-100, -80, 20])  # still narrow but no narrower than it was: allowed
    ed.delete_edge(8, 0)  # widens node 0
    assert ed.narrow_nodes() == {} and ed.preview().narrow == {}
