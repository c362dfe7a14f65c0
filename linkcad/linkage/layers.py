"""Joints and the layer stacking rule (paper Fig. 11), shared by the optimiser, the bend and the kit.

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

from linkcad.errors import LinkcadError
from linkcad.linkage.hubs import TOUCH, hub_clearance, min_offset, smallest_offset  # noqa: F401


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
    u = linkage.bar_unit
    ends = linkage.bar_ends
    at = np.where(ends[:, 0, 0] == k[u], ends[:, 0, 1], ends[:, 1, 1])  # side at the node
    return s[u] * (Du[u] + np.where(at > 0, pitch, 0.0))


def recorded_layers(linkage):
    """The layers a linkage was optimised on (``extra["layers"]``): (chirality, D) or None."""
    rec = linkage.extra.get("layers")
    if not rec:
        return None
    try:
        chi, D = np.asarray(rec["chirality"], float), np.asarray(rec["D"], float)
    except (KeyError, TypeError, ValueError):
        chi = D = None
    T = linkage.n_tracks
    if chi is None or chi.shape != (T,) or D.shape != (T,) or not np.all(np.abs(chi) == 1) \
            or not np.all(np.isfinite(D)) or np.any(D < 0):
        raise LinkcadError(f"'layers' must hold 'chirality' (+-1) and 'D' (mm, >= 0), one per "
                           f"track ({T})", source="linkage.json", item="layers",
                           fix="delete 'layers' (the kit then stacks afresh)")
    return chi, D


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


def first_stacking(linkage, hw):
    """The first stacking that clears every hub: on the recorded layers
    (:func:`recorded_layers`), then counter-clockwise everywhere, then the
    max-cut chirality; (Stacking, chirality).

    Raises
    ------
    LinkcadError
        When none clears (the kit could not be built either).
    """
    rec = recorded_layers(linkage)
    # (chirality, start offsets); max-cut (None) is computed only when reached
    choices = ([rec] if rec is not None else []) + [(np.ones(linkage.n_tracks), None),
                                                     (None, None)]
    err = None
    for chi, start in choices:
        if chi is None:
            chi = node_chirality(linkage)
        try:
            return stacking(linkage, hw, chirality=chi, start=start), chi
        except LinkcadError as e:
            err = e
    raise err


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


def hub_gaps(linkage, units):
    """Azimuth gaps between cyclically adjacent units around each node's track,
    (N, valence) float, rad (inf where padded); ``units`` from :func:`node_units`."""
    m, _ = unit_directions(linkage)
    valid = units >= 0
    u = np.where(valid, units, 0)
    t = node_track_of_units(linkage)[u[:, 0]]
    e1 = m[u[:, 0]]
    e2 = np.cross(linkage.n[t], e1)
    az = np.arctan2(np.einsum("nvk,nk->nv", m[u], e2), np.einsum("nvk,nk->nv", m[u], e1))
    az = np.sort(np.where(valid, np.mod(az, 2 * np.pi), np.inf), axis=1)  # padding last
    with np.errstate(invalid="ignore"):
        gaps = np.diff(az, axis=1)  # inf or nan (inf - inf) where padding
    last = np.max(np.where(valid, az, -np.inf), axis=1)
    wrap = np.where(valid.sum(axis=1) > 1, az[:, 0] + 2 * np.pi - last, np.inf)
    return np.column_stack([np.where(np.isfinite(gaps), gaps, np.inf), wrap])


def stacking(linkage, hw, max_offset=80.0, chirality=None, start=None):
    """The kit's layers and joints (see the module docstring).

    Parameters
    ----------
    chirality : (T,) +-1 or None
        Per node track, counter-clockwise (+1, default) or clockwise offsets;
        see :func:`node_chirality`.
    start : (T,) float, mm, or None
        Offsets to keep where they clear (raised only where a hub needs it):
        the layers an optimiser scored (:func:`recorded_layers`). Default:
        the smallest offsets.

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
    if start is not None:
        D = np.maximum(D, np.asarray(start, float))
    for _ in range(6):
        changed = False
        for h in hubs:
            t = h[0]
            if ok(D, h):
                continue
            trial = D.copy()

            def clears(d, trial=trial, t=t, h=h):
                trial[t] = d
                return ok(trial, h)

            D[t] = smallest_offset(clears, D[t], max_offset)
            if not np.isfinite(D[t]):
                raise too_close(h)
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
