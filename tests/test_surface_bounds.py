"""The optimiser's surface-distance check on a sample built from a base: bounds carried
from the base's by each point's step (:func:`linkcad.optimize.problem.carried_distances`),
asked again only above the limit, must decide as asking every moved point does."""

import numpy as np
import pytest

from linkcad.graph.shapes import builtin_shape
from linkcad.linkage.design import design_linkage
from linkcad.optimize import problem as samples
from linkcad.surface.proximity import SurfaceIndex


@pytest.fixture(scope="module")
def ellipsoid():
    mesh, graph = builtin_shape("ellipsoid")
    link, graph = design_linkage(mesh, graph, None)
    return samples.Problem(mesh, graph, link, None), SurfaceIndex(mesh)  # (the exact oracle)


def test_carried_bounds_bound_the_distance_and_ask_above_the_limit(ellipsoid):
    p, surface = ellipsoid
    rng = np.random.default_rng(2)
    pts = p.project(rng.normal(size=(300, 3)) * 80) + rng.normal(size=(300, 3)) * 3
    exact = surface.distance(pts)
    bound = p.surface_distance(pts)
    assert np.all(bound >= exact - 1e-12)
    for scale in (0.0, 0.5, 5.0, 40.0):
        moved = pts + rng.normal(size=pts.shape) * scale * (rng.random((len(pts), 1)) < 0.5)
        carried, ask = samples.carried_distances(p, moved, pts, bound)
        truth = surface.distance(moved)
        assert np.all(carried >= truth - 1e-12)  # an upper bound, however far it moved
        assert np.array_equal(ask, np.flatnonzero(carried > p.surface_limit))
        still = np.all(moved == pts, axis=1)
        assert np.array_equal(carried[still], bound[still])  # unmoved: kept as they were
        if scale >= 5:
            assert len(ask)  # (the case the query decides)


def test_a_walk_decides_as_fresh_samples_do(ellipsoid):
    """Along a random walk with a tight surface limit, every sample built on its base is
    accepted or rejected, and scored, as the same configuration evaluated afresh."""
    p, surface = ellipsoid
    start = samples.initial_sample(p, "ratio")
    p.surface_limit = float(start.surface[1].max()) * 1.15  # tight: node moves cross it
    rng = np.random.default_rng(4)
    s, rejected, n = start, 0, 0
    for _ in range(150):
        i = int(rng.integers(len(p.P0)))
        P = s.P.copy()
        P[i] = p.project((P[i] + p.tangent_step(i, rng, 0.25 * p.radius[i]))[None])[0]
        new, why = samples.evaluate(p, P, s.L, s.n, "ratio", base=s)
        fresh, why_fresh = samples.evaluate(p, P, s.L, s.n, "ratio")
        assert why == why_fresh
        if new is None:
            rejected += why == "surface_distance"
            continue
        n += 1
        assert new.energy == pytest.approx(fresh.energy, abs=1e-12)
        exact = surface.distance(new.surface[0])
        assert np.all(new.surface[1] >= exact - 1e-12)
        assert new.surface[1].max() <= p.surface_limit
        s = new
    assert rejected >= 5 and n >= 20
