"""Long-edge refinement (linkcad.surface.refine) and the automatic graph on coarse CAD
tessellations."""

import numpy as np
import pytest
import trimesh

from linkcad.surface.mesh import prepare_mesh
from linkcad.surface.refine import split_long_edges


def cad_meshes():
    """Meshes as CAD exports tessellate them: a capsule (its side one ring of triangles
    end to end), an extruded star (fan caps), a box (two triangles a face)."""
    import manifold3d as m3

    a = np.linspace(0, 2 * np.pi, 11)[:-1]
    r = np.where(np.arange(10) % 2 == 0, 1.0, 0.45)
    star = m3.Manifold.extrude(m3.CrossSection([np.c_[r * np.cos(a), r * np.sin(a)].tolist()]), 0.4)
    sm = star.to_mesh()
    return {"capsule": trimesh.creation.capsule(height=8, radius=1, count=[32, 32]),
            "star": trimesh.Trimesh(np.asarray(sm.vert_properties)[:, :3], np.asarray(sm.tri_verts)),
            "box": trimesh.creation.box((3.0, 1.0, 0.5))}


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
