"""Closed-form continuous collision detection of the bars (paper 5.1): the pair solve.

Bars are zero-thickness arms (endpoint-to-hinge segments). Relative to the
centre, every point moves as ``alpha x + s y`` with ``s = sqrt(1 - alpha^2)``
(hinges: y = 0). With both hinges as e1, e3 the coplanarity determinant is
``alpha s^2 (b3 t^2 + b2 t + b1)`` with ``t = alpha / s = cot(theta / 2)``: a
quadratic in t, solved without squaring, so there are no spurious roots. A
root counts only if the two segments really meet there: the lines within
``DIST_TOL x size`` at points on both segments or within ``MEET_FLOOR`` (a
micrometre) of their ends.

Degenerate cases:

- pairs coplanar for every alpha (all |b| <= PLANE_TOL x size^3; e.g. two
  graph edges in one symmetry plane) are solved in-plane: the four
  orientation tests are quadratics in t too; their roots split (0, 1) into
  pieces on which the segments either cross or not;
- nearly planar pairs (all |b| <= NEAR_PLANE_TOL x size^3, e.g.
  mirror-image arms of a symmetric design, coplanar only to the design's
  precision) get both: their roots and the in-plane solve (each verifies
  its hits in 3D, so the union invents none);
- parallel or collinear arms at a root: collinear overlap test;
- double roots (touching) and b3 = 0 (linear) come out of the stable
  quadratic formula.

Pairs that never count: arms of one bar or one scissor unit (they share the
hinge); arms sharing an endpoint joint (same track and side); arms of the two
units of one graph edge (coplanar, layered apart in fabrication). The
search range is ``[alpha_min, alpha_max)``: alpha_max itself is excluded, and
so is alpha = 0, where every hinge meets the centre (with the tolerances,
every alpha <= ALPHA_COLLAPSE = 1e-9 is that collapse, not a collision).

This module is the numpy reference of the pair solve; the compiled twins are
in :mod:`linkcad.collision.ccd_kernels`, the cached search over all pairs in
:mod:`linkcad.collision.detector`.
"""

import numpy as np


PARAM_TOL = 1e-9  # the line parameters' slack past an end, whatever the floor
DIST_TOL = 1e-7
PLANE_TOL = 1e-11
# symmetric designs are solved to ~1e-9 x size, so mirror-image arms (coplanar
# for every alpha in theory) come out at |b| ~ 1e-10 x size^3: their polynomial
# is noise and its roots missed the in-plane crossing (torus 6x4, M3 joints,
# alpha 0.7256); pairs up to this get the roots and the in-plane solve
NEAR_PLANE_TOL = 1e-8
ALPHA_COLLAPSE = 1e-9
MEET_FLOOR = 1e-3  # mm: arms passing within a micrometre meet, whatever the size
INTERVALS = 16
TOLS = np.array([DIST_TOL, MEET_FLOOR, PLANE_TOL, ALPHA_COLLAPSE,  # as the kernels take them
                  NEAR_PLANE_TOL])


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def arm_coordinates(linkage):
    """Per arm: hinge x, endpoint x and y relative to the centre, (2B, 3) each, mm."""
    arms = linkage.arms()
    c = linkage.center
    hx = linkage.v[arms[:, 2]] - c
    ex = linkage.p[arms[:, 0]] - c
    ey = arms[:, 1, None] * linkage.L[arms[:, 0], None] * linkage.n[arms[:, 0]]
    return hx, ex, ey


def arm_keys(linkage):
    """Per arm: its graph edge and its endpoint joint, (2B,) int each.

    Pairs with equal edge (same unit, or the two units of one edge) or equal
    joint (same track and side) never count.
    """
    arms = linkage.arms()
    edge = linkage.bar_unit[arms[:, 3]] // 2  # units 2e, 2e+1 belong to graph edge e
    return edge, 2 * arms[:, 0] + (arms[:, 1] > 0)


def _closest_params(e1, e2, e3, e4):
    d1, d2, r = e2 - e1, e4 - e3, e1 - e3
    a, e, b = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2)
    c, f = _dot(d1, r), _dot(d2, r)
    den = a * e - b * b
    par = den <= 1e-14 * a * e
    den = np.where(par, 1.0, den)
    sa = (b * f - c * e) / den
    sb = (a * f - b * c) / den
    return sa, sb, par


def segments_meet(e1, e2, e3, e4, size, floor=MEET_FLOOR):
    """Do segments [e1, e2] and [e3, e4] meet? (...,) bool.

    Their lines must pass within ``DIST_TOL x size`` (the design's precision),
    at points on both segments or within ``MEET_FLOOR`` of their ends: two
    joints meeting end on end land a hair outside both lines' parameter
    ranges by rounding, and a micrometre apart they collide in any real
    linkage. Parallel segments: collinear and overlapping, to the same
    tolerances. The in-plane solve asks with ``floor=0``: it reads a sample's
    hit as a crossing over the piece between the orientation roots around it.
    """
    sa, sb, par = _closest_params(e1, e2, e3, e4)
    la = np.sqrt(np.maximum(_dot(e2 - e1, e2 - e1), 1e-300))
    lb = np.sqrt(np.maximum(_dot(e4 - e3, e4 - e3), 1e-300))
    ta, tb = np.maximum(PARAM_TOL, floor / la), np.maximum(PARAM_TOL, floor / lb)
    pa = e1 + sa[..., None] * (e2 - e1)
    pb = e3 + sb[..., None] * (e4 - e3)
    hit = (sa >= -ta) & (sa <= 1 + ta) & (sb >= -tb) & (sb <= 1 + tb)
    hit &= np.linalg.norm(pa - pb, axis=-1) <= DIST_TOL * size
    if par.any():  # parallel: collinear and overlapping
        d1 = e2 - e1
        a = np.maximum(_dot(d1, d1), 1e-300)
        t3, t4 = _dot(e3 - e1, d1) / a, _dot(e4 - e1, d1) / a
        foot = e1 + t3[..., None] * d1
        line = np.linalg.norm(e3 - foot, axis=-1) <= DIST_TOL * size
        overlap = (np.maximum(t3, t4) >= -ta) & (np.minimum(t3, t4) <= 1 + ta)
        hit = np.where(par, line & overlap, hit)
    return hit


def positions(hx, ex, ey, alpha):
    s = np.sqrt(np.clip(1 - alpha * alpha, 0, None))[..., None]
    return hx * alpha[..., None], ex * alpha[..., None] + ey * s


def quadratic_roots(q2, q1, q0):
    """Real roots t >= 0 of q2 t^2 + q1 t + q0, as (P, 2) with NaN for none."""
    disc = q1 * q1 - 4 * q2 * q0
    tiny = 1e-12 * (q1 * q1 + np.abs(4 * q2 * q0))
    double = (disc < 0) & (disc >= -tiny)
    disc = np.where(double, 0.0, disc)
    sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
    q = -0.5 * (q1 + np.where(q1 >= 0, 1.0, -1.0) * sq)
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = np.where(q2 != 0, q / q2, np.where(q1 != 0, -q0 / q1, np.nan))
        r2 = np.where((q2 != 0) & (q != 0), q0 / q, np.nan)
    roots = np.stack([r1, r2], axis=-1)
    return np.where(roots >= 0, roots, np.nan)


def pair_roots(hx, ex, ey, pairs, size):
    """Collision alphas in (0, 1) of each pair, non-planar pairs only.

    Returns
    -------
    alphas : (P, 2) float
        Verified collision alphas, NaN where none.
    planar : (P,) bool
        Pairs coplanar for every alpha (solve with :func:`planar_samples`).
    """
    i, j = pairs[:, 0], pairs[:, 1]
    h1 = hx[i]
    X2, Y2 = ex[i] - h1, ey[i]
    X3 = hx[j] - h1
    X4, Y4 = ex[j] - h1, ey[j]
    c34 = np.cross(X3, X4)
    c3y = np.cross(X3, Y4)
    b3 = _dot(X2, c34)
    b2 = _dot(Y2, c34) + _dot(X2, c3y)
    b1 = _dot(Y2, c3y)
    s3 = size ** 3
    planar = (np.abs(b3) <= PLANE_TOL * s3) & (np.abs(b2) <= PLANE_TOL * s3) & \
             (np.abs(b1) <= PLANE_TOL * s3)
    t = quadratic_roots(b3, b2, b1)
    alpha = t / np.sqrt(1 + t * t)
    alpha = np.where(np.isinf(t), np.nan, alpha)
    out = np.full(alpha.shape, np.nan)
    for k in range(2):
        a = alpha[:, k]
        ok = np.isfinite(a) & (a > ALPHA_COLLAPSE) & (a < 1) & ~planar
        if ok.any():
            idx = np.flatnonzero(ok)
            ii, jj = i[idx], j[idx]
            ak = a[idx]
            H1, E1 = positions(hx[ii], ex[ii], ey[ii], ak)
            H2, E2 = positions(hx[jj], ex[jj], ey[jj], ak)
            hit = segments_meet(H1, E1, H2, E2, size)
            out[idx[hit], k] = ak[hit]
    return out, planar


def planar_samples(hx, ex, ey, pairs, size):
    """In-plane solve for pairs that are coplanar for every alpha.

    The four orientation tests (each endpoint against the other segment's
    line) are quadratics in t; between consecutive roots the answer "the
    segments meet" is constant, so testing at every root and at the
    midpoints between them decides it everywhere in (0, 1).

    Returns
    -------
    alpha : (K, 19) float
        Sorted test alphas (roots, midpoints, the ends 0+ and 1-).
    hit : (K, 19) bool
        Whether the segments meet there; consecutive hits are a hit interval.
    """
    i, j = pairs[:, 0], pairs[:, 1]
    P = {"e1": (hx[i], 0 * hx[i]), "e2": (ex[i], ey[i]),
         "e3": (hx[j], 0 * hx[j]), "e4": (ex[j], ey[j])}
    H1, E1 = positions(hx[i], ex[i], ey[i], np.full(len(i), 0.5))
    H2, E2 = positions(hx[j], ex[j], ey[j], np.full(len(i), 0.5))
    cands = [np.cross(E1 - H1, E2 - H2), np.cross(E1 - H1, H2 - H1), np.cross(E1 - H1, E2 - H1),
             np.cross(E2 - H2, H1 - H2)]
    N = cands[0]
    for c in cands[1:]:  # first usable normal of the common plane
        weak = np.linalg.norm(N, axis=1) < 1e-9 * size * size
        N = np.where(weak[:, None], c, N)
    roots = [np.full((len(i), 1), ALPHA_COLLAPSE), np.full((len(i), 1), 1 - 1e-12)]
    for p, q, r in (("e1", "e2", "e3"), ("e1", "e2", "e4"), ("e3", "e4", "e1"),
                    ("e3", "e4", "e2")):
        A, B = P[q][0] - P[p][0], P[q][1] - P[p][1]
        C, D = P[r][0] - P[p][0], P[r][1] - P[p][1]
        t = quadratic_roots(_dot(N, np.cross(A, C)),
                             _dot(N, np.cross(A, D) + np.cross(B, C)), _dot(N, np.cross(B, D)))
        a = t / np.sqrt(1 + t * t)
        roots.append(np.where((a > ALPHA_COLLAPSE) & (a < 1 - 1e-12), a, np.nan))
    r = np.sort(np.concatenate(roots, axis=1), axis=1)  # NaN last
    r = np.where(np.isnan(r), 1 - 1e-12, r)
    mids = 0.5 * (r[:, 1:] + r[:, :-1])
    alpha = np.sort(np.concatenate([r, mids], axis=1), axis=1)
    K, S = alpha.shape
    rep = lambda x: np.repeat(x, S, axis=0)  # noqa: E731
    H1, E1 = positions(rep(hx[i]), rep(ex[i]), rep(ey[i]), alpha.ravel())
    H2, E2 = positions(rep(hx[j]), rep(ex[j]), rep(ey[j]), alpha.ravel())
    hit = segments_meet(H1, E1, H2, E2, size, floor=0.0).reshape(K, S)
    # the 0+ end sample is the collapse onto the centre (alpha = 0 is excluded):
    # every arm is there within tolerance, which says nothing about the pair
    hit[:, 0] = False
    # the 1- end samples: the two endpoints of a track meet at alpha = 1
    # (excluded) and are within tolerance just below it, so the end decides
    # nothing; no root lies above the last sample below it, so that one's
    # answer holds up to the end
    top = alpha >= 1 - 1e-12
    below = hit[np.arange(K), (~top).sum(axis=1) - 1]
    hit = np.where(top, below[:, None], hit)
    return alpha, hit


def planar_earliest(alpha, hit, lo, hi):
    """Per row: largest alpha in [lo, hi) inside a hit interval (-inf if none).

    The numpy reference of the planar part of :func:`linkcad.collision.sweep_kernels.known`
    (the tests hold the kernel to it).
    """
    pt = np.where(hit & (alpha >= lo) & (alpha < hi), alpha, -np.inf).max(axis=1, initial=-np.inf)
    span = hit[:, :-1] & hit[:, 1:] & (alpha[:, 1:] >= lo) & (alpha[:, :-1] < hi)
    sv = np.where(span, np.minimum(alpha[:, 1:], hi), -np.inf).max(axis=1, initial=-np.inf)
    # a value equal to hi is excluded (half-open range); just below it counts
    sv = np.where(sv >= hi, np.nextafter(hi, -np.inf), sv)
    return np.maximum(pt, sv)


