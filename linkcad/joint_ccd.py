"""Continuous collision detection of the joints (the fixed particles of paper 5.3).

The bar CCD (:mod:`linkcad.ccd`) has zero thickness. Bending
(:mod:`linkcad.rods`) can take a bar around another bar or around a joint,
but two joints it cannot move: where they meet, the linkage stops, however
its bars are bent. This module finds that alpha, so that the optimiser
(:mod:`linkcad.anneal`) can move it away instead of leaving it to the bend.

Model: exactly the fixed particles of :func:`linkcad.rods.make_chains`. Each
bar has three, at its two endpoints and its hinge, each offset by the bar's
layer ``z`` along its unit's plane normal (the kit's stacking rule,
:mod:`linkcad.joints`), all of the joint radius ``r``. Relative to the centre
a particle moves as ``O + cos(phi) A + sin(phi) B`` with ``phi = acos(alpha)``
(``B = 0`` at hinges), so a pair's squared distance minus ``(2 r)^2`` is a
trigonometric polynomial of degree 2,
``g = a0 + a1 cos phi + b1 sin phi + a2 cos 2 phi + b2 sin 2 phi``. Its first
negative phi is found by bisection with the Lipschitz bound
``|g'| <= |(a1, b1)| + 2 |(a2, b2)|``, which proves every skipped interval
clear (no root is missed, however brief the contact).

Pairs that never count are those of the rods: the bars of one graph edge
(its two coplanar units), and endpoint particles at one joint (same track
and side: one bolt or hub).

Search: alpha intervals from alpha_max down, as the bar CCD's broad phase.
Over each, a sort and sweep of the particles' swept boxes (inflated by
``2 r``) gives the pairs to solve; the first interval with a contact holds
the earliest.
"""

from dataclasses import dataclass

import numpy as np
from numba import njit

INTERVALS = 16  # over phi in [0, pi / 2], as the bar CCD's
PHI_TOL = 1e-11  # rad: the contact phi is found to this


@dataclass
class JointModel:
    """The joints' size and the kit's layer rule.

    Attributes
    ----------
    radius : float, mm
        Joint bounding-sphere radius (``hardware.joint_radius``).
    chirality : (T,) float or None
        Node chirality of the layers; None: bars on their unit planes (the
        kit cannot stack the linkage).
    pitch : float, mm
    D : (T,) float, mm, or None
        Fixed layer offset per node track (the kit's stacking).
    table : (G,) float, mm, or None
        Else: :func:`linkcad.joints.hub_offset_table` (1 deg steps), so that
        each node's offset follows its hubs' gaps as the optimiser reshapes
        the linkage (the stacking itself takes seconds).
    units : (N, valence) int or None
        :func:`linkcad.joints.node_units`, with ``table``.
    """

    radius: float
    chirality: np.ndarray = None
    pitch: float = 0.0
    D: np.ndarray = None
    table: np.ndarray = None
    units: np.ndarray = None

    @classmethod
    def of(cls, linkage, hardware):
        """The kit's layers for ``linkage`` (:func:`linkcad.joints.first_stacking`;
        on the unit planes if it cannot stack them)."""
        from .errors import LinkcadError
        from .joints import first_stacking

        r = float(hardware.joint_radius)
        try:
            st, chi = first_stacking(linkage, hardware)
        except LinkcadError:
            return cls(r)
        return cls(r, np.asarray(chi, float), float(st.pitch), D=np.asarray(st.D, float))

    @classmethod
    def following(cls, linkage, hardware):
        """Layers whose offsets follow the hub gaps (for an optimiser), counter-clockwise
        or as recorded; on the unit planes if the start's hubs cannot be stacked."""
        from .joints import hub_offset_table, node_units, recorded_layers

        rec = recorded_layers(linkage)
        chi = np.ones(linkage.n_tracks) if rec is None else rec[0]
        m = cls(float(hardware.joint_radius), chi, hardware.bar_thickness + hardware.axial_gap,
                table=hub_offset_table(hardware), units=node_units(linkage))
        return m if m.offsets(linkage) is not None else cls(m.radius)

    def offsets(self, linkage):
        """Layer offset per track, (T,) float, mm; None when a hub cannot be stacked."""
        if self.table is None:
            return self.D
        from .joints import hub_gaps

        g = np.degrees(hub_gaps(linkage, self.units))
        need = self.table[np.clip(np.floor(g), 0, len(self.table) - 1).astype(int)].max(axis=1)
        if not np.all(np.isfinite(need)):
            return None
        node = linkage.track_node
        D = np.full(linkage.n_tracks, self.table[-1])  # (mid tracks: unused)
        D[node >= 0] = need[node[node >= 0]]
        return D

    def bar_z(self, linkage):
        """Each bar's layer along its unit's plane normal, (B,) float, mm (None: a hub
        cannot be stacked)."""
        from .joints import bar_layers

        if self.chirality is None:
            return np.zeros(linkage.n_bars)
        D = self.offsets(linkage)
        return None if D is None else bar_layers(linkage, D, self.pitch, self.chirality)

    def record(self, linkage):
        """``linkage.extra["layers"]`` (:func:`linkcad.joints.recorded_layers`), or None."""
        D = None if self.chirality is None else self.offsets(linkage)
        if D is None:
            return None
        return {"chirality": self.chirality.tolist(), "D": np.asarray(D).tolist()}


def particles(linkage, bar_z):
    """Fixed particles relative to the centre: per bar end 0, end 1, hinge.

    Returns
    -------
    O, A, B : (3B, 3) float, mm
        Particle ``3 b + k`` is at ``c + O + alpha A + sqrt(1 - alpha^2) B``.
    edge : (3B,) int
        Graph edge of its bar.
    joint : (3B,) int
        ``2 track + (side > 0)`` for endpoints, ``-1 - k`` (unique) for hinges.
    """
    c = linkage.center
    B_ = linkage.n_bars
    ends = linkage.bar_ends  # (B, 2, 2): [track, side]
    t, s = ends[:, :, 0], ends[:, :, 1].astype(float)
    A = np.empty((B_, 3, 3))
    Bv = np.zeros((B_, 3, 3))
    A[:, :2] = linkage.p[t] - c
    Bv[:, :2] = (s * linkage.L[t])[..., None] * linkage.n[t]
    A[:, 2] = linkage.v[linkage.bar_hinge] - c
    O = np.repeat((bar_z[:, None] * linkage.plane_normal[linkage.bar_unit])[:, None], 3, axis=1)
    edge = np.repeat(linkage.bar_unit // 2, 3)
    joint = np.empty((B_, 3), np.int64)
    joint[:, :2] = 2 * t + (ends[:, :, 1] > 0)
    joint[:, 2] = -1 - np.arange(B_)
    return O.reshape(-1, 3), A.reshape(-1, 3), Bv.reshape(-1, 3), edge, joint.ravel()


def positions(linkage, bar_z, alpha):
    """World positions of the fixed particles at alpha, (3B, 3) float, mm."""
    O, A, B, _, _ = particles(linkage, bar_z)
    s = np.sqrt(max(0.0, 1.0 - alpha * alpha))
    return linkage.center + O + alpha * A + s * B


@njit(cache=True, inline="always")
def _g(c, phi):
    return (c[0] + c[1] * np.cos(phi) + c[2] * np.sin(phi) + c[3] * np.cos(2 * phi)
            + c[4] * np.sin(2 * phi))


@njit(cache=True)
def _coefficients(O, A, B, i, j, reach2, out):
    """g's coefficients (a0, a1, b1, a2, b2) for particles i, j, into ``out``."""
    o0, o1, o2 = O[i, 0] - O[j, 0], O[i, 1] - O[j, 1], O[i, 2] - O[j, 2]
    a0, a1, a2 = A[i, 0] - A[j, 0], A[i, 1] - A[j, 1], A[i, 2] - A[j, 2]
    b0, b1, b2 = B[i, 0] - B[j, 0], B[i, 1] - B[j, 1], B[i, 2] - B[j, 2]
    aa = a0 * a0 + a1 * a1 + a2 * a2
    bb = b0 * b0 + b1 * b1 + b2 * b2
    out[0] = o0 * o0 + o1 * o1 + o2 * o2 + 0.5 * (aa + bb) - reach2
    out[1] = 2 * (o0 * a0 + o1 * a1 + o2 * a2)
    out[2] = 2 * (o0 * b0 + o1 * b1 + o2 * b2)
    out[3] = 0.5 * (aa - bb)
    out[4] = a0 * b0 + a1 * b1 + a2 * b2


@njit(cache=True)
def first_negative(c, p0, p1, tol):
    """Smallest phi in [p0, p1] with g(phi) < 0 (to ``tol``), or inf.

    Depth first, left half first; an interval is skipped only when the
    Lipschitz bound proves g >= 0 on all of it.
    """
    g0 = _g(c, p0)
    if g0 < 0:
        return p0
    r1 = np.sqrt(c[1] * c[1] + c[2] * c[2])
    r2 = np.sqrt(c[3] * c[3] + c[4] * c[4])
    if c[0] - r1 - r2 >= 0:  # g >= 0 for every phi
        return np.inf
    lip = r1 + 2 * r2
    su, sw, sgu, sgw = np.empty(256), np.empty(256), np.empty(256), np.empty(256)
    su[0], sw[0], sgu[0], sgw[0] = p0, p1, g0, _g(c, p1)
    n = 1
    while n:
        n -= 1
        u, w, gu, gw = su[n], sw[n], sgu[n], sgw[n]
        if gu + gw - lip * (w - u) >= 0:  # min over [u, w] >= (gu + gw - lip (w - u)) / 2
            continue
        if w - u <= tol:
            if gw < 0:
                return w
            continue
        m = 0.5 * (u + w)
        gm = _g(c, m)
        if gm < 0:  # the first root is in [u, m]; all later intervals lie beyond it
            n = 0
            su[n], sw[n], sgu[n], sgw[n] = u, m, gu, gm
            n = 1
            continue
        su[n], sw[n], sgu[n], sgw[n] = m, w, gm, gw
        su[n + 1], sw[n + 1], sgu[n + 1], sgw[n + 1] = u, m, gu, gm
        n += 2
    return np.inf


@njit(cache=True)
def _sweep(O, A, B, lo, hi, edge, joint, reach2, p0, p1, tol):
    """Earliest contact phi in [p0, p1] among pairs whose boxes meet; (phi, i, j)."""
    K = lo.shape[0]
    best_s, ax = -1.0, 0
    for k in range(3):
        c = 0.5 * (lo[:, k] + hi[:, k])
        score = (c.max() - c.min()) / max((hi[:, k] - lo[:, k]).mean(), 1e-300)
        if score > best_s:
            best_s, ax = score, k
    order = np.argsort(lo[:, ax], kind="mergesort")
    ay, az = (ax + 1) % 3, (ax + 2) % 3
    coef = np.empty(5)
    best, bi, bj = np.inf, -1, -1
    for a in range(K):
        i = order[a]
        top = hi[i, ax]
        for b in range(a + 1, K):
            j = order[b]
            if lo[j, ax] > top:
                break
            if min(hi[j, ay], hi[i, ay]) < max(lo[j, ay], lo[i, ay]) or \
                    min(hi[j, az], hi[i, az]) < max(lo[j, az], lo[i, az]):
                continue
            if edge[i] == edge[j] or joint[i] == joint[j]:
                continue
            _coefficients(O, A, B, i, j, reach2, coef)
            phi = first_negative(coef, p0, min(p1, best), tol)
            if phi < best or (phi == best and min(i, j) * K + max(i, j) < bi * K + bj):
                best, bi, bj = phi, min(i, j), max(i, j)
    return best, bi, bj


def swept_boxes(O, A, B, p0, p1):
    """AABB of each particle over phi in [p0, p1], (K, 3) x 2 float, mm.

    Per coordinate ``O + R cos(phi - phi_top)``: extreme at the ends, or at
    ``phi_top`` (max) or ``phi_top + pi`` (min) when inside (as
    :func:`linkcad.broadphase.swept_boxes`).
    """
    ends = np.stack([A * np.cos(p0) + B * np.sin(p0), A * np.cos(p1) + B * np.sin(p1)])
    lo, hi = ends.min(axis=0), ends.max(axis=0)
    R = np.hypot(A, B)
    top, bottom = np.arctan2(B, A), np.arctan2(-B, -A)
    hi = np.where((top > p0) & (top < p1), np.maximum(hi, R), hi)
    lo = np.where((bottom > p0) & (bottom < p1), np.minimum(lo, -R), lo)
    return O + lo, O + hi


def earliest_joint_contact(linkage, model, floor=None, intervals=INTERVALS):
    """Largest alpha in [max(alpha_min, floor), alpha_max] where two joints overlap.

    Parameters
    ----------
    linkage : linkcad.linkage.Linkage
    model : JointModel
    floor : float or None
        Contacts below it are not wanted (e.g. below the bars' earliest
        collision): the search stops there.

    Returns
    -------
    alpha : float or None
        alpha_max itself when two joints already overlap there.
    bars : (int, int) or None
        The bars whose particles meet.
    """
    lo_a, hi_a = (float(a) for a in linkage.alpha_range)
    if floor is not None:
        lo_a = max(lo_a, float(floor))
    p0, p1 = np.arccos(min(hi_a, 1.0)), np.arccos(max(lo_a, 0.0))
    if not p1 >= p0:
        return None, None
    z = model.bar_z(linkage)
    if z is None:
        raise ValueError("a hub cannot be stacked: check JointModel.bar_z first")
    O, A, B, edge, joint = particles(linkage, z)
    reach = 2.0 * model.radius
    n = max(1, int(np.ceil(intervals * (p1 - p0) / (np.pi / 2) - 1e-9)))
    grid = np.linspace(p0, p1, n + 1)
    for u, w in zip(grid[:-1], grid[1:]):
        blo, bhi = swept_boxes(O, A, B, u, w)
        phi, i, j = _sweep(O, A, B, blo - reach / 2, bhi + reach / 2, edge, joint, reach * reach,
                           u, w, PHI_TOL)
        if np.isfinite(phi):
            return float(np.cos(phi)) if phi > p0 else hi_a, (int(i) // 3, int(j) // 3)
    return None, None


def overlap_depth(linkage, model, alpha):
    """Summed overlap ``2 r - d`` of the joints that overlap at alpha, mm (0: none).

    Where joints already overlap at alpha_max the earliest contact is flat in
    the linkage's shape; this measure tells an optimiser which way is apart.
    """
    from scipy.spatial import cKDTree

    z = model.bar_z(linkage)
    O, A, B, edge, joint = particles(linkage, z)
    s = np.sqrt(max(0.0, 1.0 - alpha * alpha))
    X = O + alpha * A + s * B
    reach = 2.0 * model.radius
    pairs = cKDTree(X).query_pairs(reach, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    keep = (edge[i] != edge[j]) & (joint[i] != joint[j])
    d = np.linalg.norm(X[i[keep]] - X[j[keep]], axis=1)
    return float(np.sum(np.clip(reach - d, 0.0, None)))
