"""Joints and the layer stacking rule of the kit (paper Fig. 11).

Every bar is a flat plate parallel to its scissor unit's plane, offset from
the plane by its *layer* ``z`` along the unit's plane normal. Moving a bar
along its rotation axis keeps the mechanism exact, so the offsets are free
to choose; they are chosen so that parts never share a layer where they
could meet:

- Hub rule. At a graph node the units' planes all contain the node's track.
  Looking down the track, every bar that ends on it is offset
  counter-clockwise (towards ``n x m``, ``m`` the unit's direction from the
  track to its hinge; clockwise at nodes of chirality -1, chosen by
  :func:`node_chirality`): the bar at the side -1 endpoint by ``D_u``, the bar at
  the side +1 endpoint by ``D_u + pitch``. The two bars of a unit sit on
  adjacent layers, so the hinge stack is short.
- Edge rule. The two units of a graph edge are coplanar (the CCD skips their
  pairs). If their counter-clockwise sides agree, the second unit uses
  an offset at least ``2 pitch`` away from the first's; otherwise they lie on
  opposite sides of the plane. Either way the four bars of an edge lie on
  four distinct layers.
- ``pitch = bar thickness + axial gap``. ``D`` (one per node) is the smallest
  offset for which, at the node's hubs, no bar, washer or screw head of one unit comes within
  the clearance of another unit's bar or of the hub's bosses (a 2D check in
  the plane across the track, exact for every alpha because hubs only
  translate and bars only turn in their planes).

Joints: at a node endpoint whose units are not all coplanar, a printed
*hub* carries one pin (a screw into a boss) per unit, each along its unit's
plane normal; every other joint with two or more bars is a *stack*: one
bolt through the bars, printed spacers filling empty layers, washers and a
nut. An endpoint reached by one bar only is *free* (no hardware).
"""

from dataclasses import dataclass, field

import numpy as np

from .errors import LinkcadError

#: Modelled gap between parts that touch when assembled (head/washer/nut); avoids
#: coplanar faces in the boolean checks.
TOUCH = 0.02


@dataclass
class Joint:
    """One joint of the kit.

    Attributes
    ----------
    kind : {"hub", "stack", "free"}
    at : tuple
        ``("endpoint", track, side)`` or ``("hinge", hinge)``.
    bars : list of int
    axis : (3,) float or None
        Bolt axis of a stack (unit; the head is on the + side).
    z : list of float, mm
        Each bar's mid-plane along ``axis`` (stack) or along its pin (hub).
    pins : (P, 3) float or None
        Hub pin directions, unit vectors from the joint outwards, one per bar.
    """

    kind: str
    at: tuple
    bars: list
    axis: np.ndarray = None
    z: list = field(default_factory=list)
    pins: np.ndarray = None


@dataclass
class Stacking:
    """Layers of all bars and the joints of the kit.

    Attributes
    ----------
    D : (T,) float, mm
        Layer offset per node track (the hubs of a node need it; mid tracks unused).
    pitch : float, mm
    bar_z : (B,) float, mm
        Bar mid-plane offsets along the bar's unit plane normal.
    joints : list of Joint
    """

    D: float
    pitch: float
    bar_z: np.ndarray
    joints: list


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def node_track_of_units(linkage):
    """(U,) track index of each unit's graph-node track."""
    tr = linkage.unit_tracks
    is_node = linkage.track_node[tr] >= 0
    if not np.all(is_node.sum(axis=1) == 1):
        bad = int(np.flatnonzero(is_node.sum(axis=1) != 1)[0])
        raise LinkcadError("a scissor unit must join one node track and one mid track",
                           source="linkage.json", item=f"scissor_units[{bad}]")
    return np.where(is_node[:, 0], tr[:, 0], tr[:, 1])


def unit_directions(linkage):
    """Per unit, the direction m from its node track to its hinge across the track and
    the counter-clockwise tangent ``tau = n x m`` (both (U, 3) unit)."""
    k = node_track_of_units(linkage)
    n = linkage.n[k]
    d = linkage.v[linkage.unit_hinge] - linkage.p[k]
    m = _unit(d - np.sum(d * n, axis=1, keepdims=True) * n)
    return m, np.cross(n, m)


def _sides(linkage, chirality):
    """Per unit: +-1, the side of its plane (along its normal) its bars are offset to."""
    k = node_track_of_units(linkage)
    _, tau = unit_directions(linkage)
    return np.sign(np.sum(tau * linkage.plane_normal, axis=1)) * chirality[k]


def _agree(linkage, s):
    U = linkage.n_units
    ref = linkage.plane_normal[np.arange(U) & ~1]  # the edge's first unit
    side = s * np.sign(np.sum(linkage.plane_normal * ref, axis=1))
    return side[0::2] == side[1::2]


def node_chirality(linkage):
    """(T,) +-1 per track: which way the node's bars turn off their planes.

    Chosen so that as many edges as possible have both units' bars on one
    side of their plane (short mid-track stacks): a max-cut by greedy flips,
    deterministic.
    """
    chi = np.ones(linkage.n_tracks)
    k = node_track_of_units(linkage)
    for _ in range(4 * linkage.n_tracks):
        base = np.count_nonzero(_agree(linkage, _sides(linkage, chi)))
        best, arg = base, None
        for t in np.unique(k):
            chi[t] *= -1
            score = np.count_nonzero(_agree(linkage, _sides(linkage, chi)))
            chi[t] *= -1
            if score > best:
                best, arg = score, t
        if arg is None:
            break
        chi[arg] *= -1
    return chi


def bar_layers(linkage, D, pitch, chirality=None):
    """Bar mid-plane offsets along their unit's plane normal, (B,) float, mm.

    ``D`` is the layer offset per node track, (T,) float (or one float for all).
    """
    k = node_track_of_units(linkage)
    chi = np.ones(linkage.n_tracks) if chirality is None else chirality
    s = _sides(linkage, chi)
    same = _agree(linkage, s)
    D = np.broadcast_to(np.asarray(D, float), (linkage.n_tracks,))
    Du = D[k].copy()
    a, b = Du[0::2], Du[1::2]
    # same side of the plane: the second unit's two layers must clear the first's
    clash = same & (np.abs(b - a) < 2 * pitch - 1e-9)
    Du[1::2] = np.where(clash, a + 2 * pitch, b)
    z = np.zeros(linkage.n_bars)
    for bar in range(linkage.n_bars):
        u = linkage.bar_unit[bar]
        ends = linkage.bar_ends[bar]
        at = ends[0, 1] if ends[0, 0] == k[u] else ends[1, 1]
        z[bar] = s[u] * (Du[u] + (pitch if at > 0 else 0.0))
    return z


def _endpoint_bars(linkage):
    at = {}
    for b in range(linkage.n_bars):
        for t, s in linkage.bar_ends[b]:
            at.setdefault((int(t), int(s)), []).append(b)
    return at


def _coplanar(normals, tol=1e-6):
    return np.all(np.linalg.norm(np.cross(normals[0], normals), axis=1) < tol)


def classify_joints(linkage, bar_z):
    """The kit's joints (hubs, stacks, free ends) from bar layers."""
    N = linkage.plane_normal[linkage.bar_unit]
    joints = []

    def stack(at, bars):
        axis = N[bars[0]]
        z = [float(bar_z[b] * np.sign(N[b] @ axis)) for b in bars]
        return Joint("stack", at, list(bars), axis=axis.copy(), z=z)

    for (t, s), bars in sorted(_endpoint_bars(linkage).items()):
        at = ("endpoint", t, s)
        if len(bars) == 1:
            joints.append(Joint("free", at, bars))
        elif linkage.track_node[t] >= 0 and not _coplanar(N[bars]):
            # a pin points from the joint towards its bar's layer
            pins = N[bars] * np.sign(bar_z[bars])[:, None]
            joints.append(Joint("hub", at, bars, z=[float(abs(bar_z[b])) for b in bars],
                                pins=pins))
        else:
            joints.append(stack(at, bars))
    for h in range(len(linkage.v)):
        joints.append(stack(("hinge", h), list(np.flatnonzero(linkage.bar_hinge == h))))
    return joints


# -- hub cross-section check ---------------------------------------------------
def _rect(b0, b1, c0, c1):
    return np.array([[b0, c0], [b1, c0], [b1, c1], [b0, c1]], float)


def _unit_elements(D, hw, pilot_depth):
    """Rectangles (b along m, c along the pin) of one unit at a hub: the bar plate,
    washer and screw head (bar side) and the boss (hub side)."""
    t, g = hw.bar_thickness, hw.axial_gap
    top = D + t / 2
    parts = {
        "plate": _rect(-hw.bar_width / 2, 1e4, D - t / 2, top),
        "washer": _rect(-hw.washer_od / 2, hw.washer_od / 2, top + g, top + g + hw.washer_thickness),
        "head": _rect(-hw.head_diameter / 2, hw.head_diameter / 2,
                      top + g + hw.washer_thickness + TOUCH,
                      top + g + hw.washer_thickness + TOUCH + hw.head_height),
        "boss": _rect(-hw.joint_radius, hw.joint_radius, 0.0, D - t / 2 - g),
    }
    return parts


def _place(rect, phi):
    m = np.array([np.cos(phi), np.sin(phi)])
    tau = np.array([-np.sin(phi), np.cos(phi)])
    return rect[:, :1] * m + rect[:, 1:] * tau


def _separated(P, Q):
    for poly in (P, Q):
        e = np.roll(poly, -1, axis=0) - poly
        nrm = np.column_stack([-e[:, 1], e[:, 0]])
        a, b = P @ nrm.T, Q @ nrm.T
        if np.any((a.max(0) < b.min(0)) | (b.max(0) < a.min(0))):
            return True
    return False


def _poly_distance(P, Q):
    """Distance between convex polygons (k, 2); 0 when they overlap."""
    if not _separated(P, Q):
        return 0.0
    best = np.inf
    for A, B in ((P, Q), (Q, P)):
        s0, s1 = B, np.roll(B, -1, axis=0)
        d = s1 - s0
        for pt in A:
            u = np.clip(np.sum((pt - s0) * d, 1) / np.sum(d * d, 1), 0, 1)
            best = min(best, float(np.min(np.linalg.norm(pt - s0 - u[:, None] * d, axis=1))))
    return best


def hub_clearance(phis, offsets, hw, pilot_depth=0.0):
    """Smallest clearance between different units' parts at one hub, mm.

    Parameters
    ----------
    phis : (d,) float, rad
        Azimuth of each unit's direction m around the track (side -1 view).
    offsets : (d,) float, mm
        Each unit's layer offset D_u.
    """
    elems = [{k: _place(r, phi) for k, r in _unit_elements(D, hw, pilot_depth).items()}
             for phi, D in zip(phis, offsets)]
    best = np.inf
    for i in range(len(elems)):
        for j in range(len(elems)):
            if i == j:
                continue
            for ki in ("plate", "washer", "head"):
                for kj in ("plate", "washer", "head", "boss"):
                    if kj != "boss" and j < i:
                        continue  # symmetric pair done already
                    best = min(best, _poly_distance(elems[i][ki], elems[j][kj]))
    return best


def hub_azimuths(linkage, chirality):
    """Hub endpoints: {(track, side): (bars, azimuths (d,) rad)}, azimuths of the bars'
    unit directions m around the track, counter-clockwise seen along the track."""
    m, _ = unit_directions(linkage)
    out = {}
    for (t, s), bars in sorted(_endpoint_bars(linkage).items()):
        units = linkage.bar_unit[bars]
        if linkage.track_node[t] < 0 or len(bars) < 2 or \
                _coplanar(linkage.plane_normal[units]):
            continue
        n = linkage.n[t]
        e1 = m[units[0]]
        e2 = np.cross(n, e1)
        # a clockwise node is the mirror image of a counter-clockwise one
        out[(t, s)] = (np.asarray(bars),
                       chirality[t] * np.arctan2(m[units] @ e2, m[units] @ e1))
    return out


def min_offset(hw, pitch):
    """Smallest D the pins and bosses need, mm."""
    boss = hw.pin_engagement + 0.5 + 2.0  # pilot hole depth plus 2 mm of core
    return max(boss + hw.bar_thickness / 2 + hw.axial_gap, pitch / 2 + 1e-9)


def stacking(linkage, hw, max_offset=80.0, chirality=None):
    """The kit's layers and joints (see the module docstring).

    Parameters
    ----------
    chirality : (T,) +-1 or None
        Per node track, counter-clockwise (+1, default) or clockwise offsets;
        see :func:`node_chirality`.

    Raises
    ------
    LinkcadError
        When no offset up to ``max_offset`` clears a hub: its units are too
        close in angle (the node and the angle are named).
    """
    pitch = hw.bar_thickness + hw.axial_gap
    chi = np.ones(linkage.n_tracks) if chirality is None else np.asarray(chirality, float)
    hubs = hub_azimuths(linkage, chi)
    need = hw.clearance

    def ok(D, h):
        bars, phis = hubs[h]
        z = np.abs(bar_layers(linkage, D, pitch, chi)[bars])
        return hub_clearance(phis, z, hw) >= need - 1e-9

    def too_close(h):
        bars, phis = hubs[h]
        ang = np.sort(np.mod(phis, 2 * np.pi))
        gaps = np.diff(np.r_[ang, ang[0] + 2 * np.pi])
        t = h[0]
        return LinkcadError(
            f"the units at this node are {np.degrees(gaps.min()):.1f} deg apart around "
            f"its track; no hub layer offset up to {max_offset} mm clears them",
            source="linkage.json", item=f"node {int(linkage.track_node[t])} (track {t})",
            fix="move the node's neighbours apart in graph.json")

    # one offset per node, each the smallest its own hubs need (a few passes, since
    # an edge's second unit moves with its first)
    D = np.full(linkage.n_tracks, min_offset(hw, pitch))
    for _ in range(6):
        changed = False
        for h in hubs:
            t = h[0]
            if ok(D, h):
                continue
            # the feasible offsets are an interval, not a half-line (at small angles a
            # neighbour's screw head comes back into a plate): scan, then bisect
            trial = D.copy()
            grid = np.arange(D[t], max_offset + 1e-9, 0.5)
            first = None
            for g in grid:
                trial[t] = g
                if ok(trial, h):
                    first = g
                    break
            if first is None:
                raise too_close(h)
            lo, hi = max(D[t], first - 0.5), first
            for _ in range(20):
                trial[t] = 0.5 * (lo + hi)
                lo, hi = (lo, trial[t]) if ok(trial, h) else (trial[t], hi)
            D[t] = np.ceil(hi * 20) / 20  # 0.05 mm grid: reproducible, printable
            changed = True
        if not changed:
            break
    for h in hubs:  # non-monotone corner cases
        while not ok(D, h):
            D[h[0]] += 0.25
            if D[h[0]] > max_offset:
                raise too_close(h)
    z = bar_layers(linkage, D, pitch, chi)
    return Stacking(D=D, pitch=pitch, bar_z=z, joints=classify_joints(linkage, z))
