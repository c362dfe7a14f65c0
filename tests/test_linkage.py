"""Rigidity and coplanarity of every bar over the whole motion (paper 4.1-4.2)."""

import numpy as np
import pytest
from conftest import BUILTINS, builtin_linkage, random_linkage

from linkcad.graph.tracks import coplanarity_residuals
from linkcad.linkage.model import Linkage

TOL = 1e-9


def check_kinematics(link):
    """Independent checks at 64 alphas over the mechanical range."""
    size = link.size
    lo, hi = link.alpha_range
    alphas = np.linspace(lo, hi, 64)
    pts = link.bar_points(alphas)  # (A, B, 3, 3): end0, hinge, end1
    arm0 = np.linalg.norm(pts[:, :, 0] - pts[:, :, 1], axis=-1)
    arm1 = np.linalg.norm(pts[:, :, 2] - pts[:, :, 1], axis=-1)
    L = link.L
    ends = link.bar_ends
    # every arm keeps its track's length
    assert np.abs(arm0 - L[ends[:, 0, 0]]).max() <= TOL * size
    assert np.abs(arm1 - L[ends[:, 1, 0]]).max() <= TOL * size
    # the kink angle stays constant (compare the chord end0-end1: with fixed
    # arms a fixed chord is a fixed angle, and is better conditioned)
    chord = np.linalg.norm(pts[:, :, 0] - pts[:, :, 2], axis=-1)
    assert np.abs(chord - chord[0]).max() <= TOL * size
    u0, u1 = pts[:, :, 0] - pts[:, :, 1], pts[:, :, 2] - pts[:, :, 1]
    cosk = np.einsum("abi,abi->ab", u0, u1) / (arm0 * arm1)
    assert np.abs(cosk - cosk[0]).max() <= 1e-7
    # both bars of a unit share the hinge
    b0, b1 = link.unit_bars[:, 0], link.unit_bars[:, 1]
    assert np.abs(pts[:, b0, 1] - pts[:, b1, 1]).max() <= TOL * size
    # every bar end lies on its track's line: c + alpha (p - c) + t n
    for k in (0, 2):
        t = ends[:, k // 2, 0]
        base = link.center + alphas[:, None, None] * (link.p[t] - link.center)
        off = pts[:, :, k] - base
        perp = off - np.einsum("abi,bi->ab", off, link.n[t])[..., None] * link.n[t]
        assert np.abs(perp).max() <= TOL * size
    # each unit's four joints stay in its plane
    for u in range(link.n_units):
        q = pts[:, link.unit_bars[u]].reshape(len(alphas), -1, 3)
        d = np.einsum("aki,i->ak", q - q[:, :1], link.plane_normal[u])
        assert np.abs(d).max() <= TOL * size


def check_coplanar(link):
    nodes = link.track_node >= 0
    edges = link.unit_edge[::2]
    pts, nrm = link.p[nodes], link.n[nodes]
    r = coplanarity_residuals(pts, edges, nrm)
    assert np.abs(r).max() <= 1e-9 * link.size
    assert link.extra["coplanarity_residual"] <= 1e-9 * link.size


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_rigid(name):
    link = builtin_linkage(name)
    check_kinematics(link)
    check_coplanar(link)
    lo, hi = link.alpha_range
    assert 0 < lo < hi < 1  # joints limit both ends


@pytest.mark.parametrize("seed", range(102))
def test_random_graph_rigid(seed):
    link = random_linkage(seed)
    check_kinematics(link)
    check_coplanar(link)


def test_bars_rotate_in_one_sense():
    """Both arms of a bar turn the same way about the unit normal (kink kept)."""
    link = builtin_linkage("ellipsoid")
    a0, a1 = 0.9, 0.6
    p0, p1 = link.bar_points(a0), link.bar_points(a1)
    for b in range(link.n_bars):
        N = link.plane_normal[link.bar_unit[b]]
        ang = []
        for k in (0, 2):
            u, w = p0[b, k] - p0[b, 1], p1[b, k] - p1[b, 1]
            ang.append(np.arctan2(N @ np.cross(u, w), u @ w))
        assert abs(ang[0] - ang[1]) < 1e-9


def test_json_round_trip_exact():
    link = builtin_linkage("torus")
    data = link.to_dict()
    import json

    again = Linkage.from_dict(json.loads(json.dumps(data)))
    assert again.to_dict() == data
    for f in ("p", "n", "L", "v", "bar_ends", "plane_normal", "alpha_range"):
        assert np.array_equal(getattr(again, f), getattr(link, f))


def test_counts_match_paper_vocabulary():
    link = builtin_linkage("cube")
    s = link.extra["summary"]
    assert (s["nodes"], s["edges"], s["scissor_units"], s["bars"]) == (8, 12, 24, 48)
    assert s["tracks"] == 8 + 12 and s["joints"] == 2 * 20 + 24


_PARTS = ("p", "n", "L", "v", "bar_ends", "unit_tracks", "plane_normal", "bar_hinge",
          "bar_unit", "unit_hinge", "unit_bars", "unit_edge", "track_node", "center")


@pytest.mark.parametrize("seed", range(6))
def test_rebuild_equals_build(seed):
    """Rebuilding only the changed edges gives exactly the full build."""
    from linkcad.graph.tracks import expanding_directions
    from linkcad.linkage.model import build_linkage, rebuild_linkage

    link = random_linkage(seed)
    nn = int((link.track_node >= 0).sum())
    edges = link.unit_edge[::2]
    rng = np.random.default_rng(seed)
    P, n, L = link.p[:nn].copy(), link.n[:nn].copy(), link.L[:nn].copy()
    for step in range(4):
        k = rng.choice(nn, size=1 + step % 2, replace=False)
        L[k] *= rng.uniform(0.9, 1.1, len(k))
        if step % 2:  # move nodes: directions re-solved, so many edges change
            P[k] += rng.normal(scale=0.01 * link.size, size=(len(k), 3))
            n = expanding_directions(P, edges, n)[0]
        full = build_linkage(P, edges, n, L, center=link.center)
        fast = rebuild_linkage(link, P, n, L)
        for name in _PARTS:
            assert np.array_equal(getattr(full, name), getattr(fast, name)), name
        link = fast


def test_rebuild_names_the_bad_edge():
    from linkcad.errors import LinkcadError
    from linkcad.linkage.model import build_linkage, rebuild_linkage

    link = builtin_linkage("cube", None)
    nn = 8
    P, n = link.p[:nn], link.n[:nn].copy()
    e = link.unit_edge[6]  # edge 3
    d = P[e[1]] - P[e[0]]
    n[e[0]] = n[e[1]] = d / np.linalg.norm(d)  # both tracks along the edge
    with pytest.raises(LinkcadError) as full:
        build_linkage(P, link.unit_edge[::2], n, link.L[:nn], center=link.center)
    with pytest.raises(LinkcadError) as fast:
        rebuild_linkage(link, P, n, link.L[:nn])
    assert str(full.value) == str(fast.value)
    assert str(fast.value).startswith("edges[3]: tracks of nodes 1 and 3 are both along")


def test_memo_answers_for_the_same_bytes_only_and_read_only():
    from linkcad.linkage.memo import memo

    calls = []

    def make(x):
        calls.append(1)
        return x * 2.0, np.arange(3)

    a = np.array([1.0, 2.0])
    first = memo("test_memo", (a,), lambda: make(a))
    again = memo("test_memo", (a.copy(),), lambda: make(a))  # equal bytes: kept
    assert again is first and len(calls) == 1
    b = np.array([1.0, 2.0 + 1e-15])
    other = memo("test_memo", (b,), lambda: make(b))  # one ulp apart: asked again
    assert other is not first and len(calls) == 2
    assert memo("test_memo", (a,), lambda: make(a), extra="m4") is not first  # extra counts
    with pytest.raises(ValueError):
        first[0][0] = 0.0  # read-only: a caller cannot corrupt the next sample's answer


def test_vectors_cross_is_numpys_to_the_bit_broadcast_included():
    from linkcad.vectors import cross

    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    assert np.array_equal(cross(a, b), np.cross(a, b))
    assert np.array_equal(cross(a[0], b), np.cross(a[0], b))
    A = rng.normal(size=(4, 5, 3))
    assert np.array_equal(cross(A, b[:5]), np.cross(A, b[:5]))
