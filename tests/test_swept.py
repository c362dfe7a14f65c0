"""The swept-ring proof of mates (kit.swept) against booleans at every other degree."""

import numpy as np
import pytest

from linkcad.kit.swept import axis_frame, fixed_axis, ring_clear, triangle_distances

m3 = pytest.importorskip("manifold3d")
TOL = 1e-3


def _turn(point, axis, angle):
    """(4, 4) rotation by ``angle`` about the line (point, axis)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(np.asarray(axis) * angle).as_matrix()
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, point - R @ point
    return T


def test_the_fixed_axis_of_a_turn_and_of_nothing_else():
    rng = np.random.default_rng(3)
    for _ in range(20):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        p = rng.normal(size=3) * 50
        rel = np.array([_turn(p, u, a) for a in rng.uniform(-2, 2, 5)] + [np.eye(4)])
        q, v = fixed_axis(rel)
        assert abs(abs(v @ u) - 1) < 1e-9
        assert np.linalg.norm(np.cross(q - p, u)) < 1e-6  # q on the line
    shift = np.eye(4)
    shift[:3, 3] = [1, 0, 0]
    assert fixed_axis(np.array([np.eye(4), shift])) is None  # a translation
    two = np.array([_turn(np.zeros(3), [0, 0, 1.0], 0.5), _turn([10.0, 0, 0], [0, 0, 1.0], 0.7)])
    assert fixed_axis(two) is None  # two parallel axes
    tilt = np.array([_turn(np.zeros(3), [0, 0, 1.0], 0.5), _turn(np.zeros(3), [0, 1.0, 0], 0.5)])
    assert fixed_axis(tilt) is None
    assert fixed_axis(np.array([np.eye(4)])) is None  # no turn: no axis


def test_axis_distance_is_the_hole_or_zero_when_the_axis_goes_through():
    plate = m3.Manifold.cube([40, 8, 3], True) - m3.Manifold.cylinder(10, 1.7, 1.7, 64, True)
    m = plate.to_mesh()
    v = np.asarray(m.vert_properties)[:, :3]
    d = axis_distance(v, m.tri_verts, np.zeros(3), np.array([0, 0, 1.0]))
    assert 1.7 * np.cos(np.pi / 64) - 1e-5 <= d <= 1.7 + 1e-5  # (float32 vertices)
    solid = m3.Manifold.cube([40, 8, 3], True).to_mesh()
    v = np.asarray(solid.vert_properties)[:, :3]
    assert axis_distance(v, solid.tri_verts, np.array([3.0, 1, 0]), np.array([0, 0, 1.0])) == 0
    # lines that miss the block: the distance to its nearest face, and to its nearest edge
    x = np.array([1.0, 0, 0])
    assert axis_distance(v, solid.tri_verts, np.array([0, 10.0, 0]), x) == pytest.approx(6)
    assert axis_distance(v, solid.tri_verts, np.array([0, 10.0, 10]), x) == \
        pytest.approx(np.hypot(6, 8.5))


def _arrays(man):
    m = man.to_mesh()
    return np.asarray(m.vert_properties, float)[:, :3], np.asarray(m.tri_verts)


def axis_distance(v, triangles, point, axis):
    return triangle_distances(v, triangles, point, axis).min()


def _pose(F, man):
    return man.transform(F[:3].tolist())


def _case(rng):
    """A bar end on a pin (axis z through 0) and a joint body: the pin, a hub plate on a
    layer of its own or across the bar's, off to one side, sometimes a block."""
    t, z0 = 3.0, rng.uniform(-2, 2)
    bar = m3.Manifold.cube([40, 8, t]).translate([-4, -4, z0]) - \
        m3.Manifold.cylinder(60, 1.7, 1.7, 48).translate([0, 0, -30])
    pin = m3.Manifold.cylinder(30, 1.5, 1.5, 48).translate([0, 0, -15])
    gap = rng.choice([0.15, 0.5, -0.5, -1.5])  # (negative: into the bar's layer)
    hub = m3.Manifold.cube([30, 12, 4]).translate([-6, -6, z0 + t + gap])
    still = pin + hub.rotate([0, 0, float(rng.uniform(0, 360))])
    block = rng.uniform() < 0.3
    if block:
        r = rng.uniform(5, 40)
        still = still + m3.Manifold.cube([3, 3, 3]).translate([r, 0, z0])
    return bar, still, gap > 0 and not block


def test_a_ring_proven_clear_meets_nothing_at_any_degree():
    """Oracle: booleans at every other degree of the turn. Where the ring proves the pair,
    no angle meets; the ring proves the layered cases it should (a hub on its own layer
    beside a bar on its pin) and refuses others (a hub or a block in the bar's layer)."""
    rng = np.random.default_rng(11)
    proven = refused = 0
    for k in range(24):
        bar, still, layered = _case(rng)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        F = axis_frame(rng.normal(size=3) * 100, u)  # anywhere, any way up
        a, b = _pose(F, bar), _pose(F, still)
        ok = ring_clear(_arrays(a), _arrays(b), F[:3, 3], F[:3, 2])
        if ok:
            proven += 1
            worst = max((_pose(_turn(F[:3, 3], F[:3, 2], np.radians(d)), a) ^ b).volume()
                        for d in range(0, 360, 2))
            assert worst <= TOL, (k, worst)
        else:
            refused += 1
        assert ok or not layered, k  # (the hub on its own layer: proven)
    assert proven >= 5 and refused >= 5, (proven, refused)


def test_a_ring_is_not_fooled_by_a_body_through_the_axis():
    # a bar with no hole (the pin through solid material): rmin is 0, the ring is a disc
    bar = m3.Manifold.cube([40, 8, 3]).translate([-4, -4, 0])
    far = m3.Manifold.cube([3, 3, 3]).translate([-30, 0, 0])  # beyond the bar's end, same layer
    assert not ring_clear(_arrays(bar), _arrays(far), np.zeros(3), np.array([0, 0, 1.0]))
    assert (_pose(_turn(np.zeros(3), [0, 0, 1.0], np.pi), bar) ^ far).volume() > TOL
