"""Closed-form CCD against an independent brute-force search (paper 5.1)."""

import numpy as np
import pytest
from conftest import BUILTINS, builtin_linkage, random_linkage, shared_mesh

from linkcad.collision import ccd, detector, sweep_kernels
from linkcad.linkage.model import Linkage
from linkcad.optimize import objective

# --- the brute force: written from the kinematics only -------------------------

def counting_pairs(link):
    """Pairs that count, from the rules of the issue (not from ccd.py)."""
    bar = np.repeat(np.arange(link.n_bars), 2)
    unit = link.bar_unit[bar]
    edge = np.sort(link.unit_edge[unit], axis=1)
    joint = link.bar_ends.reshape(-1, 2)
    i, j = np.triu_indices(len(bar), 1)
    keep = unit[i] != unit[j]
    keep &= ~((joint[i] == joint[j]).all(axis=1))
    keep &= ~((edge[i] == edge[j]).all(axis=1))
    return np.column_stack([i[keep], j[keep]])


def segment_distance(p1, q1, p2, q2):
    """Distance between segments (vectorised, clamped; Ericson's method)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = (d1 * d1).sum(-1), (d2 * d2).sum(-1), (d2 * r).sum(-1)
    c, b = (d1 * r).sum(-1), (d1 * d2).sum(-1)
    den = a * e - b * b
    s = np.where(den > 1e-14 * a * e, np.clip((b * f - c * e) / np.where(den > 0, den, 1), 0, 1), 0)
    t = (b * s + f) / e
    t_c = np.clip(t, 0, 1)
    s = np.where(t < 0, np.clip(-c / a, 0, 1), np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
    t = t_c
    return np.linalg.norm(p1 + s[..., None] * d1 - p2 - t[..., None] * d2, axis=-1)


def arm_table(link):
    """Per arm: hinge v, track p, n, L, side (from the bars, not from ccd.py)."""
    rows = []
    for b in range(link.n_bars):
        for t, side in link.bar_ends[b]:
            rows.append((link.v[link.bar_hinge[b]], link.p[t], link.n[t], link.L[t], side))
    v, p, n, L, s = (np.array(x) for x in zip(*rows))
    return v, p, n, L, s


def segs(tab, c, arms, alpha):
    """[hinge, endpoint] of the given arms at per-arm alphas, (k, 2, 3)."""
    v, p, n, L, side = (x[arms] for x in tab)
    a = np.asarray(alpha)[..., None]
    s = np.sqrt(1 - a * a)
    h = c + a * (v - c)
    e = c + a * (p - c) + side[..., None] * s * L[..., None] * n
    return h, e


def triple(u, v, w):
    """u . (v x w) over the last axis, written out (np.cross is several times slower)."""
    u0, u1, u2 = u[..., 0], u[..., 1], u[..., 2]
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    w0, w1, w2 = w[..., 0], w[..., 1], w[..., 2]
    return u0 * (v1 * w2 - v2 * w1) + u1 * (v2 * w0 - v0 * w2) + u2 * (v0 * w1 - v1 * w0)


def extended(h1, e1, h2, e2):
    """Both arms lengthened by the CCD's physical floor past each end (joints meeting
    end on end a hair outside both, by rounding, meet)."""
    out = []
    for a, b in ((h1, e1), (h2, e2)):
        u = (b - a) / np.linalg.norm(b - a, axis=-1, keepdims=True)
        out += [a - ccd.MEET_FLOOR * u, b + ccd.MEET_FLOOR * u]
    return out


def near(tab, c, H, E, alphas, hi, pairs, tol):
    """(P,) bool: the pairs whose arms (lengthened by the floor, as :func:`extended`) come
    within ``tol`` anywhere in the sampled range, by boxes: each arm's box over the
    samples (and hi), grown by how far a point of it can move between two samples. A
    point moves as c + cos(phi) a + sin(phi) b, at most |a| + |b| per radian, and any
    point between two samples lies within half their phi step of one of them."""
    v, p, n, L, side = tab
    speed = np.maximum(np.linalg.norm(v - c, axis=1), np.linalg.norm(p - c, axis=1) + L)
    phi = np.arccos(np.clip(np.r_[hi, alphas], -1, 1))
    grow = speed * np.abs(np.diff(phi)).max() / 2 + tol + ccd.MEET_FLOOR
    h0, e0 = segs(tab, c, np.arange(len(v)), np.full(len(v), hi))
    lo = np.minimum(np.minimum(H, E).min(axis=0), np.minimum(h0, e0)) - grow[:, None]
    up = np.maximum(np.maximum(H, E).max(axis=0), np.maximum(h0, e0)) + grow[:, None]
    i, j = pairs[:, 0], pairs[:, 1]
    return np.all((lo[i] <= up[j]) & (lo[j] <= up[i]), axis=1)


def brute_force(link, samples=None, chunk=4000, block=40, far=True):
    """Largest colliding alpha in [lo, hi): dense sampling, then bisection on the
    signed tetrahedron volume (crossing pairs) and on the segment distance
    (in-plane pairs). Samples go down from hi in blocks; the first block with a
    contact holds the largest (every later root lies below its samples). Pairs whose
    boxes stay apart (:func:`near`) over the whole range, then over a block's samples,
    are left out of it (``far=False``: every pair is solved)."""
    lo, hi = link.alpha_range
    size, c = link.size, link.center
    tab = arm_table(link)
    pairs = counting_pairs(link)
    samples = samples or (400 if len(pairs) < 30000 else 300)
    alphas = np.linspace(hi, lo, samples)[1:]
    alphas = alphas[alphas > 0]
    S = len(alphas)
    tol = 1e-8 * size  # a real crossing is ~1e-13 x size at the bisected root
    A = len(tab[0])
    H, E = segs(tab, c, np.tile(np.arange(A), S), np.repeat(alphas, A))
    H, E = H.reshape(S, A, 3), E.reshape(S, A, 3)
    if far:
        pairs = pairs[near(tab, c, H, E, alphas, hi, pairs, tol)]
    # in-plane pairs: |volume| tiny at every sample. Endpoints are linear in
    # (cos phi, sin phi), the volume trilinear in them: a trigonometric polynomial of
    # degree 3 in phi, fixed by 7 values; 25 spread samples stand for all
    few = np.unique(np.linspace(0, S - 1, 25).round().astype(int))
    vmax = np.zeros(len(pairs))
    for k0 in range(0, len(pairs), chunk * 4):
        pr = pairs[k0:k0 + chunk * 4]
        h1, e1, h2, e2 = H[few][:, pr[:, 0]], E[few][:, pr[:, 0]], H[few][:, pr[:, 1]], \
            E[few][:, pr[:, 1]]
        vmax[k0:k0 + len(pr)] = np.abs(triple(e2 - h1, e1 - h1, h2 - h1)).max(axis=0)
    planar_all = vmax <= 1e-9 * size ** 3
    for s0 in range(0, S - 1, block):
        s1 = min(s0 + block, S - 1)  # samples s0..s1: flips in [s0, s1), touches in (s0, s1]
        b = slice(s0, s1 + 1)
        keep = near(tab, c, H[b], E[b], alphas[b], hi if s0 == 0 else alphas[s0], pairs, tol) \
            if far else np.ones(len(pairs), bool)  # (what the block's own samples can reach)
        found = _block(tab, c, alphas, H[b], E[b], s0, pairs[keep], planar_all[keep], tol, hi,
                       chunk)
        if found is not None:
            return found
    return None


def _block(tab, c, alphas, H, E, s0, pairs, planar_all, tol, hi, chunk):
    flips, touches = [], []
    for k0 in range(0, len(pairs), chunk):
        pr = pairs[k0:k0 + chunk]
        a1, b1, a2, b2 = H[:, pr[:, 0]], E[:, pr[:, 0]], H[:, pr[:, 1]], E[:, pr[:, 1]]
        vol = triple(b2 - a1, b1 - a1, a2 - a1)
        planar = planar_all[k0:k0 + chunk]
        sg = np.sign(vol)
        fs, fk = np.nonzero((sg[:-1] * sg[1:] <= 0) & ~planar[None])
        flips.append(np.column_stack([fk + k0, fs + s0]))
        if planar.any():
            d = segment_distance(a1[:, planar], b1[:, planar], a2[:, planar], b2[:, planar])
            idx = np.flatnonzero(planar)
            hit = d <= tol
            if s0 > 0:
                hit = hit[1:]  # (sample s0 was the last block's)
            for col in np.flatnonzero(hit.any(axis=0)):
                touches.append((idx[col] + k0, int(np.argmax(hit[:, col])) + s0 + (s0 > 0)))
    best = {}
    flips = np.vstack(flips) if flips else np.zeros((0, 2), int)
    if len(flips):
        k, s0 = flips[:, 0], flips[:, 1]
        i, j = pairs[k, 0], pairs[k, 1]

        def vol_at(a):
            h1, e1 = segs(tab, c, i, a)
            h2, e2 = segs(tab, c, j, a)
            return triple(e2 - h1, e1 - h1, h2 - h1), (h1, e1, h2, e2)

        a_hi, a_lo = alphas[s0], alphas[s0 + 1]
        f_hi = vol_at(a_hi)[0]
        for _ in range(80):
            m = 0.5 * (a_hi + a_lo)
            fm = vol_at(m)[0]
            same = np.sign(fm) == np.sign(f_hi)
            a_hi, f_hi, a_lo = np.where(same, m, a_hi), np.where(same, fm, f_hi), np.where(same, a_lo, m)
        root = 0.5 * (a_hi + a_lo)
        d = segment_distance(*extended(*vol_at(root)[1]))
        for kk, r in zip(k[d <= tol], root[d <= tol]):
            best[kk] = max(best.get(kk, -1), r)
    for kk, s in touches:
        if s == 0:
            best[kk] = max(best.get(kk, -1), hi)
            continue
        a_hi, a_lo = alphas[s - 1], alphas[s]
        for _ in range(60):
            m = 0.5 * (a_hi + a_lo)
            h1, e1 = segs(tab, c, pairs[kk, :1], m)
            h2, e2 = segs(tab, c, pairs[kk, 1:], m)
            a_hi, a_lo = (a_hi, m) if segment_distance(h1, e1, h2, e2)[0] <= tol else (m, a_lo)
        best[kk] = max(best.get(kk, -1), a_lo)
    if not best:
        return None
    kk = max(best, key=best.get)
    return best[kk], tuple(pairs[kk])


def assert_agrees(link):
    alpha, pair = detector.CollisionDetector(link).earliest()
    bf = brute_force(link)
    size = link.size
    if alpha is not None:  # the closed form's answer is a real collision
        tab = arm_table(link)
        h1, e1 = segs(tab, link.center, np.array([pair[0]]), alpha)
        h2, e2 = segs(tab, link.center, np.array([pair[1]]), alpha)
        d = segment_distance(h1, e1, h2, e2)[0]
        # (ends may meet up to the physical floor past each other)
        assert d <= max(1e-6 * size, 2 * ccd.MEET_FLOOR), f"invented collision at {alpha}: {d}"
    if bf is None:
        assert alpha is None, f"closed form {alpha} {pair}, brute force none"
        return
    assert alpha is not None, f"missed collision at {bf}"
    # a contact the floor admits may come as far ahead as a point needs to move the floor
    # (two roots of one pair closer than the brute force's samples: a grazing end)
    assert abs(alpha - bf[0]) <= max(1e-7 * max(bf[0], 1e-3), ccd.MEET_FLOOR / size), \
        (alpha, pair, bf)


@pytest.mark.parametrize("which", ["torus", 3])
def test_the_brute_forces_box_filter_keeps_its_answer(which):
    """The oracle leaves out pairs whose boxes stay apart (:func:`near`): it must give what
    it gives solving every pair (held on all 200 random seeds, the built-ins and the
    bench's tori when it was written; here on a few)."""
    link = builtin_linkage(which) if isinstance(which, str) else random_linkage(which)
    assert brute_force(link) == brute_force(link, far=False)
    if not isinstance(which, str):  # (ideal joints fold to the centre: every box meets)
        return
    tab, lo, hi = arm_table(link), *link.alpha_range
    pairs = counting_pairs(link)
    alphas = np.linspace(hi, lo, 400)[1:]
    A = len(tab[0])
    H, E = segs(tab, link.center, np.tile(np.arange(A), len(alphas)), np.repeat(alphas, A))
    keep = near(tab, link.center, H.reshape(len(alphas), A, 3), E.reshape(len(alphas), A, 3),
                alphas, hi, pairs, 1e-8 * link.size)
    assert 0 < keep.sum() < 0.5 * len(pairs)  # it leaves most out (M3's range), keeps some


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_against_brute_force(name):
    assert_agrees(builtin_linkage(name))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(200))
def test_random_against_brute_force(seed):
    # half with ideal joints (range [0, 1)), half with M3 joints where they fit
    link = random_linkage(seed, hardware=None)
    if seed % 2:
        from linkcad.linkage.mechanics import fits
        from linkcad.presets import load_hardware

        hw = load_hardware("m3")
        big = link.scaled(3.0)
        if fits(big, hw):
            from linkcad.linkage.mechanics import alpha_range

            big.alpha_range = np.array(alpha_range(big, hw))
            link = big
    assert_agrees(link)


@pytest.mark.slow
def test_endpoints_meeting_within_a_micrometre_collide():
    """The CCD bench's torus 14x7 with ideal joints: arms 465 and 519 become coplanar at
    alpha 0.414662551 with their lines meeting 0.2 micrometres past both ends (line
    parameters 1.0000042 and 0.9999958): two joints meeting. The CCD must find it, as
    the brute force and ipctk do; it used to report 0.27778."""
    from linkcad.bench.suite import suite_linkage

    link = suite_linkage((14, 7), None)[0]
    got = detector.CollisionDetector(link).earliest()[0]
    assert got == pytest.approx(0.414662551, abs=1e-8)
    assert_agrees(link)


def test_kernel_and_reference_share_the_parameter_slack():
    from linkcad.collision import ccd_kernels

    assert ccd_kernels.PARAM_TOL == ccd.PARAM_TOL


def test_nearly_planar_mirror_pairs_against_brute_force():
    """The CCD bench's torus 6x4 with M3 joints: mirror-image arms are coplanar only
    to ~1e-10 x size^3 (the design's own precision), so their polynomial is
    noise; the in-plane solve must still find where they cross (alpha 0.7256,
    which the closed form alone missed)."""
    from linkcad.bench.suite import suite_linkage

    link = suite_linkage((6, 4), "m3")[0]
    assert_agrees(link)
    assert detector.CollisionDetector(link).earliest()[0] == pytest.approx(0.725568, abs=1e-6)


@pytest.mark.parametrize("name", ["bunny", "whale"])
def test_shared_mesh_against_brute_force(name):
    from linkcad.graph.autograph import graph_with_nodes
    from linkcad.linkage.design import design_linkage
    from linkcad.surface.mesh import load_mesh, prepare_mesh

    mesh = prepare_mesh(load_mesh(shared_mesh(name)), 200)
    graph = graph_with_nodes(mesh, 12)
    assert_agrees(design_linkage(mesh, graph, None)[0])


# --- hand-built degenerate cases with known answers ---------------------------

def two_unit_linkage(p, n, L, v, ends, edges):
    """A minimal Linkage from explicit tracks, hinges and bars (one bar per unit)."""
    B = len(ends)
    return Linkage(center=np.zeros(3), p=np.array(p, float), n=np.array(n, float),
                   L=np.array(L, float), track_node=np.arange(len(p)), v=np.array(v, float),
                   bar_ends=np.array(ends), bar_hinge=np.arange(B), bar_unit=np.arange(B),
                   unit_tracks=np.array([[e[0][0], e[1][0]] for e in ends]),
                   unit_hinge=np.arange(B), unit_bars=np.arange(B).reshape(B, 1).repeat(2, 1),
                   unit_edge=np.array(edges), plane_normal=np.tile([0, 0, 1.0], (B, 1)),
                   alpha_range=np.array([0.0, 1.0]))


def test_quadratic_roots_cases():
    # two roots, double root, linear (b3 = 0), none, negative
    r = ccd.quadratic_roots(np.array([1.0, 1.0, 0.0, 1.0, 1.0]), np.array([-3.0, -2.0, 2.0, 0.0, 3.0]),
                             np.array([2.0, 1.0, -4.0, 1.0, 2.0]))
    assert sorted(r[0]) == pytest.approx([1.0, 2.0])
    assert np.nanmax(r[1]) == pytest.approx(1.0)
    assert np.nanmax(r[2]) == pytest.approx(2.0)
    assert np.isnan(r[3]).all() and np.isnan(r[4]).all()


def test_crossing_pair_known_alpha():
    """Arm 1: hinge fixed at 0, endpoint on x-axis track moving along z; arm 2 is a
    fixed-hinge arm crossing it: collision when the first arm's end passes z = 0."""
    # arm a: hinge at (0,0,0), endpoint x=(10,0,0), y=(0,0,5)*s -> at alpha: (10a, 0, 5 s)
    # arm b: hinge at (5,-5,0)/alpha... use hinge v=(5,-5,1), endpoint p=(5,5,1), y=0 (L tiny)
    hx = np.array([[0, 0, 0.0], [5, -5, 1.0]])
    ex = np.array([[10, 0, 0.0], [5, 5, 1.0]])
    ey = np.array([[0, 0, 5.0], [0, 0, 0.0]])
    roots, planar = ccd.pair_roots(hx, ex, ey, np.array([[0, 1]]), 10.0)
    # arm a passes x=5 at its midpoint: z = 2.5 s must equal alpha*1 -> 2.5 s = a
    expect = 2.5 / np.sqrt(1 + 2.5 ** 2)
    assert not planar[0]
    assert np.nanmax(roots) == pytest.approx(expect, rel=1e-12)


def test_coplanar_for_every_alpha_in_plane():
    """Two arms in the z = 0 plane for all alpha: found by the in-plane solve."""
    # arm a: hinge 0, endpoint (a*10, s*10, 0); arm b: hinge (5,-1,0)a.., endpoint (5,20,0)a
    hx = np.array([[0, 0, 0.0], [5, -1, 0.0]])
    ex = np.array([[10, 0, 0.0], [5, 20, 0.0]])
    ey = np.array([[0, 10, 0.0], [0, 0, 0.0]])
    roots, planar = ccd.pair_roots(hx, ex, ey, np.array([[0, 1]]), 20.0)
    assert planar[0]
    a, h = ccd.planar_samples(hx, ex, ey, np.array([[0, 1]]), 20.0)
    # b is the segment x = 5a, y in [-a, 20a]; a crosses x = 5a at y = 5s, so
    # they meet while 5s <= 20a, i.e. t = a/s >= 1/4: alpha in [0.2425.., 1)
    expect = 0.25 / np.sqrt(1 + 0.0625)
    assert ccd.planar_earliest(a, h, 0.0, 1.0)[0] == pytest.approx(1.0, abs=1e-9)
    assert ccd.planar_earliest(a, h, 0.0, expect * (1 - 1e-6))[0] == -np.inf
    hi = expect * (1 + 1e-6)
    assert ccd.planar_earliest(a, h, 0.0, hi)[0] == pytest.approx(hi, rel=1e-9)


def test_parallel_collinear_overlap():
    e1, e2 = np.array([0, 0, 0.0]), np.array([2, 0, 0.0])
    e3, e4 = np.array([1, 0, 0.0]), np.array([3, 0, 0.0])
    assert ccd.segments_meet(e1, e2, e3, e4, 3.0)
    assert not ccd.segments_meet(e1, e2, e3 + [0, 1e-3, 0], e4 + [0, 1e-3, 0], 3.0)
    assert not ccd.segments_meet(e1, e2, e3 + [2, 0, 0], e4 + [2, 0, 0], 3.0)


def test_touching_endpoint_tolerance():
    """A segment end on the other segment counts, and so does one within the physical
    floor past it (a micrometre: two joints meeting end on end land a hair outside
    both by rounding); twice the floor past does not, nor lines a micrometre apart."""
    f = ccd.MEET_FLOOR
    e1, e2 = np.array([0, 0, 0.0]), np.array([100, 0, 0.0])
    e3, e4 = np.array([50, 0, 0.0]), np.array([50, 100, 0.0])
    assert ccd.segments_meet(e1, e2, e3, e4, 100.0)
    assert not ccd.segments_meet(e1, e2, e3 + [0, 0, f], e4 + [0, 0, f], 100.0)
    # end on end, the lines meeting 0.2 um past both (the torus 14x7's joints)
    P = np.array
    assert ccd.segments_meet(e1, e2, P([100 + 2e-4, 2e-4, 0]), P([100 + 2e-4, 100, 0]), 100.0)
    assert ccd.segments_meet(e1, e2, P([100 + f / 2, 100, 0]), P([100 + f / 2, 0, 0]), 100.0)
    assert not ccd.segments_meet(e1, e2, P([100 + 2 * f, 100, 0]), P([100 + 2 * f, 0, 0]), 100.0)


def test_range_end_excluded_and_included():
    """Collisions at alpha_max are excluded, at alpha_min included."""
    link = builtin_linkage("torus")
    det = detector.CollisionDetector(link)
    alpha, pair = det.earliest()
    assert alpha is not None
    assert det.earliest((link.alpha_range[0], alpha))[0] < alpha
    assert det.earliest((alpha, link.alpha_range[1]))[0] == pytest.approx(alpha)


def test_incremental_equals_full():
    link = random_linkage(5)
    det = detector.CollisionDetector(link)
    rng = np.random.default_rng(0)
    for _ in range(10):
        k = int(rng.integers(link.n_tracks))
        new = link.scaled(1.0)
        new.L = link.L.copy()
        new.L[k] *= rng.uniform(0.8, 1.1)
        det.update(new)
        assert det.earliest() == detector.CollisionDetector(new).earliest()
        link = new


def test_contraction_ratio_recomputes_from_file(tmp_path):
    from linkcad.files import write_json
    from linkcad.linkage.model import read_linkage

    link = builtin_linkage("torus")
    objective.evaluate(link)
    write_json(tmp_path / "linkage.json", link.to_dict())
    back = read_linkage(tmp_path / "linkage.json")
    alpha = back.extra["collision"]["alpha"]
    j = back.joints(alpha if alpha is not None else back.alpha_range[0])
    j0 = back.joints(back.alpha_range[1])
    ratio = np.prod(np.ptp(j, axis=0)) / np.prod(np.ptp(j0, axis=0))
    assert ratio == pytest.approx(back.extra["contraction_ratio"], rel=1e-12)
    assert detector.earliest_collision(back)[0] == alpha


# --- the compiled kernels against the numpy reference ---------------------------

@pytest.mark.parametrize("seed", range(4))
def test_kernels_match_numpy_reference(seed):
    from linkcad.collision import ccd_kernels as K

    link = random_linkage(seed)
    hx, ex, ey = ccd.arm_coordinates(link)
    rng = np.random.default_rng(seed)
    A = len(hx)
    pairs = np.unique(np.sort(rng.integers(A, size=(3000, 2)), axis=1), axis=0)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    ref, planar = ccd.pair_roots(hx, ex, ey, pairs, link.size)
    tols = ccd.TOLS
    buf = np.empty(2)
    for (i, j), r, pl in zip(pairs, ref, planar):
        n = K._solve_pair(hx, ex, ey, i, j, link.size, *tols, buf)
        assert (n < 0) == pl
        n = n - K.NEAR if n >= K.NEAR else n  # nearly planar: roots, and in-plane too
        if n >= 0:
            assert sorted(buf[:n]) == pytest.approx(sorted(r[np.isfinite(r)]), rel=1e-9, abs=1e-10)
    a, h = ccd.planar_samples(hx, ex, ey, pairs, link.size)
    a2, h2 = K.planar_solve(hx, ex, ey, pairs, link.size, tols)
    assert np.allclose(a, a2, rtol=1e-9, atol=1e-10) and (h == h2).all()


@pytest.mark.parametrize("seed", range(3))
def test_arm_state_kernel_and_done_helpers_match_numpy(seed):
    """The detector's compiled arm set-up, box union and done-matrix clearing
    against plain numpy."""

    link = random_linkage(seed)
    det = detector.CollisionDetector(link)
    hx, ex, ey = ccd.arm_coordinates(link)
    edge, joint = ccd.arm_keys(link)
    for a, b in ((det.hx, hx), (det.ex, ex), (det.ey, ey), (det._edge, edge), (det._joint, joint)):
        assert np.array_equal(a, b)
    assert det.size == link.size
    rng = np.random.default_rng(seed)
    lo = rng.normal(size=(50, 7, 3))
    hi = lo + rng.uniform(0, 1, size=lo.shape)
    ulo, uhi = np.empty((50, 3)), np.empty((50, 3))
    sweep_kernels.box_union(lo, hi, ulo, uhi)
    assert np.array_equal(ulo, lo.min(axis=1)) and np.array_equal(uhi, hi.max(axis=1))
    # symmetric done matrix with rows padded to whole words (A = 37 -> 40)
    A = 37
    done = np.zeros((A, 40), bool)
    m = np.triu(rng.uniform(size=(A, A)) < 0.2, 1)
    done[:, :A] = m | m.T
    arms = np.array([3, 17, 36, 5])
    ref = done.copy()
    ref[arms], ref[:, arms] = False, False
    sweep_kernels.clear_arms(done, done.view(np.uint64), arms)
    assert np.array_equal(done, ref)


def _known_reference(ha, hc, pa, ph, pc, lo, hi):
    """The detector's answer from its cache, in numpy (what kernels.known compiles)."""
    best, code = -np.inf, -1
    r = np.where((ha >= lo) & (ha < hi), ha, -np.inf)
    if len(r) and r.max() > -np.inf:
        best, code = r.max(), int(hc[r == r.max()].min())
    if len(pc):
        pv = ccd.planar_earliest(pa, ph, lo, hi)
        top = pv.max()
        if top > best or (top == best and top > -np.inf):
            c = int(pc[pv == top].min())
            code, best = (c if top > best else min(code, c)), top
    return best, code


@pytest.mark.parametrize("seed", range(6))
def test_known_kernel_matches_numpy(seed):

    rng = np.random.default_rng(seed)
    n, m = rng.integers(0, 40), rng.integers(0, 12)
    grid = np.round(rng.uniform(0, 1, 25), 2)  # coarse values: ties across both kinds
    ha, hc = rng.choice(grid, n), rng.integers(0, 500, n)
    pa = np.sort(rng.choice(np.r_[grid, 1 - 1e-12], (m, 19)), axis=1)
    ph, pc = rng.uniform(size=(m, 19)) < 0.3, rng.integers(0, 500, m)
    for lo, hi in ((0.0, 1.0), (0.2, 0.7), (0.35, 0.36), tuple(np.sort(rng.choice(grid, 2)))):
        got = sweep_kernels.known(ha.astype(float), hc.astype(np.int64), pa, ph, pc.astype(np.int64), lo, hi)
        assert (got[0], int(got[1])) == _known_reference(ha, hc, pa, ph, pc, lo, hi)


def _sampled_extent(hx, ex, ey, a_lo, a_hi, samples=4001):
    """Per arm: the min and max of every coordinate over densely sampled alpha."""
    al = np.linspace(a_lo, a_hi, samples)
    s = np.sqrt(1 - al * al)
    P = np.concatenate([ex[:, None] * al[None, :, None] + ey[:, None] * s[None, :, None],
                        hx[:, None] * al[None, :, None]], axis=1)
    return P.min(axis=1), P.max(axis=1)


@pytest.mark.parametrize("interval", [(0.6, 0.9), (0.0, 1.0), (0.95, 0.99), (0.1, 0.3)])
def test_swept_boxes_contain_the_motion(interval):
    # endpoints with x, y both negative reach their minimum inside the interval
    # (phi = atan2(-y, -x)): a box from the ends alone misses it
    from linkcad.collision.broadphase import swept_boxes

    rng = np.random.default_rng(1)
    hx, ex, ey = (rng.normal(size=(3000, 3)) for _ in range(3))
    lo_s, hi_s = _sampled_extent(hx, ex, ey, *interval)
    b = swept_boxes(hx, ex, ey, *interval)
    assert (b[:, 0] <= lo_s + 1e-12).all() and (b[:, 1] >= hi_s - 1e-12).all()
    # tight: no more than the sampling's own error
    assert np.abs(b[:, 0] - lo_s).max() < 1e-3 and np.abs(b[:, 1] - hi_s).max() < 1e-3
    # the compiled twin, over a grid of intervals, inflated by tol
    grid = np.array([interval[1], 0.5 * (interval[0] + interval[1]), interval[0]])
    lo, hi = np.empty((3000, 2, 3)), np.empty((3000, 2, 3))
    sweep_kernels.swept_boxes_into(hx, ex, ey, np.arange(3000), grid, 0.25, lo, hi)
    for k in range(2):
        ref = swept_boxes(hx, ex, ey, grid[k + 1], grid[k])
        assert np.allclose(lo[:, k], ref[:, 0] - 0.25, atol=1e-12)
        assert np.allclose(hi[:, k], ref[:, 1] + 0.25, atol=1e-12)


def test_node_move_incremental_equals_full():
    """A node move re-solves nearby tracks only; the cache then equals a fresh run."""
    from conftest import builtin_linkage_and_graph

    from linkcad.bench.ccd import node_move

    link, graph = builtin_linkage_and_graph("torus")
    det = detector.CollisionDetector(link)
    det.earliest()
    rng = np.random.default_rng(3)
    for _ in range(6):
        k = int(rng.integers(len(graph.nodes)))
        new, ring = node_move(graph, link, k, rng.normal(size=3) * 2.0)
        N = len(graph.nodes)
        far = np.all(new.n[:N] == link.n[:N], axis=1)
        assert far.any() or ring is None  # untouched tracks stay bit for bit
        det.update(new)
        assert det.earliest() == detector.CollisionDetector(new).earliest()


def test_incremental_follows_arms_that_change_side():
    """A node move can turn a track so that build_linkage gives an arm the other
    endpoint (side): its never-count pairs change, and the cache must follow."""
    from linkcad.bench.ccd import node_move
    from linkcad.graph.model import LinkageGraph

    link = random_linkage(5)
    N = int((link.track_node >= 0).sum())
    graph = LinkageGraph(link.p[:N], link.unit_edge[::2], link.L[:N])
    det = detector.CollisionDetector(link)
    det.earliest()
    rng = np.random.default_rng(0)
    flipped = 0
    for _ in range(12):
        k = int(rng.integers(N))
        new, _ = node_move(graph, link, k, rng.normal(size=3) * 0.02 * link.size)
        flipped += int((ccd.arm_keys(new)[1] != det._joint).sum())
        det.update(new)
        assert det.earliest() == detector.CollisionDetector(new).earliest()
    assert flipped > 0  # the case this test is for did occur


@pytest.mark.parametrize("seed", range(3))
def test_trial_copies_from_a_deep_search(seed):
    """The optimiser's pattern: copies of one searched detector take trial updates
    that move few arms (subset solve over every searched interval), about half
    (the same) and nearly all (fresh sweep down to the old floor); each equals a
    fresh run on every query range, and the base is left as it was."""
    link = random_linkage(seed)
    base = detector.CollisionDetector(link)
    first = base.earliest()
    rng = np.random.default_rng(seed)
    lo, hi = link.alpha_range
    for frac in (0.05, 0.5, 1.0):
        new = link.scaled(1.0)
        k = rng.choice(link.n_tracks, max(1, int(frac * link.n_tracks)), replace=False)
        new.L = link.L.copy()
        new.L[k] *= rng.uniform(0.7, 1.2, len(k))
        new.v = link.v + rng.normal(size=link.v.shape) * 1e-3 * link.size * (frac > 0.9)
        det = base.copy().update(new)
        fresh = detector.CollisionDetector(new)
        for rng_q in (None, (lo, 0.5 * (lo + hi)), (0.5 * (lo + hi), hi)):
            assert det.earliest(rng_q) == detector.CollisionDetector(new).earliest(rng_q)
        assert det.earliest() == fresh.earliest()
    assert base.earliest() == first == detector.CollisionDetector(link).earliest()


def test_kernels_resume_when_their_result_buffers_fill(monkeypatch):
    """The sweep kernels stop when their buffers are full and go on when called
    again; with 4-entry buffers (hundreds of refills) the answers and the cache
    equal those of the default size, full search and updates alike."""
    link = random_linkage(0)
    new = link.scaled(1.0)
    new.L = link.L * np.where(np.arange(link.n_tracks) % 5 == 0, 1.1, 1.0)
    ref = detector.CollisionDetector(link)
    ref_a = ref.earliest()
    ref_b = ref.copy().update(new).earliest()
    monkeypatch.setattr(detector, "RESULT_CAP", 4)
    det = detector.CollisionDetector(link)
    assert det.earliest() == ref_a
    assert np.array_equal(np.sort(det._hit_code), np.sort(ref._hit_code))
    assert det.copy().update(new).earliest() == ref_b == detector.CollisionDetector(new).earliest()


@pytest.mark.parametrize("cap", [None, 4])
@pytest.mark.parametrize("seed", range(3))
def test_updates_that_move_every_arm_a_little(seed, cap, monkeypatch):
    """After a node move the track solve nudges every arm (~1e-5 x size): arms
    within their boxes' slack keep them and their pairs are solved again; once
    the nudges add up past the slack the arms get new boxes. Every answer
    equals a fresh run, the small-move path is taken, and the slack is crossed."""
    if cap is not None:
        monkeypatch.setattr(detector, "RESULT_CAP", cap)
    link = random_linkage(seed)
    det = detector.CollisionDetector(link)
    det.earliest()
    rng = np.random.default_rng(seed)
    size, kept, renewed = link.size, 0, 0
    for step in range(14):
        new = link.scaled(1.0)
        eps = 4e-5 * size
        new.v = link.v + rng.normal(size=link.v.shape) * eps
        new.p = link.p + rng.normal(size=link.p.shape) * eps
        if step % 3 == 2:  # and one track far
            k = int(rng.integers(link.n_tracks))
            new.L = link.L.copy()
            new.L[k] *= 0.85
        det.update(new)
        kept += int(det._drift.max() > 0)
        if step % 3 != 2:  # arms whose nudges added up past the slack
            renewed += int((det._drift == 0).sum())
        assert det.earliest() == detector.CollisionDetector(new).earliest()
        link = new
    assert kept >= 10 and renewed > 0
