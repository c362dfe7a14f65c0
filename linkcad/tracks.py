"""Tracks (paper 4.1-4.2): expanding directions and track lengths.

A track ``(p, n, L)`` carries a pair of endpoints; two tracks joined by a graph
edge must be coplanar, ``(n_i x n_j) . (p_i - p_j) = 0``.
"""

import numpy as np

from .errors import LinkcadError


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
    return np.einsum("ij,ij->i", np.cross(normals[i], normals[j]), points[i] - points[j])


def _tangent_basis(n):
    """(n, 3), (n, 3): two unit vectors orthogonal to each row of n."""
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def expanding_directions(points, edges, normals, tol=None, max_iter=60):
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

    Returns
    -------
    n : (n, 3) float, unit
        Expanding directions, oriented like ``normals``.
    info : dict
        ``max_residual`` (mm), ``max_normal_angle_deg``, ``iterations``.

    Raises
    ------
    LinkcadError
        When the residual cannot be zeroed; names the worst edges.
    """
    points = np.asarray(points, float)
    edges = np.asarray(edges, np.int64)
    n0 = np.asarray(normals, float)
    n0 = n0 / np.linalg.norm(n0, axis=1, keepdims=True)
    size = float(np.ptp(points, axis=0).max()) or 1.0
    tol = 1e-12 * size if tol is None else tol
    nn, m = len(points), len(edges)
    i, j = edges[:, 0], edges[:, 1]
    d = points[i] - points[j]
    rows = np.arange(m)

    def jacobian(n):
        t1, t2 = _tangent_basis(n)
        gi = np.cross(n[j], d)  # dr/dn_i
        gj = np.cross(d, n[i])  # dr/dn_j
        J = np.zeros((m, 2 * nn))
        J[rows, 2 * i] = np.einsum("ij,ij->i", gi, t1[i])
        J[rows, 2 * i + 1] = np.einsum("ij,ij->i", gi, t2[i])
        J[rows, 2 * j] += np.einsum("ij,ij->i", gj, t1[j])
        J[rows, 2 * j + 1] += np.einsum("ij,ij->i", gj, t2[j])
        return J, t1, t2

    def moved(n, step):
        out = n + step[:, :1] * t1 + step[:, 1:] * t2
        return out / np.linalg.norm(out, axis=1, keepdims=True)

    # Levenberg-Marquardt in the row space: step = -J^T (J J^T + mu I)^-1 r is
    # the minimum-norm step as mu -> 0 and stays bounded where J is singular.
    n = n0.copy()
    r = coplanarity_residuals(points, edges, n)
    mu = 1e-12
    it = 0
    for it in range(1, max_iter + 1):
        if np.abs(r).max() <= tol:
            break
        J, t1, t2 = jacobian(n)
        JJ = J @ J.T
        scale = max(np.trace(JJ) / max(m, 1), 1e-300)
        while True:
            y = np.linalg.solve(JJ + mu * scale * np.eye(m), -r)
            cand = moved(n, (J.T @ y).reshape(nn, 2))
            rc = coplanarity_residuals(points, edges, cand)
            if rc @ rc < r @ r:
                n, r, mu = cand, rc, max(mu / 10, 1e-15)
                break
            mu *= 10
            if mu > 1e8:
                break
        if mu > 1e8:
            break
    r = coplanarity_residuals(points, edges, n)
    if np.abs(r).max() > max(tol, 1e-9 * size):
        worst = np.argsort(-np.abs(r))[:5]
        raise LinkcadError(
            f"tracks cannot be made coplanar: residual {np.abs(r).max():.3g} mm after "
            f"{it} iterations ({m} edges for {nn} nodes); worst edges "
            f"{[edges[k].tolist() for k in worst]}", item="edges",
            fix="remove one of the listed edges, or move its nodes")
    flip = np.einsum("ij,ij->i", n, n0) < 0
    n[flip] *= -1
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n, n0), -1, 1)))
    return n, {"max_residual": float(np.abs(r).max()),
               "max_normal_angle_deg": float(angle.max()), "iterations": it}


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
