"""A linkage around its graph nodes: the units at each node, their directions across the
node's track, the gaps between them, and each bar's node end and arm.

Topology and geometry only; the layer rule that uses them is
:mod:`linkcad.linkage.layers`.
"""

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.linkage.memo import memo
from linkcad.vectors import cross


def unit_vectors(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def node_track_of_units(linkage):
    """(U,) track index of each unit's graph-node track."""
    return memo("node_track", (linkage.unit_tracks, linkage.track_node),
                 lambda: _node_track_of_units(linkage))


def _node_track_of_units(linkage):
    tr = linkage.unit_tracks
    is_node = linkage.track_node[tr] >= 0
    if not np.all(is_node.sum(axis=1) == 1):
        bad = int(np.flatnonzero(is_node.sum(axis=1) != 1)[0])
        raise LinkcadError("a scissor unit must join one node track and one mid track",
                           source="linkage.json", item=f"scissor_units[{bad}]",
                           fix="rewrite linkage.json with 'linkcad design' (each unit "
                               "spans one node's track and one edge's mid track)")
    return np.where(is_node[:, 0], tr[:, 0], tr[:, 1])


def unit_directions(linkage):
    """Per unit, the direction m from its node track to its hinge across the track and
    the counter-clockwise tangent ``tau = n x m`` (both (U, 3) unit)."""
    return memo("unit_directions", (linkage.unit_tracks, linkage.track_node, linkage.n,
                                     linkage.v, linkage.p, linkage.unit_hinge),
                 lambda: _unit_directions(linkage))


def _unit_directions(linkage):
    k = node_track_of_units(linkage)
    n = linkage.n[k]
    d = linkage.v[linkage.unit_hinge] - linkage.p[k]
    m = unit_vectors(d - np.sum(d * n, axis=1, keepdims=True) * n)
    return m, cross(n, m)


def node_sides(linkage):
    """(B,) the side of each bar's end on its unit's node track."""
    k = node_track_of_units(linkage)
    ends = linkage.bar_ends
    return np.where(ends[:, 0, 0] == k[linkage.bar_unit], ends[:, 0, 1], ends[:, 1, 1])


def node_arms(linkage):
    """(B,) float, mm: each bar's node arm, from its graph-node end to its hinge.

    A bar is rigid (paper 3.1: the arm is the same at every alpha), so it is taken
    expanded, |p - v|: the same bits whatever the alpha range, which lets an
    optimiser's caches see which bars a sample left alone.
    """
    k = node_track_of_units(linkage)[linkage.bar_unit]
    return np.linalg.norm(linkage.p[k] - linkage.v[linkage.bar_hinge], axis=1)


def endpoint_bars(linkage):
    at = {}
    for b in range(linkage.n_bars):
        for t, s in linkage.bar_ends[b]:
            at.setdefault((int(t), int(s)), []).append(b)
    return at


def coplanar(normals, tol=1e-6):
    return np.all(np.linalg.norm(np.cross(normals[0], normals), axis=1) < tol)


def hub_azimuths(linkage, chirality):
    """Hub endpoints: {(track, side): (bars, azimuths (d,) rad)}, azimuths of the bars'
    unit directions m around the track, counter-clockwise seen along the track."""
    m, _ = unit_directions(linkage)
    out = {}
    for (t, s), bars in sorted(endpoint_bars(linkage).items()):
        units = linkage.bar_unit[bars]
        if linkage.track_node[t] < 0 or len(bars) < 2 or \
                coplanar(linkage.plane_normal[units]):
            continue
        n = linkage.n[t]
        e1 = m[units[0]]
        e2 = np.cross(n, e1)
        # a clockwise node is the mirror image of a counter-clockwise one
        out[(t, s)] = (np.asarray(bars),
                       chirality[t] * np.arctan2(m[units] @ e2, m[units] @ e1))
    return out


def node_units(linkage):
    """Units at each graph node, (N, valence) int padded with -1 (topology only)."""
    k = node_track_of_units(linkage)
    node = linkage.track_node[k]
    out = -np.ones((node.max() + 1, np.bincount(node).max()), np.int64)
    fill = np.zeros(len(out), np.int64)
    for u, i in enumerate(node):
        out[i, fill[i]] = u
        fill[i] += 1
    return out


def unit_azimuths(linkage, units, chirality, compiled=True):
    """Each node's units' azimuths around its track, (N, valence) float, rad (nan where
    padded), as :func:`hub_azimuths` gives them (mirrored at chirality -1); ``units``
    from :func:`node_units`. ``compiled``: by
    :func:`linkcad.linkage.layer_kernels.bar_azimuths` (else numpy, its twin)."""
    m, _ = unit_directions(linkage)
    valid = units >= 0
    u = np.where(valid, units, 0)
    t = node_track_of_units(linkage)[u[:, 0]]
    if compiled:
        from linkcad.linkage.layer_kernels import bar_azimuths

        V = units.shape[1]
        az = bar_azimuths(m, np.ascontiguousarray(linkage.n, float), np.repeat(u[:, 0], V),
                          np.repeat(t, V), u.ravel(),
                          np.ascontiguousarray(chirality, float)).reshape(units.shape)
        return np.where(valid, az, np.nan)
    e1 = m[u[:, 0]]
    e2 = cross(linkage.n[t], e1)
    az = np.arctan2(np.einsum("nvk,nk->nv", m[u], e2), np.einsum("nvk,nk->nv", m[u], e1))
    return np.where(valid, np.asarray(chirality, float)[t][:, None] * az, np.nan)


def hub_gaps(linkage, units, compiled=True):
    """Azimuth gaps between cyclically adjacent units around each node's track,
    (N, valence) float, rad (inf where padded); ``units`` from :func:`node_units`.
    ``compiled``: by :func:`linkcad.linkage.layer_kernels.node_gaps` (else numpy, its
    twin)."""
    if compiled:
        from linkcad.linkage.layer_kernels import node_gaps

        m, _ = unit_directions(linkage)
        return node_gaps(m, np.ascontiguousarray(linkage.n, float),
                         np.ascontiguousarray(units, np.int64), node_track_of_units(linkage))
    valid = units >= 0
    az = unit_azimuths(linkage, units, np.ones(linkage.n_tracks), compiled=False)
    az = np.sort(np.where(valid, np.mod(az, 2 * np.pi), np.inf), axis=1)  # padding last
    with np.errstate(invalid="ignore"):
        gaps = np.diff(az, axis=1)  # inf or nan (inf - inf) where padding
    last = np.max(np.where(valid, az, -np.inf), axis=1)
    wrap = np.where(valid.sum(axis=1) > 1, az[:, 0] + 2 * np.pi - last, np.inf)
    return np.column_stack([np.where(np.isfinite(gaps), gaps, np.inf), wrap])
