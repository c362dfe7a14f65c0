"""Tracks (paper 4.1-4.2): expanding directions and track lengths.

A track ``(p, n, L)`` carries a pair of endpoints; two tracks joined by a graph
edge must be coplanar, ``(n_i x n_j) . (p_i - p_j) = 0``.
"""

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.vectors import cross


class TracksError(LinkcadError):
    """The graph's tracks cannot be made coplanar (an edge too many, or badly placed)."""


def coplanarity_residuals(points, edges, normals):
    """Signed coplanarity residual per edge, mm.

    Parameters
    ----------
    points : (n, 3) float, mm
    edges : (m, 2) int
    normals : (n, 3) float, unit

    Returns
    -------
    r : (m,) float, mm
        ``(n_i x n_j) . (p_i - p_j)``.
    """
    i, j = edges[:, 0], edges[:, 1]
    return np.einsum("ij,ij->i", cross(normals[i], normals[j]), points[i] - points[j])


def _tangent_basis(n):
    """(n, 3), (n, 3): two unit vectors orthogonal to each row of n."""
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    t1 = cross(n, np.broadcast_to(helper, n.shape))
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, cross(n, t1)


def expanding_directions(points, edges, normals, tol=None, max_iter=60, free=None):
    """Solve E_n = sum ((n_i x n_j) . (p_i - p_j))^2 = 0 near the surface normals.

    Gauss-Newton on the sphere with minimum-norm steps: from the surface
    normals, each step is the smallest rotation of the directions that zeroes
    the linearised residuals, so the result is the coplanar set of directions
    nearest the normals (to first order). The system is underdetermined
    whenever the graph has fewer edges than twice its nodes, as in the paper.

    Parameters
    ----------
    points : (n, 3) float, mm
    edges : (m, 2) int
    normals : (n, 3) float
        Initial directions (surface normals); need not be unit.
    tol : float, mm
        Stop when every |residual| <= tol; default 1e-12 x model size.
    free : (n,) bool, optional
        Only these directions may change (the rest stay exactly as given);
        only the edges that touch them are solved. Default: all.

    Returns
    -------
    n : (n, 3) float, unit
        Expanding directions, oriented like ``normals``.
    info : dict
        ``max_residual`` (mm), ``max_normal_angle_deg``, ``iterations``.

    Raises
    ------
    LinkcadError
        When the residual cannot be zeroed; names the worst edges. With
        ``free`` nothing is raised: check ``info["max_residual"]`` (over the
        edges solved) and widen ``free`` if it is too large.
    """
    points = np.asarray(points, float)
    edges = np.asarray(edges, np.int64)
    n0 = np.array(normals, float)
    free = None if free is None else np.asarray(free, bool)
    unit = slice(None) if free is None else free
    n0[unit] /= np.linalg.norm(n0[unit], axis=1, keepdims=True)
    size = float(np.ptp(points, axis=0).max()) or 1.0
    tol = 1e-12 * size if tol is None else tol
    if free is None:
        n, r, it = _solve(points, edges, n0, np.ones(len(points), bool), tol, max_iter)
        if np.abs(r).max(initial=0.0) > max(tol, 1e-9 * size):
            m = len(edges)
            worst = np.argsort(-np.abs(r))[:5]
            raise TracksError(
                f"tracks cannot be made coplanar: residual {np.abs(r).max():.3g} mm after "
                f"{it} iterations ({m} edges for {len(points)} nodes); worst edges "
                f"{[edges[k].tolist() for k in worst]}", item="edges",
                fix="remove one of the listed edges, or move its nodes")
    else:  # only the edges touching free nodes change; fixed n stay bit-exact
        n, r, it = _solve(points, edges[free[edges[:, 0]] | free[edges[:, 1]]], n0, free,
                          tol, max_iter)
    flip = np.einsum("ij,ij->i", n, n0) < 0  # orient like the given normals
    n[flip] *= -1
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n, n0), -1, 1)))
    return n, {"max_residual": float(np.abs(r).max(initial=0.0)),
               "max_normal_angle_deg": float(angle.max()), "iterations": it}


def resolve_near(points, edges, normals, hops, tol, rings=(1, 2, 3, 4, 6, None)):
    """Re-solve directions after nodes moved, widening the free region until coplanar.

    Parameters
    ----------
    points : (n, 3) float, mm
        With the moved nodes at their new positions.
    normals : (n, 3) float, unit
        The directions before the move (the start, and kept where not freed).
    hops : (n,) float
        Graph distance of every node from the moved ones.
    tol : float, mm
        Largest coplanarity residual accepted.
    rings : sequence of int or None
        Hops freed in turn; None frees every node.

    Returns
    -------
    n : (n, 3) float
        The last solve's directions.
    ring : int or None
        The ring that sufficed.
    ok : bool
        False when even the last ring left a residual above tol.
    """
    for k, r in enumerate(rings):
        free = np.ones(len(points), bool) if r is None else hops <= r
        if k < len(rings) - 1 and not _linearly_feasible(points, edges, normals, free):
            continue  # a ring the linearised system cannot satisfy: skip its solve
        n, info = expanding_directions(points, edges, normals, free=free)
        if info["max_residual"] <= tol:
            return n, r, True
    return n, r, False


def _linearly_feasible(points, edges, n0, free, rel=1e-6):
    """Can the free directions zero the residuals to first order (least squares)?"""
    edges = edges[free[edges[:, 0]] | free[edges[:, 1]]]
    r = coplanarity_residuals(points, edges, n0)
    if not len(r) or np.abs(r).max() == 0:
        return True
    fid, col = _free_columns(free)
    J = _jacobian(points, edges, n0, fid, col)[0]
    # the solver's own regularised minimum-norm step (3x cheaper than an SVD
    # lstsq, same verdicts on 548 beanbag rings); the test of the step is exact
    x = _row_space_step(J, _row_gram(J), r, 1e-12)
    return np.linalg.norm(J @ x + r) <= rel * np.linalg.norm(r)


def _row_gram(J):
    """J J^T and its mean diagonal (the damping's scale)."""
    JJ = J @ J.T
    return JJ, max(np.trace(JJ) / len(JJ), 1e-300)


def _row_space_step(J, gram, r, mu):
    """Levenberg-Marquardt step in the row space: -J^T (J J^T + mu scale I)^-1 r."""
    JJ, scale = gram
    return J.T @ np.linalg.solve(JJ + mu * scale * np.eye(len(r)), -r)


def _free_columns(free):
    """Free node ids and each node's column pair in the Jacobian (-1: fixed)."""
    fid = np.flatnonzero(free)
    col = np.full(len(free), -1)
    col[fid] = np.arange(len(fid))
    return fid, col


def _jacobian(points, edges, n, fid, col):
    """d residuals / d (two tangent angles per free direction), (m, 2 f); and the bases."""
    i, j = edges[:, 0], edges[:, 1]
    d = points[i] - points[j]
    rows = np.arange(len(edges))
    t1, t2 = _tangent_basis(n[fid])
    J = np.zeros((len(edges), 2 * len(fid)))
    for ends, g in ((i, cross(n[j], d)), (j, cross(d, n[i]))):  # dr/dn_end
        ok = col[ends] >= 0
        c = col[ends[ok]]
        J[rows[ok], 2 * c] += np.einsum("ij,ij->i", g[ok], t1[c])
        J[rows[ok], 2 * c + 1] += np.einsum("ij,ij->i", g[ok], t2[c])
    return J, t1, t2


def _solve(points, edges, n0, free, tol, max_iter):
    """Minimum-norm Levenberg-Marquardt on the free directions -> (n, residuals, iterations)."""
    fid, col = _free_columns(free)
    m = len(edges)
    n = n0.copy()
    r = coplanarity_residuals(points, edges, n)
    if m == 0:
        return n, r, 0

    # Levenberg-Marquardt in the row space: step = -J^T (J J^T + mu I)^-1 r is
    # the minimum-norm step as mu -> 0 and stays bounded where J is singular.
    mu = 1e-12
    it = 0
    for it in range(1, max_iter + 1):
        if np.abs(r).max() <= tol:
            break
        J, t1, t2 = _jacobian(points, edges, n, fid, col)
        gram = _row_gram(J)
        while True:
            step = _row_space_step(J, gram, r, mu).reshape(-1, 2)
            cand = n.copy()
            moved = n[fid] + step[:, :1] * t1 + step[:, 1:] * t2
            cand[fid] = moved / np.linalg.norm(moved, axis=1, keepdims=True)
            rc = coplanarity_residuals(points, edges, cand)
            if rc @ rc < r @ r:
                n, r, mu = cand, rc, max(mu / 10, 1e-15)
                break
            mu *= 10
            if mu > 1e8:
                break
        if mu > 1e8:
            break
    return n, r, it


def default_lengths(points, edges):
    """Paper 4.2: L_i = 1/3 of the shortest edge at node i, mm.

    Parameters
    ----------
    points : (n, 3) float, mm
    edges : (m, 2) int

    Returns
    -------
    L : (n,) float, mm
    """
    length = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)
    L = np.full(len(points), np.inf)
    np.minimum.at(L, edges[:, 0], length)
    np.minimum.at(L, edges[:, 1], length)
    return L / 3.0
