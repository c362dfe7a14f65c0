"""Long-edge refinement (linkcad.surface.refine) and the automatic graph on coarse CAD
tessellations."""

import numpy as np
import pytest
import trimesh

from linkcad.surface.mesh import prepare_mesh
from linkcad.surface.refine import split_long_edges


def cad_meshes():
    """Meshes as CAD exports tessellate them: the bench's capsule (its side one ring of
    triangles end to end) and extruded star (fan caps), and a box (two triangles a
    face)."""
    from linkcad.bench.made_meshes import made_shapes

    made = made_shapes()
    return {"capsule": made["capsule"], "star": made["star"],
            "box": trimesh.creation.box((3.0, 1.0, 0.5))}


def test_the_benchs_made_shapes_load_as_a_users_files(tmp_path, recwarn):
    """``bench kit --meshes`` builds them from their OBJ files: each loads watertight,
    with no repair."""
    from linkcad.bench.made_meshes import write_made_shapes
    from linkcad.surface.mesh import load_mesh

    written = write_made_shapes(tmp_path)
    assert [n for n, _ in written] == ["made-capsule", "made-star", "made-leaf", "made-teddy"]
    for _, path in written:
        mesh = prepare_mesh(load_mesh(path), size=400.0)
        assert mesh.is_watertight and mesh.volume > 0
    assert not [w for w in recwarn.list if "removed" in str(w.message)]


@pytest.mark.parametrize("name", ["capsule", "star", "box"])
def test_split_long_edges_keeps_the_surface_and_bounds_every_edge(name):
    mesh = prepare_mesh(cad_meshes()[name], size=400.0)
    for max_edge in (60.0, 15.0):
        fine = split_long_edges(mesh, max_edge)
        assert fine.edges_unique_length.max() <= max_edge
        assert fine.is_watertight and fine.is_winding_consistent
        assert fine.area == pytest.approx(mesh.area, rel=1e-12)
        assert fine.volume == pytest.approx(mesh.volume, rel=1e-12)
        assert np.array_equal(fine.vertices[:len(mesh.vertices)], mesh.vertices)
        # every new vertex lies on the input's surface
        assert trimesh.proximity.closest_point(mesh, fine.vertices[len(mesh.vertices):])[1].max() < 1e-9
    assert split_long_edges(mesh, 1e4) is mesh


def test_a_skinny_triangle_grows_with_its_length_not_its_area():
    """The capsule's side: 64 triangles 324 mm long and 7.9 mm wide at 400 mm; 1:4
    subdivision to 15 mm edges would make 64 x 4^5 of them."""
    mesh = prepare_mesh(cad_meshes()["capsule"], size=400.0)
    fine = split_long_edges(mesh, 15.0)
    assert len(fine.faces) < 16 * len(mesh.faces)


def test_the_automatic_graph_puts_nodes_along_a_cad_cylinder():
    """On the capsule's coarse tessellation the nodes could only be the caps' vertices
    (every one within 40 mm of an end at 400 mm); refined, they spread along it."""
    from linkcad.graph.autograph import propose_graph

    mesh = prepare_mesh(cad_meshes()["capsule"], size=400.0)
    graph = propose_graph(mesh, nodes=24)
    z = np.abs(np.asarray(graph.nodes)[:, 2])
    assert np.sum(z < 120.0) >= 8  # of 24 nodes, over the middle 240 of 400 mm
    assert np.max(np.diff(np.sort(np.asarray(graph.nodes)[:, 2]))) < 100.0
