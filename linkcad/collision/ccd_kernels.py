"""Compiled closed form of the bar CCD per pair (numba).

The same mathematics as :func:`linkcad.collision.ccd.pair_roots` and
:func:`linkcad.collision.ccd.segments_meet` (the numpy reference, which the
tests hold these kernels to), written per pair so that a sort and sweep
(:mod:`linkcad.collision.sweep_kernels`) can solve each candidate as it
finds it, with no temporaries. Pairs coplanar for every alpha are reported
and solved by :func:`planar_solve` (the compiled twin of
:func:`linkcad.collision.ccd.planar_samples`).
"""

import numpy as np
from numba import njit

NEAR = 8  # _solve_pair returns NEAR + n for a nearly planar pair with n roots
PARAM_TOL = 1e-9  # as ccd.PARAM_TOL (the tests hold the two equal)

# 3-vectors are tuples here: numba keeps them on the stack (arrays would be
# heap-allocated per pair, which costs more than the mathematics)
@njit(cache=True, inline="always")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True, inline="always")
def _axpy(a, x, y):
    """a x + y."""
    return (a * x[0] + y[0], a * x[1] + y[1], a * x[2] + y[2])


@njit(cache=True, inline="always")
def _row(m, i):
    return (m[i, 0], m[i, 1], m[i, 2])


@njit(cache=True)
def quadratic_roots(q2, q1, q0):
    """Real roots t >= 0 of q2 t^2 + q1 t + q0 (NaN for none), as in ccd.quadratic_roots."""
    disc = q1 * q1 - 4 * q2 * q0
    tiny = 1e-12 * (q1 * q1 + abs(4 * q2 * q0))
    if disc < 0 and disc >= -tiny:
        disc = 0.0
    if disc < 0:
        sq = np.nan
    else:
        sq = np.sqrt(disc)
    q = -0.5 * (q1 + (1.0 if q1 >= 0 else -1.0) * sq)
    if q2 != 0:
        r1 = q / q2
    elif q1 != 0:
        r1 = -q0 / q1
    else:
        r1 = np.nan
    r2 = q0 / q if (q2 != 0 and q != 0) else np.nan
    if not r1 >= 0:
        r1 = np.nan
    if not r2 >= 0:
        r2 = np.nan
    return r1, r2


@njit(cache=True)
def segments_meet(e1, e2, e3, e4, dist_tol, floor):
    """Scalar twin of ccd.segments_meet for one pair of segments (3-tuples); ``floor``
    (mm, ccd.MEET_FLOOR as ``TOLS[1]``) is how far past their ends they may meet."""
    d1, d2, r = _sub(e2, e1), _sub(e4, e3), _sub(e1, e3)
    a, e, b = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2)
    c, f = _dot(d1, r), _dot(d2, r)
    den = a * e - b * b
    ta = max(PARAM_TOL, floor / np.sqrt(max(a, 1e-300)))
    tb = max(PARAM_TOL, floor / np.sqrt(max(e, 1e-300)))
    if den > 1e-14 * a * e:
        sa = (b * f - c * e) / den
        sb = (a * f - b * c) / den
        if not (sa >= -ta and sa <= 1 + ta and sb >= -tb and sb <= 1 + tb):
            return False
        g = _sub(_axpy(sa, d1, e1), _axpy(sb, d2, e3))
        return np.sqrt(_dot(g, g)) <= dist_tol
    aa = max(a, 1e-300)  # parallel: collinear and overlapping
    t3, t4 = _dot(_sub(e3, e1), d1) / aa, _dot(_sub(e4, e1), d1) / aa
    g = _sub(e3, _axpy(t3, d1, e1))
    return np.sqrt(_dot(g, g)) <= dist_tol and max(t3, t4) >= -ta and min(t3, t4) <= 1 + ta


@njit(cache=True, inline="always")
def _solve_pair(hx, ex, ey, i, j, size, dist_tol, floor, plane_tol, alpha_collapse,
                near_tol, out):
    """Verified collision alphas of arms i, j into out[0:2].

    Returns the number of roots; -1 if planar (no roots); ``NEAR + n`` if
    nearly planar (``|b| <= near_tol x size^3``): n roots, and the pair is to
    be solved in-plane as well (see :data:`linkcad.collision.ccd.NEAR_PLANE_TOL`).
    """
    hi_, ei, yi = _row(hx, i), _row(ex, i), _row(ey, i)
    hj, ej, yj = _row(hx, j), _row(ex, j), _row(ey, j)
    X2, Y2 = _sub(ei, hi_), yi
    X3 = _sub(hj, hi_)
    X4, Y4 = _sub(ej, hi_), yj
    c34 = _cross(X3, X4)
    c3y = _cross(X3, Y4)
    b3 = _dot(X2, c34)
    b2 = _dot(Y2, c34) + _dot(X2, c3y)
    b1 = _dot(Y2, c3y)
    s3 = size ** 3
    big = max(abs(b3), max(abs(b2), abs(b1)))
    if big <= plane_tol * s3:
        return -1
    near = NEAR if big <= near_tol * s3 else 0
    r1, r2 = quadratic_roots(b3, b2, b1)
    n = 0
    for t in (r1, r2):
        if np.isinf(t):
            continue
        a = t / np.sqrt(1 + t * t)
        if not (a > alpha_collapse and a < 1):
            continue
        s = np.sqrt(max(1 - a * a, 0.0))
        z = (0.0, 0.0, 0.0)
        if segments_meet(_axpy(a, hi_, z), _axpy(s, yi, _axpy(a, ei, z)), _axpy(a, hj, z),
                         _axpy(s, yj, _axpy(a, ej, z)), dist_tol * size, floor):
            out[n] = a
            n += 1
    return near + n


@njit(cache=True, inline="always")
def visit(hx, ex, ey, i, j, done, size, tols, buf, hc, ha, nh, pc, npl):
    """Solve the pair (i < j, counting, not done) and record it: hit codes i A + j
    in ``hc`` and alphas in ``ha`` from index nh, planar codes in ``pc`` from npl.

    The kernels write into caller-given buffers and return only counts:
    numba boxes a returned array through a Python call, where a Ctrl-C would
    surface as a SystemError instead of a KeyboardInterrupt.
    Returns the new (nh, npl).
    """
    done[i, j] = done[j, i] = True  # symmetric: an arm's pairs are one contiguous row
    return record(hx, ex, ey, i, j, size, tols, buf, hc, ha, nh, pc, npl)


@njit(cache=True, inline="always")
def record(hx, ex, ey, i, j, size, tols, buf, hc, ha, nh, pc, npl):
    """Solve the pair (i < j) and append its hits or its planar code; the new (nh, npl)."""
    n = _solve_pair(hx, ex, ey, i, j, size, tols[0], tols[1], tols[2], tols[3], tols[4], buf)
    code = i * hx.shape[0] + j
    if n < 0 or n >= NEAR:
        pc[npl] = code
        npl += 1
        n = max(n - NEAR, 0)
    for k in range(n):
        hc[nh], ha[nh] = code, buf[k]
        nh += 1
    return nh, npl


@njit(cache=True, inline="always")
def full(hc, nh, pc, npl):
    """No room for one more pair (two hits or one planar code)?"""
    return nh + 2 > hc.shape[0] or npl + 1 > pc.shape[0]


@njit(cache=True)
def _scale(a, x):
    return (a * x[0], a * x[1], a * x[2])


@njit(cache=True)
def _planar_pair(hx, ex, ey, i, j, size, tols, alpha, hit):
    """Scalar twin of ccd.planar_samples for one pair: fills alpha (19,), hit (19,)."""
    z = (0.0, 0.0, 0.0)
    px = (_row(hx, i), _row(ex, i), _row(hx, j), _row(ex, j))
    py = (z, _row(ey, i), z, _row(ey, j))
    s5 = np.sqrt(0.75)
    H1, E1 = _scale(0.5, px[0]), _axpy(s5, py[1], _scale(0.5, px[1]))
    H2, E2 = _scale(0.5, px[2]), _axpy(s5, py[3], _scale(0.5, px[3]))
    d1, d2 = _sub(E1, H1), _sub(E2, H2)
    N = _cross(d1, d2)
    weak = 1e-9 * size * size
    for c in (_cross(d1, _sub(H2, H1)), _cross(d1, _sub(E2, H1)), _cross(d2, _sub(H1, H2))):
        if np.sqrt(_dot(N, N)) < weak:
            N = c
    top = 1 - 1e-12
    r = np.full(10, top)
    r[0] = tols[3]  # ALPHA_COLLAPSE
    k = 2
    for p, q, s in ((0, 1, 2), (0, 1, 3), (2, 3, 0), (2, 3, 1)):
        A, B = _sub(px[q], px[p]), _sub(py[q], py[p])
        C, D = _sub(px[s], px[p]), _sub(py[s], py[p])
        AD, BC = _cross(A, D), _cross(B, C)
        t1, t2 = quadratic_roots(_dot(N, _cross(A, C)), _dot(N, (AD[0] + BC[0], AD[1] + BC[1],
                                                                AD[2] + BC[2])),
                                 _dot(N, _cross(B, D)))
        for t in (t1, t2):
            a = t / np.sqrt(1 + t * t)
            if a > tols[3] and a < top:
                r[k] = a
            k += 1
    r = np.sort(r)
    for m in range(10):  # roots and the midpoints between them, interleaved: sorted
        alpha[2 * m] = r[m]
    for m in range(9):
        alpha[2 * m + 1] = 0.5 * (r[m] + r[m + 1])
    hit[0] = False  # the collapse onto the centre, see ccd.planar_samples
    last = 0
    for m in range(1, 19):
        a = alpha[m]
        if a >= top:  # the 1- end samples take the last answer below them
            hit[m] = hit[last]
            continue
        last = m
        s = np.sqrt(max(1 - a * a, 0.0))
        hit[m] = segments_meet(_scale(a, px[0]), _axpy(s, py[1], _scale(a, px[1])),
                               _scale(a, px[2]), _axpy(s, py[3], _scale(a, px[3])),
                               tols[0] * size, 0.0)  # (a sample's hit spans its piece)


@njit(cache=True)
def planar_solve(hx, ex, ey, pairs, size, tols):
    """In-plane solve of pairs coplanar for every alpha: (K, 19) alphas and hits."""
    K = len(pairs)
    alpha, hit = np.empty((K, 19)), np.empty((K, 19), np.bool_)
    for k in range(K):
        _planar_pair(hx, ex, ey, pairs[k, 0], pairs[k, 1], size, tols, alpha[k], hit[k])
    return alpha, hit
