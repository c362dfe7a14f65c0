"""Cranked bars: a bar's node end on its hub layer, the rest on its body layer.

The layer rule (:mod:`linkcad.linkage.layers`) puts every bar's graph-node
end on a *hub layer* far enough off its unit plane for the hub's units to
clear each other, and the rest of the bar on a *body layer* next to the
plane, so that the bolt stacks at its hinge and mid track stay near the
plane as the linkage folds. A *crank* joins them: a flat pad round the hub
pin, a ramp, then the body. One definition (:func:`crank_run`) serves the
thick-part CCD that design and optimise score
(:mod:`linkcad.collision.thick_parts`), the kit's envelope
(:mod:`linkcad.kit.envelope`), its parts and solids and the bend's particles.
"""

import numpy as np

from linkcad.linkage.hubs import capsule_sizes, crank_elements, crank_gaps
from linkcad.linkage.memo import memo as cached  # (crank_clashes has a "memo" of its own)
from linkcad.linkage.nodes import node_track_of_units, unit_directions
from linkcad.vectors import cross

#: The ramp of a bar's crank (:mod:`linkcad.linkage.layers`) rises at this slope, deg.
CRANK_SLOPE = 60.0


def crank_run(z_hub, z_body, side, arm, hw, along=True, compiled=True):
    """Where a bar's crank lies along its node arm, from the node end: the flat pad on the
    hub layer to ``a1``, the ramp to ``a2``, then the body layer, mm.

    - The other units' pins at the hub reach the node's largest hub layer plus
      the screw from the track, and one of them may point along this bar (at a
      valence-4 node with right-angle gaps every bar has such a neighbour): the
      pad stays on the hub layer over it, and the ramp comes down far enough
      out that its capsule clears that pin's (:func:`linkcad.linkage.hubs.capsule_sizes`).
    - A unit's two bars leave the track almost together near alpha_max, a
      pitch apart: the one further out (the side +1 end's) ramps later by
      ``pitch (1 / cos - 1) / tan`` of the slope, so that the ramps too stay a
      pitch apart across their faces; and by :func:`turn_shift` more, the
      furthest a point of one arm's plate runs along the other's as the two turn
      apart about their hinge, so that they stay a pitch apart at every angle.
    - The pad is at least a joint's and a bar's capsule long and the ramp ends
      that far short of the hinge, so that the thick-part CCD and the kit's
      envelope need no exemption between a ramp and its own bar's joints. An
      arm too short for that (:func:`crank_fits`) is not cranked: its unit's
      bars stay straight on their hub layers (:func:`linkcad.linkage.layers.layer_rows`).

    Parameters
    ----------
    z_hub, z_body : float or (n,) float, mm
        The bar's hub and body layers (signed along its unit's normal).
    side : int or (n,) int
        The end's side on its track (-1, +1).
    arm : float or (n,) float, mm
        Distance from the node end to the hinge.
    along : bool or (n,) bool
        Whether another unit's pin at the node points along the bar
        (:func:`pins_along`); else the ramp starts at the pad's least length.
    compiled : bool
        By :func:`crank_runs` (else numpy, its twin).

    Returns
    -------
    (a1, a2) : float or (n,) float, mm
    """
    if compiled:
        a1, a2, _ = crank_runs(z_hub, z_body, side, arm, hw, along)
        if np.ndim(z_hub) == np.ndim(z_body) == np.ndim(side) == np.ndim(arm) == 0:
            return float(a1[0]), float(a2[0])
        return a1, a2
    R, a2 = _ramp_end(z_hub, z_body, side, arm, hw, along)
    beta = np.radians(CRANK_SLOPE)
    a2 = np.minimum(a2, np.asarray(arm, float) - R)
    a1 = np.maximum(np.minimum(R, a2),
                    a2 - np.abs(np.asarray(z_hub, float) - z_body) / np.tan(beta))
    if a1.ndim == 0:
        return float(a1), float(a2)
    return a1, a2


def crank_lift(d, a1, a2):
    """The crank's height above the body layer, as a fraction of the hub layer's, at
    distance ``d`` (mm, any shape) from the node end along the arm: 1 on the pad, falling
    linearly along the ramp, 0 on the body."""
    d = np.asarray(d, float)
    return np.where(d <= a1, 1.0, np.clip((a2 - d) / max(a2 - a1, 1e-12), 0.0, 1.0))


def crank_fits(z_hub, z_body, side, arm, hw, along=True, compiled=True):
    """Whether an arm is long enough for its crank (:func:`crank_run`): bool or (n,) bool;
    ``compiled``: by :func:`crank_runs` (else numpy, its twin)."""
    if compiled:
        fits = crank_runs(z_hub, z_body, side, arm, hw, along)[2]
        if np.ndim(z_hub) == np.ndim(z_body) == np.ndim(side) == np.ndim(arm) == 0:
            return bool(fits[0])
        return fits
    R, a2 = _ramp_end(z_hub, z_body, side, arm, hw, along)
    return a2 <= np.asarray(arm, float) - R


def crank_runs(z_hub, z_body, side, arm, hw, along=True):
    """:func:`crank_run` and :func:`crank_fits` at once, by the compiled
    :func:`linkcad.linkage.layer_kernels.crank_runs`: (a1, a2, fits), (n,) arrays (the
    inputs broadcast, scalars to n = 1)."""
    from linkcad.linkage.layer_kernels import crank_runs as kernel

    s = capsule_sizes(hw)
    pitch = hw.bar_thickness + hw.axial_gap
    beta = np.radians(CRANK_SLOPE)
    # the constants as numpy's form computes them, so that the two agree to the bit
    cos_b, sin_b, tan_b = np.cos(beta), np.sin(beta), np.tan(beta)
    stagger = pitch * (1 / cos_b - 1) / tan_b + 0.1
    x = [np.asarray(v) for v in (z_hub, z_body, side, arm, along)]
    n = np.broadcast(*x).size
    f = [np.ascontiguousarray(np.broadcast_to(v, (n,)), t)
         for v, t in zip(x, (float, float, np.int64, float, np.bool_))]
    return kernel(*f, float(s["joint"] + s["bar"] + 0.25), float(pitch), float(s["hub"]),
                  float(cos_b), float(sin_b), float(tan_b), float(stagger),
                  float(hw.bar_width / 2))


def _ramp_end(z_hub, z_body, side, arm, hw, along=True):
    """(capsule reach R, where the ramp must end) for :func:`crank_run`, mm."""
    s = capsule_sizes(hw)
    pitch = hw.bar_thickness + hw.axial_gap
    R = s["joint"] + s["bar"] + 0.25
    beta = np.radians(CRANK_SLOPE)
    z_hub, z_body = np.asarray(z_hub, float), np.asarray(z_body, float)
    side = np.asarray(side)
    reach = np.abs(z_hub) + np.where(side < 0, pitch, 0.0) + s["hub"]
    below = np.where(z_body * z_hub < 0, 1.5 * pitch, 0.0)  # bodies past the plane: nearer
    stagger = np.where(side > 0, pitch * (1 / np.cos(beta) - 1) / np.tan(beta) + 0.1, 0.0)
    over = reach + (R + below * np.cos(beta)) / np.sin(beta)  # past a pin along the bar
    least = R + np.abs(z_hub - z_body) / np.tan(beta)
    a2 = np.where(along, np.maximum(over, least), least) + stagger
    # the turn's shift where the ramp ends once moved by it: rho = rho0 - shift(rho),
    # i.e. hypot(rho, w / 2) = rho0
    rho0 = np.asarray(arm, float) - a2
    h = hw.bar_width / 2
    rho = np.sqrt(np.maximum(rho0 * rho0 - h * h, 0.0))
    turn = np.where(rho0 > h, turn_shift(rho, hw.bar_width), h)
    return R, a2 + np.where(side > 0, turn, 0.0)


def turn_shift(rho, width):
    """The furthest (mm) a point of one plate runs along the other's arm, among the
    points both plates cover at ``rho`` (mm) from their hinge, as two arms of one
    track end turn apart about it by any angle.

    Two plates ``width`` wide, aligned at theta 0 (a unit's two node arms at one
    track, paper 3.1), turned by theta: a point at ``rho`` along one and ``y``
    across is ``rho cos(theta) + y sin(theta)`` along the other, so it runs
    ``(width / 2) sin(theta) - rho (1 - cos(theta))`` ahead, at most
    ``hypot(rho, width / 2) - rho`` (at ``tan(theta) = width / (2 rho)``). On a
    ramp that brings the other plate's face nearer by that times the slope: the
    upper bar's ramp starts that much later (:func:`crank_run`).
    """
    rho = np.asarray(rho, float)
    return np.hypot(rho, width / 2) - rho


#: A pin this close in angle to a bar (deg, across the track) counts as along it.
PIN_ALONG = 60.0


def pins_along(linkage, hub, compiled=True):
    """(B,) bool: the bars along which another unit's hub pin at their node points (within
    :data:`PIN_ALONG`), so that their crank must stay up over it.

    ``hub``: (B,) each bar's hub layer (its sign gives its pin's direction).
    ``compiled``: by :func:`linkcad.linkage.layer_kernels.pins_along` (else numpy, its twin).
    """
    sg = np.sign(np.asarray(hub, float))  # (kept: a sample asks it three times)
    lk = linkage
    return cached("pins_along", (sg, lk.unit_tracks, lk.track_node, lk.n, lk.v, lk.p,
                                 lk.unit_hinge, lk.plane_normal, lk.bar_unit),
                  lambda: _pins_along(linkage, sg, compiled), extra=bool(compiled))


def _pins_along(linkage, sg, compiled):
    m, _ = unit_directions(linkage)
    u = linkage.bar_unit
    g = _node_groups(node_track_of_units(linkage)[u])  # (groups, G): a node's bars
    if compiled:
        from linkcad.linkage.layer_kernels import pins_along as kernel

        return kernel(m, np.ascontiguousarray(linkage.plane_normal, float), sg,
                      np.ascontiguousarray(u, np.int64), g, float(np.cos(np.radians(PIN_ALONG))))
    pin = linkage.plane_normal[u] * sg[:, None]
    have = g >= 0
    gb = np.maximum(g, 0)
    near = have[:, :, None] & have[:, None, :] & (u[gb][:, :, None] != u[gb][:, None, :])
    along = np.einsum("gai,gbi->gab", m[u[gb]], pin[gb]) > np.cos(np.radians(PIN_ALONG))
    out = np.zeros(len(u), bool)
    out[g[have]] = np.any(near & along, axis=2)[have]
    return out


def _node_groups(k):
    """(groups, G) int: the indices with equal ``k``, one row per value, padded with -1."""
    return cached("node_groups", (np.asarray(k),), lambda: _groups(np.asarray(k)))


def _groups(k):
    order = np.argsort(k, kind="stable")
    _, start, count = np.unique(k[order], return_index=True, return_counts=True)
    g = -np.ones((len(start), count.max(initial=1)), np.int64)
    col = np.arange(len(k)) - np.repeat(start, count)
    g[np.repeat(np.arange(len(start)), count), col] = order
    return g


def cranks(linkage, z, hw):
    """The bars' cranked ends (:func:`crank_run`): node ends off their
    bar's body layer (none without ``hw``).

    Returns
    -------
    bars, ends : (n,) int
    a1, a2 : (n,) float, mm
        The pad's and the ramp's ends, from the node end along the arm.
    arm : (n,) float, mm
        The arm's length, end to hinge.
    """
    z = np.asarray(z, float)
    lk = linkage
    return cached("cranks", (z, lk.p, lk.n, lk.L, lk.v, lk.bar_ends, lk.bar_hinge, lk.bar_unit,
                             lk.track_node, lk.unit_tracks, lk.unit_hinge, lk.plane_normal),
                  lambda: _cranks(linkage, z, hw), extra=hw)


def _cranks(linkage, z, hw):
    t = linkage.bar_ends[:, :, 0]
    want = (linkage.track_node[t] >= 0) & (np.abs(z[:, :2] - z[:, 2:]) > 1e-9)
    if hw is None:
        want[:] = False
    cb, ck = np.nonzero(want)
    side = linkage.bar_ends[cb, ck, 1]
    Ae, _, Ah = arm_rows(linkage, cb, ck)
    arm = np.linalg.norm(Ae - Ah, axis=1)  # a rigid arm, taken expanded (node_arms)
    zh = z[cb, ck]
    if not len(cb):
        return cb, ck, np.zeros(0), np.zeros(0), arm
    node = linkage.track_node[t[:, 0]] >= 0
    along = pins_along(linkage, np.where(node, z[:, 0], z[:, 1]))[cb]
    a1, a2 = crank_run(zh, z[cb, 2], side, arm, hw, along)
    return cb, ck, a1, a2, arm


def arm_rows(linkage, bars, ends):
    """How the arms from bar ends ``(bars, ends)`` to their hinges move: A, B of the end
    and A of the hinge, (n, 3) float, mm, as the thick-part particles (a point at
    ``c + alpha A + sqrt(1 - alpha^2) B``, :func:`linkcad.collision.thick_parts.particles`)."""
    t = linkage.bar_ends[bars, ends, 0]
    side = linkage.bar_ends[bars, ends, 1].astype(float)
    c = linkage.center
    return (linkage.p[t] - c, (side * linkage.L[t])[:, None] * linkage.n[t],
            linkage.v[linkage.bar_hinge[bars]] - c)


def in_plane(q, normal):
    """A polyline (k, 3) with its component along ``normal`` (unit) taken out, relative
    to its first point: a bent bar as a plate cut in its plane bends."""
    q = np.asarray(q, float)
    return q - np.outer((q - q[0]) @ normal, normal)


def bar_cranks(linkage, stacking, hw):
    """{bar: (end, dz, a1, a2)}: each cranked bar's node end, its hub layer above its body
    layer along the unit normal, and where its pad and ramp end, mm (the thick-part
    model's, :func:`cranks`)."""
    if stacking.end_z is None:
        return {}
    z = stacking.z_rows
    cb, ck, a1, a2, _ = cranks(linkage, z, hw)
    return {int(b): (int(k), float(z[b, k] - z[b, 2]), float(x1), float(x2))
            for b, k, x1, x2 in zip(cb, ck, a1, a2)}


def crank_clashes(linkage, chirality, hub, body, side, arm, straight, hw, memo=None,
                  runs=None, compiled=True):
    """(U,) bool: the units at nodes where a candidate crank's ramp or body would meet
    another unit's capsules expanded (:func:`linkcad.linkage.hubs.crank_gaps`); their
    bars stay straight.

    ``memo``: a dict kept between calls (an optimiser's samples): a node whose bars'
    azimuths and crank outlines are those of its last call keeps its answer.
    ``runs``: the bars' (a1, a2) of :func:`crank_run` on these layers, when the caller
    has them. ``compiled``: the azimuths by
    :func:`linkcad.linkage.layer_kernels.bar_azimuths` (else numpy, its twin).
    """
    if np.all(straight):
        return np.zeros(linkage.n_units, bool)
    m, _ = unit_directions(linkage)
    k = node_track_of_units(linkage)
    u = linkage.bar_unit
    kb = k[u]
    first = np.full(linkage.n_tracks, -1)
    first[k[::-1]] = np.arange(linkage.n_units)[::-1]  # a reference unit per node track
    if compiled:
        from linkcad.linkage.layer_kernels import bar_azimuths

        phis = bar_azimuths(m, np.ascontiguousarray(linkage.n, float), first[kb], kb,
                            np.ascontiguousarray(u, np.int64),
                            np.ascontiguousarray(chirality, float))
    else:
        e1 = m[first[kb]]
        e2 = cross(linkage.n[kb], e1)
        phis = chirality[kb] * np.arctan2(np.sum(m[u] * e2, 1), np.sum(m[u] * e1, 1))
    a1, a2 = crank_run(hub, body, side, arm, hw, pins_along(linkage, hub)) if runs is None \
        else runs
    sg = np.sign(hub)
    el = crank_elements(np.abs(hub), body * sg, np.where(straight[u], arm, a1), a2, arm, hw)
    feats = np.column_stack([phis, el.reshape(len(phis), -1), straight[u], u])
    todo = np.ones(len(kb), bool)
    last = None if memo is None else memo.get("last")
    if last is not None and last[0].shape == feats.shape and np.array_equal(last[1], kb):
        # a node whose bars' features are its last call's keeps its answer
        todo = np.zeros(linkage.n_tracks, bool)
        todo[kb[np.any(feats != last[0], axis=1)]] = True
        todo = todo[kb]
    i, j = _node_pairs(kb, u)  # bars of two units at one node, lexsorted
    keep = ~straight[u][i] & todo[i]
    i, j = i[keep], j[keep]
    bad = crank_gaps(phis, el, i, j) <= 0.0 if len(i) else np.zeros(0, bool)
    bad_track = np.zeros(linkage.n_tracks, bool)
    if not todo.all():
        bad_track = last[2].copy()
        bad_track[kb[todo]] = False
    bad_track[kb[i[bad]]] = True
    if memo is not None:
        memo["last"] = (feats, kb.copy(), bad_track)
    return bad_track[k]


def _node_pairs(kb, u):
    """(i, j) int: the ordered pairs of bars of two units at one node (``kb``: each bar's
    node track, ``u``: its unit), lexsorted by (i, j) (topology only)."""
    return cached("node_pairs", (kb, u), lambda: _pairs_of(kb, u))


def _pairs_of(kb, u):
    g = _node_groups(kb)
    gi, gj = g[:, :, None], g[:, None, :]
    ok = (gi >= 0) & (gj >= 0)
    gi, gj = np.broadcast_to(gi, ok.shape)[ok], np.broadcast_to(gj, ok.shape)[ok]
    keep = u[gi] != u[gj]
    i, j = gi[keep], gj[keep]
    o = np.lexsort((j, i))
    return i[o].astype(np.int64), j[o].astype(np.int64)


def bent_off_plane(linkage, tol):
    """(B,) bool: the bars whose bend (``linkage.polylines``) leaves their plane by more
    than ``tol``, mm."""
    out = np.zeros(linkage.n_bars, bool)
    N = linkage.plane_normal[linkage.bar_unit]
    for b, q in linkage.polylines.items():
        q = np.asarray(q, float)
        out[b] = float(np.ptp((q - q[0]) @ N[b])) > tol
    return out


def partner_limit(linkage, z, hw, lo, hi, compiled=True):
    """Largest alpha in [lo, hi] where a unit's lower crank meets its partner's other arm.

    A unit's two cranked bars keep their order along its normal, so the lower
    bar's ramp (from its hub layer, above the partner's body, down to its own
    body) crosses the partner's body layer. Where the bars are angulated, the
    partner's far arm swings over that ramp as the scissor opens: the two bars
    turn about their shared hinge, so it is a question of the angle, in the unit
    plane, between the lower bar's node arm and the partner's far arm. Contact
    counts from the angle at which their outlines (half the bar width, and half
    the clearance on each, at the ramp's inner end) meet; the capsule models
    leave this pair out (two bars of one unit, a pitch apart elsewhere).

    The bars are rigid and turn by -+theta/2 about the hinge (paper 3.1), so that
    signed angle moves by exactly theta: each unit's contact is solved in closed
    form (the tests hold it to dense sampling).

    Parameters
    ----------
    z : (B, 3) float, mm
        The layers (:meth:`linkcad.linkage.layers.Stacking.z_rows`).
    compiled : bool
        Solve in :func:`linkcad.linkage.crank_kernels.partner_thetas` (numba), else in
        numpy (:func:`partner_thetas_reference`); the tests hold them equal.

    Returns
    -------
    alpha : float or None
    bars : (int, int) or None
        The lower bar and its partner.
    """
    lb, lk, ub, uf, rho = partner_arms(linkage, z, hw)
    if not len(lb) or hi < lo:
        return None, None
    if compiled:
        from linkcad.linkage.crank_kernels import partner_thetas

        g = linkage
        th = partner_thetas(g.p, g.n, g.L, g.v, np.asarray(g.center, float), g.bar_ends,
                            g.bar_hinge, g.plane_normal, g.bar_unit, lb, lk, ub, uf, rho,
                            float(hw.bar_width), float(hw.clearance), float(lo), float(hi))
    else:
        th = partner_thetas_reference(linkage, lb, lk, ub, uf, rho, hw, lo, hi)
    k = int(np.argmin(th))
    th_hi, th_lo = 2 * np.arccos(min(hi, 1.0)), 2 * np.arccos(max(lo, 0.0))
    if not th[k] <= th_lo:
        return None, None
    return (float(hi) if th[k] == th_hi else float(np.cos(th[k] / 2))), (int(lb[k]), int(ub[k]))


def partner_thetas_reference(linkage, lb, lk, ub, uf, rho, hw, lo, hi):
    """numpy reference of :func:`linkcad.linkage.crank_kernels.partner_thetas`: per
    pair the scissor angle (rad) at which the crank meets its partner, inf if never."""
    w, c = hw.bar_width, hw.clearance
    rho = np.maximum(rho, w)
    reach = np.arcsin(np.minimum(1.0, (w / 2 + c / 2) / rho)) * 2
    th_hi, th_lo = 2 * np.arccos(min(hi, 1.0)), 2 * np.arccos(max(lo, 0.0))
    psi0, p_len, q_len = _partner_angle(linkage, lb, lk, ub, uf, hi)
    step = min(0.5, max(th_lo - th_hi, 1e-3))
    psi1 = _partner_angle(linkage, lb, lk, ub, uf, np.cos((th_hi + step) / 2))[0]
    sign = np.where(np.angle(np.exp(1j * (psi1 - psi0))) >= 0, 1.0, -1.0)
    far = q_len + w / 2 + c / 2 >= rho  # the far arm reaches the ramp
    wrapped = np.angle(np.exp(1j * psi0))
    # theta past th_hi at which the signed angle enters [-reach, reach] (mod 2 pi)
    gap = np.where(sign > 0, -reach - wrapped, wrapped - reach) % (2 * np.pi)
    gap = np.where(np.abs(wrapped) <= reach, 0.0, gap)
    return np.where(far & (p_len > 0), th_hi + gap, np.inf)


def partner_arms(linkage, z, hw):
    """The pairs :func:`partner_limit` checks: (lower bar, its cranked end, partner bar,
    the partner's far end, distance of the ramp's inner end from the hinge (mm)), each
    (P,)."""
    cb, ck, a1, a2, arm = cranks(linkage, z, hw)
    empty = np.zeros(0, int)
    if not len(cb):
        return empty, empty, empty, empty, np.zeros(0)
    idx = -np.ones((linkage.n_bars, 2), np.int64)
    idx[cb, ck] = np.arange(len(cb))
    first = np.where(idx[:, 0] >= 0, 0, np.where(idx[:, 1] >= 0, 1, -1))  # a cranked end
    b0, b1 = linkage.unit_bars[:, 0], linkage.unit_bars[:, 1]
    ok = (first[b0] >= 0) & (first[b1] >= 0)
    b0, b1 = b0[ok], b1[ok]
    k0, k1 = first[b0], first[b1]
    low0 = linkage.bar_ends[b0, k0, 1] < 0  # the lower bar: its cranked end's side
    lb, lk = np.where(low0, b0, b1), np.where(low0, k0, k1)
    ub, uk = np.where(low0, b1, b0), np.where(low0, k1, k0)
    i = idx[lb, lk]
    return lb, lk, ub, 1 - uk, (arm[i] - a2[i]).astype(float)


def _partner_angle(linkage, lb, lk, ub, uf, alpha):
    """Signed angle (rad, about the unit normal) from the lower bar's node arm to the
    partner's far arm at alpha, and the two arms' lengths (mm)."""
    ends = linkage.bar_ends
    e = linkage.endpoints(alpha)
    h = linkage.hinges(alpha)[linkage.bar_hinge[lb]]
    p = e[ends[lb, lk, 0], (ends[lb, lk, 1] + 1) // 2] - h
    q = e[ends[ub, uf, 0], (ends[ub, uf, 1] + 1) // 2] - h
    nrm = linkage.plane_normal[linkage.bar_unit[lb]]
    psi = np.arctan2(np.einsum("ij,ij->i", cross(p, q), nrm), np.einsum("ij,ij->i", p, q))
    return psi, np.linalg.norm(p, axis=1), np.linalg.norm(q, axis=1)
