"""Joints and the layer stacking rule (paper Fig. 11), shared by the optimiser, the bend and the kit.

Every bar is a plate parallel to its scissor unit's plane, offset from the
plane by its *layer* ``z`` along the unit's plane normal. Moving a bar along
its rotation axis keeps the mechanism exact, so the offsets are free to
choose; they are chosen so that parts never share a layer where they could
meet. A bar has two layers: its *hub layer* at its graph-node end and its
*body layer* everywhere else, joined by a *crank* (:func:`linkcad.linkage.cranks.crank_run`): a
flat pad round the hub pin, a ramp, then the body. The hub layers keep the
hub's units apart where they all meet the track; the body layers keep the
bolt stacks at the hinges and mid tracks next to the unit plane, so that
they do not sweep into the neighbouring units as the linkage folds (with
the bars straight at their hub layers the sphere folded to 0.79, with
cranks to 0.41 of its volume).

- Hub rule. At a graph node the units' planes all contain the node's track.
  Looking down the track, every bar that ends on it is offset
  counter-clockwise (towards ``n x m``, ``m`` the unit's direction from the
  track to its hinge; clockwise at nodes of chirality -1, chosen by
  :func:`node_chirality`): the bar at the side -1 endpoint by ``D``, the bar at
  the side +1 endpoint by ``D + pitch`` (:func:`hub_layers`).
- Body rule. The two units of a graph edge are coplanar (the CCD skips their
  pairs) and meet at the edge's mid track: the first unit's bodies lie on
  ``pitch / 2`` and ``3 pitch / 2`` on its hub side, the second's on the
  other side of the plane, so the four bars of an edge lie on four distinct
  layers and each unit's two bars on adjacent ones, in the order of their hub
  layers (:func:`body_layers`).
- ``pitch = bar thickness + axial gap``. ``D`` (one per node) is the smallest
  offset for which, at the node's hubs, no bar, washer or screw head of one unit comes within
  the clearance of another unit's bar or of the hub's bosses (a 2D check in
  the plane across the track, exact for every alpha because hubs only
  translate and bars only turn in their planes; the check takes each bar as
  a plate on its hub layer all the way out, which contains its pad, and the
  thick-part CCD checks the ramps and bodies in 3D). Where no one ``D`` clears
  a node, its units are *staggered*: each gets its own offset
  ``D + stagger[u]`` (:mod:`linkcad.linkage.stagger`).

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
from linkcad.linkage.nodes import (coplanar, endpoint_bars, hub_azimuths, node_arms, node_sides,
                                   node_track_of_units, node_units, unit_directions)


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
        Bar body layers: mid-plane offsets along the bar's unit plane normal
        at its hinge and mid-track end.
    end_z : (B, 2) float, mm
        Each bar end's layer: its hub layer at a node track, else ``bar_z``.
    joints : list of Joint
    stagger : (U,) float, mm, or None
        Each unit's hub layers further out than its node's ``D``
        (:mod:`linkcad.linkage.stagger`; None: all 0).
    """

    D: float
    pitch: float
    bar_z: np.ndarray
    joints: list
    end_z: np.ndarray = None
    cranks: bool = True
    stagger: np.ndarray = None

    @property
    def z_rows(self):
        """(B, 3) float, mm: the layers of each bar's end 0, end 1 and hinge."""
        return np.column_stack([self.end_z, self.bar_z])


def unit_sides(linkage, chirality):
    """Per unit: +-1, the side of its plane (along its normal) its bars are offset to."""
    k = node_track_of_units(linkage)
    _, tau = unit_directions(linkage)
    return np.sign(np.sum(tau * linkage.plane_normal, axis=1)) * chirality[k]


def sides_agree(linkage, s):
    U = linkage.n_units
    ref = linkage.plane_normal[np.arange(U) & ~1]  # the edge's first unit
    side = s * np.sign(np.sum(linkage.plane_normal * ref, axis=1))
    return side[0::2] == side[1::2]


def node_chirality(linkage, straight=None):
    """(T,) +-1 per track: which way the node's bars turn off their planes.

    Chosen so that as many edges as possible have their two units' hub layers
    on opposite sides of their plane, where the body rule puts both bodies on
    their hub sides (short cranks), or, where both units are straight
    (``straight``, (U,) bool, from :func:`straight_units`), on one side (short
    mid-track stacks): a max-cut by greedy flips, deterministic.
    """
    chi = np.ones(linkage.n_tracks)
    k = node_track_of_units(linkage)
    agree = np.zeros(linkage.n_units // 2, bool) if straight is None else \
        np.asarray(straight)[0::2] & np.asarray(straight)[1::2]

    def score(chi):
        return np.count_nonzero(sides_agree(linkage, unit_sides(linkage, chi)) == agree)

    for _ in range(4 * linkage.n_tracks):
        base = score(chi)
        best, arg = base, None
        for t in np.unique(k):
            chi[t] *= -1
            score_t = score(chi)
            chi[t] *= -1
            if score_t > best:
                best, arg = score_t, t
        if arg is None:
            break
        chi[arg] *= -1
    return chi


def unit_offsets(linkage, D, stagger=None):
    """Each unit's layer offset at its node's side -1 hub, (U,) float, mm: its node's
    ``D`` (per track, (T,) float, or one float for all) plus its ``stagger`` ((U,) float
    or None)."""
    D = np.broadcast_to(np.asarray(D, float), (linkage.n_tracks,))
    Du = D[node_track_of_units(linkage)]
    return Du if stagger is None else Du + np.asarray(stagger, float)


def hub_layers(linkage, D, pitch, chirality=None, stagger=None):
    """Each bar's layer at its graph-node end (the hub rule), (B,) float, mm.

    ``D`` is the layer offset per node track, (T,) float (or one float for all);
    ``stagger`` (U,) float or None adds to it per unit (:func:`unit_offsets`).
    """
    chi = np.ones(linkage.n_tracks) if chirality is None else chirality
    s = unit_sides(linkage, chi)
    u = linkage.bar_unit
    return s[u] * (unit_offsets(linkage, D, stagger)[u]
                   + np.where(node_sides(linkage) > 0, pitch, 0.0))


def body_layers(linkage, pitch, chirality=None):
    """Each bar's body layer (the body rule), (B,) float, mm: the first unit of an edge
    on its hub side, the second on the other side of their common plane. A unit's two
    bars keep their order along its normal from hub layers to bodies (the one further
    out at the hub is further out at the body), or their cranks would cross."""
    chi = np.ones(linkage.n_tracks) if chirality is None else chirality
    s = unit_sides(linkage, chi)
    U = linkage.n_units
    ref = linkage.plane_normal[np.arange(U) & ~1]  # the edge's first unit
    flip = np.sign(np.sum(linkage.plane_normal * ref, axis=1))  # its normal vs the first's
    side = np.repeat(s[0::2] * flip[0::2], 2) * np.tile([1.0, -1.0], U // 2) * flip
    u = linkage.bar_unit
    outer = (node_sides(linkage) > 0) == (side[u] == s[u])
    return side[u] * (0.5 * pitch + np.where(outer, pitch, 0.0))


def bar_layers(linkage, D, pitch, chirality=None, stagger=None, compiled=True):
    """Each bar's hub and body layer, (B,) float, mm, each unit's side (:func:`unit_sides`)
    and whether each edge's units lie on one side (:func:`sides_agree`): (hub, body,
    sides, agree). ``compiled``: by :func:`linkcad.linkage.layer_kernels.bar_layers`
    (else numpy, :func:`hub_layers` and :func:`body_layers`, its twin)."""
    chi = np.ones(linkage.n_tracks) if chirality is None else np.asarray(chirality, float)
    if not compiled:
        s = unit_sides(linkage, chi)
        return (hub_layers(linkage, D, pitch, chi, stagger), body_layers(linkage, pitch, chi),
                s, sides_agree(linkage, s))
    from linkcad.linkage.layer_kernels import bar_layers as kernel

    _, tau = unit_directions(linkage)
    return kernel(tau, np.ascontiguousarray(linkage.plane_normal, float), chi,
                  node_track_of_units(linkage), unit_offsets(linkage, D, stagger),
                  np.ascontiguousarray(node_sides(linkage), np.int64), linkage.bar_unit,
                  float(pitch))


def cranks_of(linkage):
    """Whether a linkage's units may be cranked (``extra["cranks"]``, default True): design
    turns them off where straight bars fold further (:func:`linkcad.api.design_on`)."""
    return bool(linkage.extra.get("cranks", True))


def layer_rows(linkage, D, pitch, chirality=None, hw=None, cranked=True, cranks=True,
               clashes=True, memo=None, stagger=None):
    """(B, 3) float, mm: the layers of each bar's end 0, end 1 and hinge.

    With ``hw`` a unit whose two node arms are long enough for their cranks
    (:func:`linkcad.linkage.cranks.crank_fits`), and not bent off their plane by
    more than the bend's default limit (half the axial gap; a cranked bar is cut
    from a plate), has its node ends on their hub
    layers and the rest on their body layers; any other unit's bars stay
    straight on their hub layers, and where both units of an edge do, the
    second keeps ``2 pitch`` from the first if they are on one side (so that
    the edge's four bars have four layers). ``cranked=False`` gives every row
    its bar's hinge layer (the bend's straight bars). Without ``hw`` every bar
    lies on its body layer. ``stagger``: per-unit offsets added to ``D``
    (:func:`unit_offsets`).
    """
    if hw is None:
        return np.repeat(body_layers(linkage, pitch, chirality)[:, None], 3, axis=1)
    from linkcad.linkage.cranks import bent_off_plane, crank_clashes, crank_runs, pins_along

    chi = np.ones(linkage.n_tracks) if chirality is None else chirality
    hub, body, _, agree = bar_layers(linkage, D, pitch, chi, stagger)
    side, arm = node_sides(linkage), node_arms(linkage)
    a1, a2, fits = crank_runs(hub, body, side, arm, hw, pins_along(linkage, hub))
    fits &= ~bent_off_plane(linkage, hw.axial_gap / 2 + 1e-6)
    ub = linkage.unit_bars
    straight = ~(fits[ub[:, 0]] & fits[ub[:, 1]]) | (not cranks)
    if clashes:
        straight |= crank_clashes(linkage, chi, hub, body, side, arm, straight, hw, memo,
                                  runs=(a1, a2))
    if np.any(straight):
        both = straight[0::2] & straight[1::2] & agree
        Du = unit_offsets(linkage, D, stagger)
        a, b = Du[0::2], Du[1::2]
        bump = both & (np.abs(b - a) < 2 * pitch - 1e-9)  # the second unit: 2 pitch out
        u = linkage.bar_unit
        second = (u % 2 == 1) & bump[u // 2]
        hub = np.where(second, hub + np.sign(hub) * (a[u // 2] + 2 * pitch - Du[u]), hub)
        body = np.where(straight[u], hub, body)
    z = np.repeat(body[:, None], 3, axis=1)
    if cranked:
        at_node = linkage.track_node[linkage.bar_ends[:, :, 0]] >= 0
        z[:, :2] = np.where(at_node, hub[:, None], body[:, None])
    return z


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


def recorded_stagger(linkage):
    """The per-unit offsets a linkage was optimised on (``extra["layers"]["stagger"]``,
    :attr:`Stacking.stagger`): (U,) float, mm, or None."""
    rec = linkage.extra.get("layers") or {}
    if rec.get("stagger") is None:
        return None
    try:
        E = np.asarray(rec["stagger"], float)
    except (TypeError, ValueError):
        E = None
    if E is None or E.shape != (linkage.n_units,) or not np.all(np.isfinite(E)) \
            or np.any(E < 0):
        raise LinkcadError(f"'layers' 'stagger' must hold one offset (mm, >= 0) per scissor "
                           f"unit ({linkage.n_units})", source="linkage.json", item="layers",
                           fix="delete 'layers' (the kit then stacks afresh)")
    return E


def classify_joints(linkage, z_rows):
    """The kit's joints (hubs, stacks, free ends) from the bars' layers, (B, 3) as
    :attr:`Stacking.z_rows` (or (B,): one layer per bar)."""
    N = linkage.plane_normal[linkage.bar_unit]
    z_rows = np.asarray(z_rows, float)
    if z_rows.ndim == 1:
        z_rows = np.repeat(z_rows[:, None], 3, axis=1)
    joints = []

    def layer(b, t, s):
        k = 0 if (linkage.bar_ends[b, 0, 0], linkage.bar_ends[b, 0, 1]) == (t, s) else 1
        return float(z_rows[b, k])

    def stack(at, bars, zs):
        axis = N[bars[0]]
        z = [float(zb * np.sign(N[b] @ axis)) for b, zb in zip(bars, zs)]
        return Joint("stack", at, list(bars), axis=axis.copy(), z=z)

    for (t, s), bars in sorted(endpoint_bars(linkage).items()):
        at = ("endpoint", t, s)
        zs = np.array([layer(b, t, s) for b in bars])
        if len(bars) == 1:
            joints.append(Joint("free", at, bars))
        elif linkage.track_node[t] >= 0 and not coplanar(N[bars]):
            # a pin points from the joint towards its bar's layer
            pins = N[bars] * np.sign(zs)[:, None]
            joints.append(Joint("hub", at, bars, z=[float(abs(x)) for x in zs], pins=pins))
        else:
            joints.append(stack(at, bars, zs))
    for h in range(len(linkage.v)):
        bars = list(np.flatnonzero(linkage.bar_hinge == h))
        joints.append(stack(("hinge", h), bars, z_rows[bars, 2]))
    return joints


def straight_units(linkage, stacking):
    """(U,) bool: the units of a stacking whose bars are not cranked (straight on their
    hub layers)."""
    z = stacking.z_rows
    flat = np.all(np.abs(z - z[:, 2:]) < 1e-9, axis=1)
    return flat[linkage.unit_bars[:, 0]] & flat[linkage.unit_bars[:, 1]]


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
    # (chirality, start offsets, stagger); max-cut (None) is computed only when reached
    choices = ([rec + (recorded_stagger(linkage),)] if rec is not None else []) + \
        [(np.ones(linkage.n_tracks), None, None), (None, None, None)]
    err = None
    for chi, start, stagger in choices:
        if chi is None:
            chi = node_chirality(linkage)
        try:
            return stacking(linkage, hw, chirality=chi, start=start, stagger=stagger), chi
        except LinkcadError as e:
            err = e
    raise err


def stacking(linkage, hw, max_offset=80.0, chirality=None, start=None, cranks=None,
             stagger=None):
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
    stagger : (U,) float, mm, or None
        Per-unit offsets on top of ``D`` to start from (:attr:`Stacking.stagger`).
        A node that no one offset clears is staggered
        (:func:`linkcad.linkage.stagger.staggered_offsets`).
    cranks : bool or None
        Whether units may be cranked (:func:`layer_rows`); None: :func:`cranks_of`.

    Raises
    ------
    LinkcadError
        When no offsets up to ``max_offset`` clear a hub, one for all its units or
        staggered: its units are too close in angle (the node and the angle are
        named).
    """
    from linkcad.linkage.stagger import staggered_offsets

    pitch = hw.bar_thickness + hw.axial_gap
    chi = np.ones(linkage.n_tracks) if chirality is None else np.asarray(chirality, float)
    hubs = hub_azimuths(linkage, chi)
    cranks = cranks_of(linkage) if cranks is None else bool(cranks)
    need = hw.clearance

    E = np.zeros(linkage.n_units) if stagger is None else np.array(stagger, float)

    def ok(D, h, clashes=False):
        bars, phis = hubs[h]
        z = layer_rows(linkage, D, pitch, chi, hw, cranks=cranks, clashes=clashes, stagger=E)
        ends = linkage.bar_ends[bars]
        k = np.where((ends[:, 0, 0] == h[0]) & (ends[:, 0, 1] == h[1]), 0, 1)
        return hub_clearance(phis, np.abs(z[bars, k]), hw) >= need - 1e-9

    def too_close(h):
        bars, phis = hubs[h]
        ang = np.sort(np.mod(phis, 2 * np.pi))
        gaps = np.diff(np.r_[ang, ang[0] + 2 * np.pi])
        t = h[0]
        return LinkcadError(
            f"the units at this node are {np.degrees(gaps.min()):.1f} deg apart around "
            f"its track; no hub layer offsets up to {max_offset} mm clear them, one for all "
            "or staggered",
            source="linkage.json", item=f"node {int(linkage.track_node[t])} (track {t})",
            fix="move the node's neighbours apart in graph.json")

    # one offset per node, each the smallest its own hubs need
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

            d = smallest_offset(clears, D[t], max_offset)
            if not np.isfinite(d):  # one offset for all cannot clear them: stagger them
                units = linkage.bar_unit[hubs[h][0]]
                S = staggered_offsets(hubs[h][1], hw, D[t], max_offset, ids=units)
                if S is None:
                    raise too_close(h)
                E[units] = S - S.min()
                d = S.min()
            D[t] = d
            changed = True
        if not changed:
            break
    for h in hubs:  # non-monotone corner cases, and the final layers (clashes checked)
        while not ok(D, h, clashes=True):
            D[h[0]] += 0.25
            if D[h[0]] > max_offset:
                raise too_close(h)
    z = layer_rows(linkage, D, pitch, chi, hw, cranks=cranks, stagger=E)
    return Stacking(D=D, pitch=pitch, bar_z=z[:, 2].copy(), joints=classify_joints(linkage, z),
                    end_z=z[:, :2].copy(), cranks=cranks, stagger=E if np.any(E) else None)
