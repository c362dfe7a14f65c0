"""Compiled pieces of the layer rule (numba), asked of every sample an optimiser scores.

:func:`linkcad.linkage.layers.layer_rows` and the thick-part rows
(:mod:`linkcad.collision.thick_parts`) ask, per sample, for every bar's crank
(:func:`linkcad.linkage.cranks.crank_run`, three times), every node's azimuth gaps
(:func:`linkcad.linkage.nodes.hub_gaps`, the offset table's key), every bar's
azimuth round its node track and whether another unit's pin points along it
(:func:`linkcad.linkage.cranks.pins_along`). In numpy each is a few dozen small
array operations, 40-200 us a sample on the 120-unit sphere; these are the same
formulas in one loop each, with the trigonometric constants computed by the
callers as numpy does, held equal to the numpy forms by the tests.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def crank_runs(z_hub, z_body, side, arm, along, R, pitch, hub, cos_b, sin_b, tan_b,
               stagger, half_width):
    """Each arm's pad end a1, ramp end a2 (mm) and whether its crank fits, as
    :func:`linkcad.linkage.cranks.crank_run` and :func:`~linkcad.linkage.cranks.crank_fits`.

    Parameters
    ----------
    z_hub, z_body, arm : (n,) float, mm
    side : (n,) int
    along : (n,) bool
    R, pitch, hub : float, mm
        Capsule reach, layer pitch, a hub screw's reach past its layer.
    cos_b, sin_b, tan_b : float
        Of the ramp's slope.
    stagger : float, mm
        The side +1 ramp's later start (``pitch (1 / cos - 1) / tan + 0.1``).
    half_width : float, mm
        Half the bar's width (:func:`linkcad.linkage.cranks.turn_shift`).

    Returns
    -------
    a1, a2 : (n,) float, mm
    fits : (n,) bool
    """
    n = z_hub.shape[0]
    a1, a2, fits = np.empty(n), np.empty(n), np.empty(n, np.bool_)
    h = half_width
    for i in range(n):
        zh, zb = z_hub[i], z_body[i]
        reach = abs(zh) + (pitch if side[i] < 0 else 0.0) + hub
        below = 1.5 * pitch if zb * zh < 0 else 0.0
        over = reach + (R + below * cos_b) / sin_b
        least = R + abs(zh - zb) / tan_b
        e = (max(over, least) if along[i] else least) + (stagger if side[i] > 0 else 0.0)
        if side[i] > 0:
            rho0 = arm[i] - e
            if rho0 > h:
                rho = np.sqrt(max(rho0 * rho0 - h * h, 0.0))
                e += np.hypot(rho, h) - rho
            else:
                e += h
        top = arm[i] - R
        fits[i] = e <= top
        e = min(e, top)
        a2[i] = e
        a1[i] = max(min(R, e), e - abs(zh - zb) / tan_b)
    return a1, a2, fits


@njit(cache=True, inline="always")
def _azimuth(m, n, ref, t, u):
    """Unit u's direction round track t (rad, counter-clockwise seen along it) from unit
    ref's: ``atan2(m_u . (n_t x m_ref), m_u . m_ref)``."""
    e1x, e1y, e1z = m[ref, 0], m[ref, 1], m[ref, 2]
    nx, ny, nz = n[t, 0], n[t, 1], n[t, 2]
    e2x, e2y, e2z = ny * e1z - nz * e1y, nz * e1x - nx * e1z, nx * e1y - ny * e1x
    x = m[u, 0] * e1x + m[u, 1] * e1y + m[u, 2] * e1z
    y = m[u, 0] * e2x + m[u, 1] * e2y + m[u, 2] * e2z
    return np.arctan2(y, x)


@njit(cache=True)
def bar_azimuths(m, n, ref, track, unit, chirality):
    """Per item i, unit ``unit[i]``'s azimuth round track ``track[i]`` from unit ``ref[i]``,
    mirrored by the track's chirality, (n,) float, rad (as
    :func:`linkcad.linkage.nodes.unit_azimuths`)."""
    out = np.empty(unit.shape[0])
    for i in range(unit.shape[0]):
        t = track[i]
        out[i] = chirality[t] * _azimuth(m, n, ref[i], t, unit[i])
    return out


@njit(cache=True)
def node_gaps(m, n, units, node_track):
    """Azimuth gaps between cyclically adjacent units round each node's track, (N, V)
    float, rad, inf where padded, as :func:`linkcad.linkage.nodes.hub_gaps`.

    ``units``: (N, V) int, -1 padded (:func:`linkcad.linkage.nodes.node_units`);
    ``node_track``: (U,) each unit's node track."""
    N, V = units.shape
    out = np.full((N, V), np.inf)
    az = np.empty(V)
    two_pi = 2 * np.pi
    for r in range(N):
        u0 = units[r, 0]
        t = node_track[u0]
        k = 0
        for c in range(V):
            u = units[r, c]
            if u < 0:
                continue
            a = _azimuth(m, n, u0, t, u)
            a = np.mod(a, two_pi)
            az[k] = a
            k += 1
        s = np.sort(az[:k])
        for c in range(k - 1):
            out[r, c] = s[c + 1] - s[c]
        if k > 1:
            out[r, V - 1] = s[0] + two_pi - s[k - 1]
    return out


@njit(cache=True)
def pins_along(m, normal, sg, unit, groups, cos_along):
    """(B,) bool: bars along which another unit's pin at their node points, as
    :func:`linkcad.linkage.cranks.pins_along`: ``groups`` (G, W) the bars of each node,
    -1 padded; a pin is its unit's ``normal`` times the bar's ``sg``."""
    out = np.zeros(unit.shape[0], np.bool_)
    G, W = groups.shape
    for g in range(G):
        for a in range(W):
            ba = groups[g, a]
            if ba < 0:
                continue
            ua = unit[ba]
            for b in range(W):
                bb = groups[g, b]
                if bb < 0 or unit[bb] == ua:
                    continue
                ub = unit[bb]
                d = (m[ua, 0] * normal[ub, 0] * sg[bb] + m[ua, 1] * normal[ub, 1] * sg[bb]
                     + m[ua, 2] * normal[ub, 2] * sg[bb])
                if d > cos_along:
                    out[ba] = True
                    break
    return out


@njit(cache=True)
def bar_layers(tau, normal, chirality, node_track, unit_offset, node_side, bar_unit, pitch):
    """Each bar's hub and body layer, each unit's side and whether an edge's two units
    lie on one side, as :func:`linkcad.linkage.layers.hub_layers`,
    :func:`~linkcad.linkage.layers.body_layers`, :func:`~linkcad.linkage.layers.unit_sides`
    and :func:`~linkcad.linkage.layers.sides_agree` give them.

    Parameters
    ----------
    tau, normal : (U, 3) float
        Each unit's counter-clockwise tangent round its node track and plane normal.
    chirality : (T,) float, +-1
    node_track : (U,) int
    unit_offset : (U,) float, mm
        :func:`linkcad.linkage.layers.unit_offsets`.
    node_side : (B,) int
        :func:`linkcad.linkage.nodes.node_sides`.
    bar_unit : (B,) int

    Returns
    -------
    hub, body : (B,) float, mm
    sides : (U,) float, +-1
    agree : (U // 2,) bool
    """
    U, nb = normal.shape[0], bar_unit.shape[0]
    s, flip = np.empty(U), np.empty(U)
    for u in range(U):
        x = tau[u, 0] * normal[u, 0] + tau[u, 1] * normal[u, 1] + tau[u, 2] * normal[u, 2]
        s[u] = np.sign(x) * chirality[node_track[u]]
        e = u & ~1  # the edge's first unit
        y = normal[u, 0] * normal[e, 0] + normal[u, 1] * normal[e, 1] \
            + normal[u, 2] * normal[e, 2]
        flip[u] = np.sign(y)
    side = np.empty(U)
    agree = np.empty(U // 2, np.bool_)
    for u in range(U):
        e = u & ~1
        side[u] = s[e] * flip[e] * (1.0 if u % 2 == 0 else -1.0) * flip[u]
    for e in range(U // 2):
        agree[e] = s[2 * e] * flip[2 * e] == s[2 * e + 1] * flip[2 * e + 1]
    hub, body = np.empty(nb), np.empty(nb)
    for b in range(nb):
        u = bar_unit[b]
        up = node_side[b] > 0
        hub[b] = s[u] * (unit_offset[u] + (pitch if up else 0.0))
        outer = up == (side[u] == s[u])
        body[b] = side[u] * (0.5 * pitch + (pitch if outer else 0.0))
    return hub, body, s, agree
