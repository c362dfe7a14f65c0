"""The joints' hardware along their axes, as the thick-part CCD sees it
(:mod:`linkcad.collision.thick_parts`): a bolt stack through an endpoint's or hinge's bars
(nut, washers, head), and per unit a hub's boss and screw, each a segment between two
particle rows.
"""

import numpy as np


def axes(linkage, bar_z, reach, hub_reach, compiled=True):
    """The joints' hardware along their axes, as segments between extra rows.

    Per bolt stack (an endpoint off the graph nodes with two or more bars: one bolt
    through all of them, as the kit builds it; a unit's hinge): from ``reach`` below
    its lowest bar to ``reach`` above its highest, along its (first) unit's plane
    normal; per hub pin (a node track's endpoint, per unit) from the unit plane to
    ``hub_reach`` past the bar.

    Returns
    -------
    O, A, B : (2S, 3) float
        The segments' ends, as :func:`linkcad.collision.thick_parts.particles` rows.
    row : (S,) int
        A particle row of each segment (its edge and joint are the segment's).

    ``compiled``: by :func:`linkcad.collision.part_kernels.axis_rows` (else numpy, its
    twin).
    """
    g = axis_groups(linkage)
    if not len(g["row"]):
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int64)
    m = g["members"]
    z = np.asarray(bar_z, float)
    z = np.repeat(z[:, None], 3, axis=1) if z.ndim == 1 else z
    if compiled:
        from linkcad.collision.part_kernels import axis_rows

        lk = linkage
        O, A, B = axis_rows(m, g["member_rows"], g["end"], g["track"], g["hinge"], g["side"],
                            g["unit"], g["hub"], np.ascontiguousarray(z).ravel(),
                            lk.plane_normal, lk.bar_unit, lk.p, lk.L, lk.n, lk.v,
                            np.asarray(lk.center, float), float(reach), float(hub_reach))
        return O, A, B, g["row"]
    have = m >= 0
    nrm = linkage.plane_normal[g["unit"]]
    # a bolt through the coplanar units of an edge: their layers along the first's normal
    flip = np.sign(np.einsum("gmk,gk->gm", linkage.plane_normal[linkage.bar_unit[
        np.maximum(m, 0)]], nrm))
    zz = z.ravel()[np.maximum(g["member_rows"], 0)] * np.where(flip == 0, 1.0, flip)
    lo = np.where(have, zz, np.inf).min(axis=1) - reach
    hi = np.where(have, zz, -np.inf).max(axis=1) + reach
    far = zz[np.arange(len(m)), np.argmax(np.where(have, np.abs(zz), -1.0), axis=1)]
    hub = g["hub"]
    lo = np.where(hub, np.where(far >= 0, 0.0, far - hub_reach), lo)
    hi = np.where(hub, np.where(far >= 0, far + hub_reach, 0.0), hi)
    c = linkage.center
    end, t, s = g["end"], g["track"], g["side"]
    A = np.where(end[:, None], linkage.p[t] - c, linkage.v[g["hinge"]] - c)
    B = np.where(end[:, None], (s * linkage.L[t])[:, None] * linkage.n[t], 0.0)
    O = np.stack([lo[:, None] * nrm, hi[:, None] * nrm], axis=1).reshape(-1, 3)
    return O, np.repeat(A, 2, axis=0), np.repeat(B, 2, axis=0), g["row"]


_GROUPS = {}


def axis_groups(linkage):
    """The joints' hardware groups of a linkage's topology (cached): per (endpoint, unit)
    with hardware and per (hinge, unit), its bars and their particle rows (padded with
    -1), whether it is a hub,
    its track, side, hinge and unit, and a particle row of it."""
    key = (linkage.bar_ends.tobytes(), linkage.bar_unit.tobytes(), linkage.bar_hinge.tobytes(),
           linkage.track_node.tobytes())
    if key in _GROUPS:
        return _GROUPS[key]
    ends = linkage.bar_ends
    groups, count = {}, {}
    for b in range(linkage.n_bars):
        u = int(linkage.bar_unit[b])
        for k in range(2):
            t, s = int(ends[b, k, 0]), int(ends[b, k, 1])
            # a hub's pins, one per unit; elsewhere one bolt through all the joint's bars
            g = (1, t, s, u if linkage.track_node[t] >= 0 else -1)
            groups.setdefault(g, []).append((b, 3 * b + k))
            count[(t, s)] = count.get((t, s), 0) + 1
        groups.setdefault((0, int(linkage.bar_hinge[b]), 0, u), []).append((b, 3 * b + 2))
    keep = [(k, v) for k, v in groups.items() if not (k[0] and count[(k[1], k[2])] < 2)]
    width = max((len(v) for _, v in keep), default=1)
    members = -np.ones((len(keep), width), np.int64)
    member_rows = -np.ones((len(keep), width), np.int64)
    for i, (_, v) in enumerate(keep):
        members[i, :len(v)] = [b for b, _ in v]
        member_rows[i, :len(v)] = [r for _, r in v]
    end = np.array([k[0] == 1 for k, _ in keep], bool)
    idx = np.array([k[1] for k, _ in keep], np.int64)
    out = {"members": members, "member_rows": member_rows, "end": end,
           "track": np.where(end, idx, 0), "hinge": np.where(end, 0, idx),
           "side": np.array([k[2] for k, _ in keep], float),
           "unit": linkage.bar_unit[members[:, 0]].astype(np.int64),
           "hub": end & (linkage.track_node[np.where(end, idx, 0)] >= 0),
           "row": np.array([v[0][1] for _, v in keep], np.int64)}
    if len(_GROUPS) > 32:
        _GROUPS.clear()
    _GROUPS[key] = out
    return out
