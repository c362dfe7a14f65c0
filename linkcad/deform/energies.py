"""Residuals of the bend (paper 5.3): elastic energy of the chains and collision penalties.

Residuals (all squared in the objective):

- stretching, per segment: ``sqrt(l0) (|e| / l0 - 1)``;
- bending, per inner particle: ``sqrt(alpha_b / (l0_prev + l0_next)) (kb - kb0)`` with
  the discrete curvature binormal ``kb = 2 e0 x e1 / (l0_prev l0_next + e0 . e1)`` and
  ``kb0`` the rest chain's (zero on a straight arm; a cranked arm's ramp is its rest shape);
- collision, per particle pair and step: ``sqrt(beta) (1 - d) / sqrt(d)`` for
  ``d < 1`` (that is ``beta f(d)`` with ``f = 1/d + d - 2``), ``d`` the distance
  over 1.1 times the sum of the radii;
- layer, per free particle: ``w (|delta| - 0.8 room)`` where positive, ``delta``
  its offset along its unit's normal and ``room`` the bars' room off their layers
  (``Chains.layer_room``): the bend goes round in its plane rather than into the
  next layer, where the solve's limit would stop it.

Each comes with its sparse Jacobian over the free particles
(:func:`linkcad.deform.model.free_index`).
"""

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from linkcad.deform.model import (
    bend_vectors,
    free_index,
    n_vars,
    never_count,
    pair_diff,
    pair_reach,
    posed,
    unpack,
)


# -- elastic residuals ----------------------------------------------------------
def elastic(ch, X, active=None):
    """Stretching and bending residuals of the ``active`` chains (default all) and
    their sparse Jacobian w.r.t. those chains' free particles."""
    idx = free_index(ch, active)
    l0, kb0 = ch.rest_length, ch.rest_bend  # (C, P-1), (C, P-2, 3)
    if active is not None:
        X, idx, l0, kb0 = X[active], idx[active], l0[active], kb0[active]
    C, P = X.shape[:2]
    e = np.diff(X, axis=1)
    le = np.linalg.norm(e, axis=2)
    rs = np.sqrt(l0) * (le / l0 - 1.0)  # (C, P-1)
    rows, cols, vals = [], [], []
    g = (np.sqrt(l0) / l0 / le)[..., None] * e  # d rs / d x_{i+1}
    nrs = C * (P - 1)
    r_id = np.arange(nrs).reshape(C, P - 1)
    for which, sign in ((slice(1, None), 1.0), (slice(None, -1), -1.0)):
        vi = idx[:, which]
        ok = vi >= 0
        for k in range(3):
            rows.append(r_id[ok])
            cols.append(3 * vi[ok] + k)
            vals.append(sign * g[..., k][ok])
    # bending at inner particles i (segments i-1, i)
    a, b = e[:, :-1], e[:, 1:]
    la0, lb0 = l0[:, :-1], l0[:, 1:]
    D = la0 * lb0 + np.sum(a * b, axis=2)
    N = np.cross(a, b)
    w = np.sqrt(ALPHA_B / (la0 + lb0))
    kb = 2 * N / D[..., None]
    # from the rest shape's own curvature: a cranked arm's ramp is bent at rest, and
    # counted from straight the solve would flatten it at the first step
    rb = (w[..., None] * (kb - kb0)).reshape(C, P - 2, 3)
    base = nrs + 3 * np.arange(C * (P - 2)).reshape(C, P - 2)

    def skew(v):
        z = np.zeros(v.shape[:-1])
        return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                         np.stack([v[..., 2], z, -v[..., 0]], -1),
                         np.stack([-v[..., 1], v[..., 0], z], -1)], -2)

    Dn = D[..., None, None]
    dka = 2 * (-skew(b) / Dn - N[..., :, None] * b[..., None, :] / Dn ** 2)
    dkb = 2 * (skew(a) / Dn - N[..., :, None] * a[..., None, :] / Dn ** 2)
    Wn = w[..., None, None]
    # a = x_i - x_{i-1}, b = x_{i+1} - x_i
    for J, off in ((-Wn * dka, 0), (Wn * (dka - dkb), 1), (Wn * dkb, 2)):
        vi = idx[:, off:off + P - 2]
        ok = vi >= 0
        for r in range(3):
            for k in range(3):
                rows.append((base + r)[ok])
                cols.append(3 * vi[ok] + k)
                vals.append(J[..., r, k][ok])
    res = np.concatenate([rs.ravel(), rb.ravel()])
    Jm = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(len(res), n_vars(ch, active)))
    return res, Jm


def candidate_pairs(ch, Xa, reach=1.5):
    """Particle pairs (flat ids) closer than ``reach`` x inflated radii sum at a pose."""
    C, P = Xa.shape[:2]
    flat = Xa.reshape(-1, 3)
    rad = ch.radius.ravel()
    tree = cKDTree(flat)
    pairs = tree.query_pairs(reach * INFLATE * 2 * rad.max(), output_type="ndarray")
    pairs = pairs.reshape(-1, 2)
    ci, cj = pairs[:, 0] // P, pairs[:, 1] // P
    keep = ~never_count(ch, ci, cj)
    pairs = pairs[keep]
    d = np.linalg.norm(flat[pairs[:, 0]] - flat[pairs[:, 1]], axis=1)
    pairs = pairs[d < reach * INFLATE * (rad[pairs[:, 0]] + rad[pairs[:, 1]])]
    if ch.unit_reach > 0 and ch.unit_pairs is not None and len(ch.unit_pairs):
        up = ch.unit_pairs
        same = np.ones(len(up), bool)
        d = np.linalg.norm(pair_diff(ch, flat, up[:, 0], up[:, 1], same), axis=1)
        pairs = np.concatenate([pairs, up[d < reach * INFLATE * ch.unit_reach]])
    return pairs


def collision(ch, X, terms, active=None):
    """Collision residuals and Jacobian for terms [(pairs (n, 2), bar motions (B, 4, 4))],
    w.r.t. the free particles of the ``active`` chains (default all)."""
    C, P = X.shape[:2]
    idx = free_index(ch, active).ravel()
    nv = n_vars(ch, active)
    res, rows, cols, vals = [], [], [], []
    start = 0
    for pairs, M in terms:
        Xa = posed(ch, X, M).reshape(-1, 3)
        Rb = M[ch.arm[:, 2]][:, :3, :3]
        i, j = pairs[:, 0], pairs[:, 1]
        reach, same = pair_reach(ch, i, j)
        # in-plane pairs: the projection commutes with the bars' turns about the
        # normal, so the gradient below (R^T u, u in the plane) holds for both
        diff = pair_diff(ch, Xa, i, j, same)
        dist = np.linalg.norm(diff, axis=1)
        rho = INFLATE * reach
        d = np.maximum(dist / rho, 1e-9)
        active = d < 1.0
        r = np.where(active, np.sqrt(BETA) * (1 - d) / np.sqrt(d), 0.0)
        dg = np.where(active, -np.sqrt(BETA) * (1 + d) / (2 * d ** 1.5), 0.0)
        u = diff / np.maximum(dist, 1e-300)[:, None]
        rid = start + np.arange(len(pairs))
        for side, sgn in ((i, 1.0), (j, -1.0)):
            R = Rb[side // P]
            grad = sgn * (dg / rho)[:, None] * np.einsum("nji,nj->ni", R, u)  # R^T u
            v = idx[side]
            ok = (v >= 0) & active
            for k in range(3):
                rows.append(rid[ok])
                cols.append(3 * v[ok] + k)
                vals.append(grad[ok, k])
        res.append(r)
        start += len(pairs)
    n = start
    res = np.concatenate(res) if res else np.zeros(0)
    if not rows:
        return res, sp.csr_matrix((n, nv))
    return res, sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                      np.concatenate(cols))),
                              shape=(n, nv))


LAYER_W = 30.0  # 1/mm: the layer penalty's slope, stiff against the bend's energies
LAYER_SOFT = 0.8  # of the room: where the penalty starts, short of the solve's limit


def layer(ch, X, active=None):
    """Layer residuals of the ``active`` chains' free particles and their Jacobian."""
    rows_ = slice(None) if active is None else np.asarray(active)
    idx = free_index(ch, active)[rows_][:, 1:-1]
    nv = n_vars(ch, active)
    room = ch.layer_room
    if room is None or not np.isfinite(room):
        return np.zeros(0), sp.csr_matrix((0, nv))
    nrm = ch.normal[rows_]
    delta = np.einsum("cpk,ck->cp", X[rows_][:, 1:-1] - ch.X0[rows_][:, 1:-1], nrm)
    over = np.abs(delta) - LAYER_SOFT * room
    on = over > 0
    r = np.where(on, LAYER_W * over, 0.0).ravel()
    rid = np.arange(r.size).reshape(delta.shape)
    g = LAYER_W * np.sign(delta)[..., None] * nrm[:, None, :]  # d r / d x
    rows, cols, vals = [], [], []
    for k in range(3):
        rows.append(rid[on])
        cols.append(3 * idx[on] + k)
        vals.append(g[..., k][on])
    J = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(r.size, nv))
    return r, J


def residuals(ch, z, terms, active=None, base=None):
    """All residuals and the Jacobian at the ``active`` chains' variables ``z``."""
    X = unpack(ch, z, active, base)
    r1, J1 = elastic(ch, X, active)
    r2, J2 = collision(ch, X, terms, active)
    r3, J3 = layer(ch, X, active)
    return np.concatenate([r1, r2, r3]), sp.vstack([J1, J2, J3]).tocsr()


# -- checks -----------------------------------------------------------------------
def deviation(ch, X):
    """Per chain: largest distance of a particle from its rest arm (the straight arm,
    or a cranked arm's pad, ramp and body, ``ch.X0``), mm."""
    a, b = ch.X0[:, None, :-1], ch.X0[:, None, 1:]  # (C, 1, P-1, 3) rest segments
    ab = b - a
    q = X[:, :, None]
    t = np.clip(np.sum((q - a) * ab, axis=3) / np.maximum(np.sum(ab * ab, axis=3), 1e-300),
                0, 1)
    d = np.linalg.norm(q - a - t[..., None] * ab, axis=3)  # (C, P, P-1)
    return d.min(axis=2).max(axis=1)


def curvature(ch, X):
    """Per chain: largest discrete curvature the bend adds to the rest arm,
    |kb - kb0| / (mean rest segment), 1/mm (a cranked arm's ramp is its rest shape)."""
    l0 = ch.rest_length
    kb = np.linalg.norm(bend_vectors(X, l0) - ch.rest_bend, axis=2)
    return (kb / (0.5 * (l0[:, :-1] + l0[:, 1:]))).max(axis=1)


def overlaps(ch, Xa):
    """Particle pairs that count and overlap (uninflated radii) at a pose."""
    pairs = candidate_pairs(ch, Xa, reach=1.0 / INFLATE)
    if len(pairs) == 0:
        return pairs
    i, j = pairs[:, 0], pairs[:, 1]
    reach, same = pair_reach(ch, i, j)
    d = np.linalg.norm(pair_diff(ch, Xa.reshape(-1, 3), i, j, same), axis=1)
    return pairs[d < reach - 1e-9]


ALPHA_B, BETA, INFLATE = 0.8, 0.2, 1.1
