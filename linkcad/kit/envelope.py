"""The range the kit claims: conservative capsules round every part.

(The exact check of the solids is :mod:`linkcad.kit.clearance`.)

- :func:`envelope_range` - conservative capsules (bars: a capsule round each
  arm's layer centreline whose radius is the bar section's half diagonal;
  joints: one capsule round each bolt stack or hub pin) sampled densely over
  the linkage's range and bisected. Capsules contain the solids, so the range
  they clear is the range the kit *claims*. Pairs that the stacking rule
  separates for every alpha (parallel bars on distinct layers of one edge,
  flat bars pinned to one hub, parts of one joint) and the joints at a track's
  two ends (they translate apart along it, nearest at alpha_max) are left to the
  exact check; a bar bent out of its plane loses the hub exemption. A cranked
  bar (:func:`linkcad.linkage.cranks.crank_run`) keeps it for its pad only: its
  ramp and body are checked against the hub's other units, as the thick-part
  CCD that design and optimise score does.
"""

from dataclasses import dataclass, field

import numpy as np

from linkcad.collision.broadphase import box_pairs
from linkcad.collision.distance import segment_distance
from linkcad.linkage.hubs import capsule_sizes


@dataclass
class Capsules:
    """Capsules of a kit: owner ids for exemptions and how each end moves."""

    radius: np.ndarray  # (C,)
    group: list  # per capsule: set of exemption keys
    ends: list  # per capsule: two (kind, index, side, offset (3,)) end specs
    packed: tuple = field(default=None, repr=False)  # (the ends as arrays, on first use)


BEND_TOL = 0.25  # mm: how far a bent bar's capsules may cut its centreline's corners


def crank_centreline(q, hinge, end, dz, a1, a2, normal):
    """A cranked bar's centreline from its body-layer centreline (k, 3) (end 0 - hinge -
    end 1, world): points inserted where the pad and ramp end (distance along the
    chord from the cranked end towards the hinge), then lifted by the crank.

    Returns
    -------
    points : (m, 3) float, mm
    pad : (m - 1,) bool
        The segments on the pad.
    """
    from linkcad.linkage.cranks import crank_lift

    q = np.asarray(q, float)
    if end == 1:
        q, hinge = q[::-1], len(q) - 1 - hinge
    d = q[hinge] - q[0]
    d = d / np.linalg.norm(d)
    u = (q - q[0]) @ d
    pts, us = [q[0]], [u[0]]
    for k in range(1, len(q)):
        for cut in (a1, a2):
            if us[-1] < cut < u[k]:
                f = (cut - us[-1]) / (u[k] - us[-1])
                pts.append(pts[-1] + f * (q[k] - pts[-1]))
                us.append(cut)
        pts.append(q[k])
        us.append(u[k])
    pts, us = np.array(pts), np.array(us)
    pts = pts + (dz * crank_lift(us, a1, a2))[:, None] * normal
    pad = (us[:-1] <= a1 + 1e-9) & (us[1:] <= a1 + 1e-9)
    if end == 1:
        pts, pad = pts[::-1], pad[::-1]
    return pts, pad


def kit_capsules(model, linkage, hw):
    """Capsules that contain every part, with exemption keys per capsule."""
    from linkcad.linkage.cranks import bar_cranks, in_plane

    st = model.stacking
    N = linkage.plane_normal[linkage.bar_unit]
    size = capsule_sizes(hw)
    rho_bar, rho_joint = size["bar"], size["joint"]
    radius, group, ends = [], [], []
    joint_of = {}
    flat = {b: float(np.ptp((np.asarray(q) - np.asarray(q)[0]) @ N[b])) < 1e-6
            for b, q in linkage.polylines.items()}
    for ji, j in enumerate(model.joints):
        if j.kind == "free":
            continue
        for b in j.bars:
            keys = joint_of.setdefault(b, set())
            if j.kind == "stack":
                keys.add(("joint", ji))
            else:  # its own pin; all of the hub while the bar is flat (cross-section proof)
                keys.add(("pin", ji, int(b)))
                if flat.get(b, True):
                    keys.add(("hub", ji))
    edge = linkage.bar_unit // 2
    crank = bar_cranks(linkage, st, hw)
    pts = linkage.bar_points(float(linkage.alpha_range[1]))
    for b in range(linkage.n_bars):
        off = st.bar_z[b] * N[b]
        keys = {("bar", b), ("edge", int(edge[b]))} | joint_of.get(b, set())
        if b in crank:  # pad with the hub, ramp and body against it
            end, dz, a1, a2 = crank[b]
            q, hinge, tol = pts[b], 1, 0.0
            if b in linkage.polylines:  # cut from a plate: its bend in the plane (parts.py)
                q = in_plane(linkage.polylines[b], N[b])
                hinge = int(np.argmin(np.linalg.norm(q - pts[b][1], axis=1)))
                tol = BEND_TOL
            c, pad = crank_centreline(q + off, hinge, end, dz, a1, a2, N[b])
            free = {k for k in keys if k[0] != "hub"}
            for part, group_keys in ((pad, keys), (~pad, free)):
                for k0, k1 in _runs(part):
                    sub = c[k0:k1 + 1]
                    keep = simplify_polyline(sub, tol) if tol > 0 else np.arange(len(sub))
                    for p0, p1 in zip(sub[keep[:-1]], sub[keep[1:]]):
                        radius.append(rho_bar + tol)
                        group.append(group_keys)
                        ends.append((("bar", b, 0, p0), ("bar", b, 0, p1)))
            continue
        if b in linkage.polylines:  # bent bar: capsules along a simplified centreline
            q = np.asarray(linkage.polylines[b], float) + off
            keep = simplify_polyline(q, BEND_TOL)
            for p0, p1 in zip(q[keep[:-1]], q[keep[1:]]):
                radius.append(rho_bar + BEND_TOL)  # contains the points left out
                group.append(keys)
                ends.append((("bar", b, 0, p0), ("bar", b, 0, p1)))
            continue
        for k in range(2):
            t, s = linkage.bar_ends[b, k]
            radius.append(rho_bar)
            group.append(keys)
            ends.append((("endpoint", int(t), int(s), off), ("hinge", int(linkage.bar_hinge[b]), 0, off)))
    for ji, j in enumerate(model.joints):
        if j.kind == "free":
            continue
        spec = ("endpoint", j.at[1], j.at[2]) if j.at[0] == "endpoint" else ("hinge", j.at[1], 0)
        # the joints at a track's two ends only translate along it, nearest at alpha_max,
        # which the exact check samples: the pair is left to it (as design's model does)
        keys = {("joint", ji)} | ({("track", int(j.at[1]))} if j.at[0] == "endpoint" else set())
        if j.kind == "hub":
            reach = size["hub"]
            for b, pin, D in zip(j.bars, j.pins, j.z):
                radius.append(rho_joint)
                group.append(keys | {("hub", ji), ("pin", ji, int(b))})
                ends.append((spec + (np.zeros(3),), spec + (pin * (D + reach),)))
        else:
            a = j.axis / np.linalg.norm(j.axis)
            lo, hi = min(j.z) - size["below"], max(j.z) + size["above"]
            radius.append(rho_joint)
            group.append(keys)
            ends.append((spec + (a * lo,), spec + (a * hi,)))
    return Capsules(np.array(radius), group, ends)


def _runs(mask):
    """(first, last) point indices of each run of True segments in ``mask``."""
    out, k = [], 0
    while k < len(mask):
        if mask[k]:
            j = k
            while j + 1 < len(mask) and mask[j + 1]:
                j += 1
            out.append((k, j + 1))
            k = j + 1
        else:
            k += 1
    return out


def simplify_polyline(q, tol):
    """Indices of a sub-polyline of q (k, 3) within tol of every point (Douglas-Peucker).

    A capsule on each kept segment, its radius grown by ``tol``, contains the
    capsules of the segments it replaces: a bent bar of a hundred particles
    needs a handful of capsules, not a hundred.
    """
    keep = np.zeros(len(q), bool)
    keep[[0, -1]] = True
    todo = [(0, len(q) - 1)]
    while todo:
        a, b = todo.pop()
        if b - a < 2:
            continue
        d = segment_distance(q[a + 1:b], q[a + 1:b], np.broadcast_to(q[a], (b - a - 1, 3)),
                     np.broadcast_to(q[b], (b - a - 1, 3)))
        k = int(d.argmax())
        if d[k] > tol:
            keep[a + 1 + k] = True
            todo += [(a, a + 1 + k), (a + 1 + k, b)]
    return np.flatnonzero(keep)


def _bar_motions(linkage, alpha):
    """(B, 4, 4) rigid motions of the bars from alpha_max to alpha."""
    from linkcad.linkage.motion import bar_motion

    return bar_motion(linkage, linkage.alpha_range[1], alpha)


def _capsule_points(caps, linkage, alpha):
    """(C, 2, 3) capsule end points at alpha, all capsules at once (the ends' kinds,
    indices and offsets packed into arrays once per :class:`Capsules`)."""
    kind, idx, col, off = _packed(caps)
    out = np.empty(off.shape)
    bar, end, hinge = kind == 0, kind == 1, kind == 2
    if bar.any():  # ``off`` is the point itself at alpha_max
        M = _bar_motions(linkage, alpha)[idx[bar]]
        out[bar] = np.einsum("nij,nj->ni", M[:, :3, :3], off[bar]) + M[:, :3, 3]
    if end.any():
        out[end] = linkage.endpoints(alpha)[idx[end], col[end]] + off[end]
    if hinge.any():
        out[hinge] = linkage.hinges(alpha)[idx[hinge]] + off[hinge]
    return out


KINDS = {"bar": 0, "endpoint": 1, "hinge": 2}


def _packed(caps):
    # (kind (C, 2) int, index (C, 2) int, endpoint column (C, 2) int, offset (C, 2, 3))
    if caps.packed is None:
        specs = [e for pair in caps.ends for e in pair]
        kind = np.array([KINDS[e[0]] for e in specs], int).reshape(-1, 2)
        idx, side = np.array([e[1:3] for e in specs], int).reshape(-1, 2, 2).transpose(2, 0, 1)
        off = np.array([e[3] for e in specs], float).reshape(-1, 2, 3)
        caps.packed = (kind, idx, (side + 1) // 2, off)
    return caps.packed


def candidate_pairs(caps, linkage, alphas):
    """Capsule pairs whose boxes, swept over ``alphas``, overlap and are not exempt."""
    P = np.stack([_capsule_points(caps, linkage, a) for a in alphas])  # (A, C, 2, 3)
    lo = P.min(axis=(0, 2)) - caps.radius[:, None]
    hi = P.max(axis=(0, 2)) + caps.radius[:, None]
    pairs = box_pairs(lo, hi)
    keep = [not (caps.group[i] & caps.group[j]) for i, j in pairs]
    return pairs[np.asarray(keep, bool)] if len(pairs) else pairs, P


def _margin(caps, P, pairs, chunk=4_000_000):
    """Smallest surface distance over pairs, per pose set P (A, C, 2, 3) -> (A,), and argmin.

    Pairs go in chunks of about ``chunk`` distances, so memory stays bounded.
    """
    best, arg = np.full(len(P), np.inf), np.zeros(len(P), int)
    step = max(1, chunk // max(len(P), 1))
    for s in range(0, len(pairs), step):
        i, j = pairs[s:s + step, 0], pairs[s:s + step, 1]
        d = segment_distance(P[:, i, 0], P[:, i, 1], P[:, j, 0], P[:, j, 1]) - caps.radius[i] - \
            caps.radius[j]
        k = d.argmin(axis=1)
        m = d[np.arange(len(P)), k]
        better = m < best
        best[better], arg[better] = m[better], s + k[better]
    return best, arg


def theta_grid(lo, hi, n):
    """n alphas from hi down to lo, uniform in theta = 2 acos(alpha)."""
    th = np.linspace(2 * np.arccos(hi), 2 * np.arccos(lo), n)
    return np.cos(th / 2)


def envelope_range(model, linkage, hw, lo, samples=160, refine=30):
    """The alpha range ``[a, alpha_max]`` the capsules clear, a >= lo.

    Returns
    -------
    claim : (2,) float or None
        None when the capsules meet already at alpha_max.
    blocker : dict or None
        Where the claim stops: ``{"alpha", "pair": (i, j)}`` (capsules), or ``{"alpha",
        "bars"}`` (a unit's crank and its partner, :func:`linkcad.linkage.cranks.partner_limit`).
    """
    from linkcad.linkage.cranks import partner_limit

    a_p, bars = partner_limit(linkage, model.stacking.z_rows, hw, lo, model.alpha_max)
    if a_p is not None:  # the capsules leave a unit's two bars out: this pair ends it
        if a_p >= model.alpha_max:
            return None, {"alpha": float(a_p), "bars": list(bars)}
        lo = a_p
    claim, blocker = _capsule_range(model, linkage, hw, lo, samples, refine)
    if a_p is not None and claim is not None and claim[0] == lo:
        return claim, {"alpha": float(a_p), "bars": list(bars)}
    return claim, blocker


def _capsule_range(model, linkage, hw, lo, samples, refine):
    caps = kit_capsules(model, linkage, hw)
    hi = model.alpha_max
    alphas = theta_grid(lo, hi, samples)
    pairs, P = candidate_pairs(caps, linkage, alphas)
    m, arg = _margin(caps, P, pairs)
    bad = np.flatnonzero(m < -1e-6)
    if len(bad) == 0:
        return np.array([lo, hi]), None
    k = int(bad[0])
    if k == 0:
        return None, {"alpha": float(hi), "pair": pairs[arg[0]].tolist()}
    a_ok, a_bad = alphas[k - 1], alphas[k]
    for _ in range(refine):
        mid = 0.5 * (a_ok + a_bad)
        mm, _ = _margin(caps, _capsule_points(caps, linkage, mid)[None], pairs)
        a_ok, a_bad = (mid, a_bad) if mm[0] >= -1e-6 else (a_ok, mid)
    return np.array([a_ok, hi]), {"alpha": float(a_bad), "pair": pairs[arg[k]].tolist()}
