"""Exact closest points (linkcad.surface.proximity) against trimesh's own query."""

import numpy as np
import pytest
import trimesh

from linkcad.graph.shapes import builtin_shape
from linkcad.surface.proximity import SurfaceIndex


@pytest.mark.parametrize("name", ["cube", "torus"])
@pytest.mark.parametrize("spread", [0.5, 5.0, 40.0])
def test_closest_matches_trimesh(name, spread):
    mesh = builtin_shape(name)[0]
    rng = np.random.default_rng(int(spread * 10))
    pts = trimesh.sample.sample_surface(mesh, 400, seed=1)[0] + rng.normal(scale=spread, size=(400, 3))
    ref, dref, _ = trimesh.proximity.closest_point(mesh, pts)
    q, d, face = SurfaceIndex(mesh).closest(pts)
    np.testing.assert_allclose(d, dref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(q - pts, axis=1), d, atol=1e-9)
    # the reported face holds the point
    tri = mesh.triangles[face]
    bary = trimesh.triangles.points_to_barycentric(tri, q)
    assert bary.min() > -1e-9


def test_distance_bound_decides_exactly():
    mesh = builtin_shape("torus")[0]
    rng = np.random.default_rng(3)
    pts = trimesh.sample.sample_surface(mesh, 2000, seed=2)[0] + rng.normal(scale=8.0, size=(2000, 3))
    exact = trimesh.proximity.closest_point(mesh, pts)[1]
    limit = float(np.median(exact))
    bound = SurfaceIndex(mesh).distance_bound(pts, limit)
    assert (bound >= exact - 1e-9).all()
    far = bound > limit
    np.testing.assert_allclose(bound[far], exact[far], atol=1e-9)
    assert np.array_equal(far, exact > limit)


def test_zero_area_face():
    mesh = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], [[0, 1, 2], [0, 1, 3]],
                           process=False)
    q, d, _ = SurfaceIndex(mesh).closest(np.array([[1.5, -1.0, 0.0], [3.0, 0.0, 0.0]]))
    np.testing.assert_allclose(q, [[1.5, 0, 0], [2, 0, 0]])
    np.testing.assert_allclose(d, [1, 1])
