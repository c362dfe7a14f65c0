"""The thick parts on their layers (paper Fig. 11), as the thick-part CCD sees them.

Joints (spheres at each bar end and hinge, offset by the bar's layer along its
unit's plane normal), the bars' arms between them, and each joint's hardware
along its axis (a bolt stack, or a hub's boss and screw), each with a
radius. :class:`JointModel` holds the sizes and the layer rule; with the
kit's sizes (:func:`linkcad.linkage.hubs.capsule_sizes`) these are the kit's
own conservative capsules, so the first contact
(:func:`linkcad.collision.joint_ccd.earliest_joint_contact`) is where the
kit's claimed range ends, and :func:`parts_ratio` the box its parts fill.
Every point moves as ``c + O + alpha A + sqrt(1 - alpha^2) B``.
"""

from dataclasses import dataclass, field

import numpy as np

from linkcad.collision.hardware_axes import axes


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
        Else: :func:`linkcad.linkage.hubs.hub_offset_table` (1 deg steps), so that
        each node's offset follows its hubs' gaps as the optimiser reshapes
        the linkage (the stacking itself takes seconds).
    units : (N, valence) int or None
        :func:`linkcad.linkage.nodes.node_units`, with ``table``.
    bar_radius : float, mm
        Half the bar thickness: a joint closer than ``radius + bar_radius``
        to another bar's centreline meets it (0: joints against joints only).
    bar_pairs : bool
        Whether two bars closer than ``2 bar_radius`` meet too.
    stagger : (U,) float, mm, or None
        Per-unit offsets on top of the node's (:attr:`linkcad.linkage.layers.Stacking.stagger`).
    held : (T,) float, mm, or None
        With ``table``: the offsets of the nodes the kit staggers
        (:meth:`staggered`), held with their ``stagger`` as at the start (nan:
        follow the table); a sample that brings a held node's units within the
        clearance (:func:`linkcad.linkage.stagger.pair_clearances`) cannot be
        stacked.
    stack : (2,) float, mm, or None
        With it every joint is also its hardware along its axis: a capsule of
        the joint radius per unit at the joint, from ``stack[0]`` below its
        lowest bar to ``stack[0]`` above its highest (a bolt stack: nut, washer,
        head), or for a hub from the unit plane (its boss) to ``stack[1]``
        past its bar (the screw). These are what the kit builds between the
        layers; without them a bar may pass through a stack the spheres at its
        layers miss.

    :meth:`of` and :meth:`following` give the kit's capsules
    (:func:`linkcad.linkage.hubs.capsule_sizes`): what they find first is where
    the kit's claimed range ends. ``kit=False`` gives the bend's particles
    (:mod:`linkcad.deform.model`) instead.
    """

    radius: float
    chirality: np.ndarray = None
    pitch: float = 0.0
    D: np.ndarray = None
    table: np.ndarray = None
    units: np.ndarray = None
    bar_radius: float = 0.0
    bar_pairs: bool = True
    stagger: np.ndarray = None
    held: np.ndarray = None
    held_pairs: tuple = None  # (nodes (H,), row, unit column i, unit column j)
    stack: tuple = None
    hardware: object = None
    kit: bool = True
    cranks: bool = True
    memo: dict = field(default_factory=dict, repr=False, compare=False)  # crank clashes

    @classmethod
    def of(cls, linkage, hardware, kit=True):
        """The kit's layers for ``linkage`` (:func:`linkcad.linkage.layers.first_stacking`;
        on the unit planes if it cannot stack them); ``kit``: the kit's capsules
        (else the bend's particles)."""
        from linkcad.errors import LinkcadError
        from linkcad.linkage.layers import first_stacking

        try:
            st, chi = first_stacking(linkage, hardware)
        except LinkcadError:
            r, rb, e = sizes(hardware, kit)
            return cls(r, bar_radius=rb, stack=e)
        return cls.on(st, chi, hardware, kit)

    @classmethod
    def on(cls, stacking, chirality, hardware, kit=True):
        """The model on given layers (a :class:`~linkcad.linkage.layers.Stacking` and its
        node chirality); ``kit``: the kit's capsules (else the bend's particles)."""
        r, rb, e = sizes(hardware, kit)
        return cls(r, np.asarray(chirality, float), float(stacking.pitch),
                   D=np.asarray(stacking.D, float), bar_radius=rb, stack=e,
                   hardware=hardware, kit=kit, cranks=stacking.cranks,
                   stagger=stacking.stagger)

    @classmethod
    def following(cls, linkage, hardware, kit=True):
        """Layers whose offsets follow the hub gaps (for an optimiser), counter-clockwise
        or as recorded; a node that no one offset clears is held as the kit
        staggers it (:attr:`held`); on the unit planes if the start's hubs cannot
        be stacked."""
        from linkcad.linkage.hubs import hub_offset_table
        from linkcad.linkage.layers import cranks_of, recorded_layers
        from linkcad.linkage.nodes import node_units

        rec = recorded_layers(linkage)
        chi = np.ones(linkage.n_tracks) if rec is None else rec[0]
        r, rb, e = sizes(hardware, kit)
        m = cls(r, chi, hardware.bar_thickness + hardware.axial_gap,
                table=hub_offset_table(hardware), units=node_units(linkage), bar_radius=rb,
                stack=e, hardware=hardware, kit=kit, cranks=cranks_of(linkage))
        need = m.table_offsets(linkage)
        held = m.staggered(linkage, need)
        if held is None:
            return cls(m.radius, bar_radius=m.bar_radius, stack=m.stack)
        if held[0] is not None:
            m.held, m.stagger = held
            nodes = np.unique(linkage.track_node[np.flatnonzero(np.isfinite(m.held))])
            pairs = [(r, a, b) for r, row in enumerate(m.units[nodes])
                     for a in range(len(row)) for b in range(a + 1, len(row))
                     if row[a] >= 0 and row[b] >= 0]
            m.held_pairs = (nodes,) + tuple(np.array(x, np.int64) for x in zip(*pairs))
        return m if m.offsets(linkage) is not None else \
            cls(m.radius, bar_radius=m.bar_radius, stack=m.stack)

    def staggered(self, linkage, need):
        """(held, stagger) for :attr:`held` and :attr:`stagger`: the nodes that no one
        offset clears (``need`` (T,) inf), staggered as the kit staggers them
        (:func:`linkcad.linkage.layers.stacking`) ((None, None): none); None when a
        node clears on neither."""
        from linkcad.linkage.hubs import min_offset
        from linkcad.linkage.nodes import unit_azimuths
        from linkcad.linkage.stagger import staggered_offsets

        lo = min_offset(self.hardware, self.pitch)
        node = linkage.track_node
        tracks = np.flatnonzero((node >= 0) & ~np.isfinite(need))
        if not len(tracks):
            return None, None
        rows = self.units[node[tracks]]
        az = unit_azimuths(linkage, rows, self.chirality)
        held, E = np.full(linkage.n_tracks, np.nan), np.zeros(linkage.n_units)
        for t, u, phi in zip(tracks, rows, az):
            u, phi = u[u >= 0], phi[u >= 0]
            S = staggered_offsets(phi, self.hardware, lo, ids=u)
            if S is None:
                return None
            held[t], E[u] = S.min(), S - S.min()
        return held, E

    def table_offsets(self, linkage):
        """The offset table's offset per track, (T,) float, mm (inf at a node that one
        offset cannot clear; mid tracks: unused)."""
        from linkcad.linkage.nodes import hub_gaps

        g = np.degrees(hub_gaps(linkage, self.units))
        need = self.table[np.clip(np.floor(g), 0, len(self.table) - 1).astype(int)].max(axis=1)
        node = linkage.track_node
        D = np.full(linkage.n_tracks, self.table[-1])
        D[node >= 0] = need[node[node >= 0]]
        return D

    def offsets(self, linkage):
        """Layer offset per track, (T,) float, mm; None when a hub cannot be stacked."""
        if self.table is None:
            return self.D
        D = self.table_offsets(linkage)
        if self.held is not None:
            hold = np.isfinite(self.held)
            D[hold] = self.held[hold]
            if not self.held_clear(linkage):
                return None
        return D if np.all(np.isfinite(D)) else None

    def held_clear(self, linkage):
        """Whether every held node's units clear on their held offsets."""
        from linkcad.linkage.nodes import node_track_of_units, unit_azimuths
        from linkcad.linkage.stagger import pair_clearances

        nodes, r, a, b = self.held_pairs
        units = self.units[nodes]
        az = unit_azimuths(linkage, units, self.chirality)
        ui, uj = units[r, a], units[r, b]
        k = node_track_of_units(linkage)
        gap = pair_clearances(az[r, a], self.held[k[ui]] + self.stagger[ui], az[r, b],
                              self.held[k[uj]] + self.stagger[uj], self.hardware)
        return bool(gap.min() >= self.hardware.clearance - 1e-9)

    def bar_z(self, linkage):
        """Each bar's body layer along its unit's plane normal, (B,) float, mm (None: a
        hub cannot be stacked)."""
        z = self.layer_rows(linkage)
        return None if z is None else z[:, 2].copy()

    def layer_rows(self, linkage):
        """The layers of each bar's end 0, end 1 and hinge, (B, 3) float, mm (None: a hub
        cannot be stacked); see :attr:`hardware`."""
        from linkcad.linkage.layers import layer_rows

        if self.chirality is None:
            return np.zeros((linkage.n_bars, 3))
        D = self.offsets(linkage)
        if D is None:
            return None
        return layer_rows(linkage, D, self.pitch, self.chirality, self.hardware,
                          cranked=self.kit, cranks=self.cranks, memo=self.memo,
                          stagger=self.stagger)

    def record(self, linkage):
        """``linkage.extra["layers"]`` (:func:`linkcad.linkage.layers.recorded_layers`), or None."""
        D = None if self.chirality is None else self.offsets(linkage)
        if D is None:
            return None
        out = {"chirality": self.chirality.tolist(), "D": np.asarray(D).tolist()}
        if self.stagger is not None and np.any(self.stagger):
            out["stagger"] = np.asarray(self.stagger, float).tolist()
        return out


def particles(linkage, bar_z):
    """Fixed particles relative to the centre: per bar end 0, end 1, hinge.

    ``bar_z``: (B,) one layer per bar, or (B, 3) the layers of its end 0, end 1 and
    hinge (:meth:`JointModel.layer_rows`).

    Returns
    -------
    O, A, B : (3B, 3) float, mm
        Particle ``3 b + k`` is at ``c + O + alpha A + sqrt(1 - alpha^2) B``.
    edge : (3B,) int
        Graph edge of its bar.
    joint : (3B,) int
        ``2 track + (side > 0)`` for endpoints, ``-1 - h`` for hinge h.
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
    z = np.asarray(bar_z, float)
    z = np.repeat(z[:, None], 3, axis=1) if z.ndim == 1 else z
    O = z[:, :, None] * linkage.plane_normal[linkage.bar_unit][:, None, :]
    edge = np.repeat(linkage.bar_unit // 2, 3)
    joint = np.empty((B_, 3), np.int64)
    joint[:, :2] = 2 * t + (ends[:, :, 1] > 0)
    joint[:, 2] = -1 - linkage.bar_hinge  # a unit's two bars share their hinge
    return O.reshape(-1, 3), A.reshape(-1, 3), Bv.reshape(-1, 3), edge, joint.ravel()


def positions(linkage, bar_z, alpha):
    """World positions of the fixed particles at alpha, (3B, 3) float, mm."""
    O, A, B, _, _ = particles(linkage, bar_z)
    s = np.sqrt(max(0.0, 1.0 - alpha * alpha))
    return linkage.center + O + alpha * A + s * B


def sizes(hardware, kit=True):
    """(joint radius, bar radius, stack reaches or None), mm: the kit's capsules
    (:func:`linkcad.linkage.hubs.capsule_sizes`) or the bend's particles."""
    if not kit:
        return float(hardware.joint_radius), hardware.bar_thickness / 2, None
    from linkcad.linkage.hubs import capsule_sizes

    s = capsule_sizes(hardware)
    return s["joint"], s["bar"], (max(s["below"], s["above"]), s["hub"])


def rows(linkage, model, z=None, compiled=True):
    """Rows (joint particles, the cranks' corners, then the hardware axes' ends), their
    edge and joint ids, the segments (arms, then axes), their radii and bars, and the
    keys that name rows and boxes (particles, then segments) across layouts.

    ``z``: :meth:`JointModel.layer_rows` (computed when None). A bar's node arm
    whose end is off its body layer is three segments (pad, ramp, body,
    :func:`linkcad.linkage.cranks.crank_run`): the pad's corner row carries the
    hub's joint id (the hub's cross-section check covers the pad), the ramp's
    and body's corners a joint id of their own, so that the CCD checks the
    ramp and body against the hub's other units.

    The last item, ``(row_keys, box_keys)`` (int64), names each row and box by what
    it is (a bar end's particle, a crank's corner, an axis end; a straight arm, a
    pad, ramp or body, an axis), not by its index: a sample that cranks another
    bar shifts the indices but keeps the keys of the parts it did not change
    (:meth:`linkcad.collision.joint_ccd.ContactSearch.moved`).

    ``compiled``: the particles, cranks and arms by
    :func:`linkcad.collision.rows_kernels.particle_rows` (else numpy, its twin).
    """
    z = model.layer_rows(linkage) if z is None else np.asarray(z, float)
    if z is None:
        raise ValueError("a hub cannot be stacked: check JointModel.layer_rows first")
    if z.ndim == 1:
        z = np.repeat(z[:, None], 3, axis=1)
    if compiled:
        O, A, B, edge, joint, seg, seg_bar, rk, bk = _compiled_rows(linkage, model, z)
        K, nb = 3 * linkage.n_bars, linkage.n_bars
        row_keys, box_keys = [rk], [bk]
    else:
        O, A, B, edge, joint, seg, seg_bar, row_keys, box_keys, K = _rows(linkage, model, z)
        nb = linkage.n_bars
    seg_r = np.full(len(seg), float(model.bar_radius))
    n_arms = len(seg)
    if model.stack is not None:
        o2, a2, b2, row = axes(linkage, z, *model.stack)
        S = len(row)
        ids = len(O) + np.arange(2 * S).reshape(S, 2)
        O, A, B = np.concatenate([O, o2]), np.concatenate([A, a2]), np.concatenate([B, b2])
        edge = np.concatenate([edge, np.repeat(edge[row], 2)])
        joint = np.concatenate([joint, np.repeat(joint[row], 2)])
        seg = np.vstack([seg, ids]).astype(np.int64)
        seg_r = np.concatenate([seg_r, np.full(S, float(model.radius))])
        seg_bar = np.concatenate([seg_bar, row // 3])
        row_keys.append(K + 6 * nb + np.arange(2 * S))
        box_keys.append(K + 8 * nb + np.arange(S))
    keys = (np.concatenate(row_keys).astype(np.int64), np.concatenate(box_keys).astype(np.int64))
    return (O, A, B, edge, joint, np.ascontiguousarray(seg, np.int64), seg_r, n_arms, K,
            seg_bar, keys)


def _compiled_rows(linkage, model, z):
    from linkcad.collision.rows_kernels import particle_rows
    from linkcad.linkage.cranks import cranks

    lk = linkage
    arms = model.bar_radius > 0
    cb, ck, a1, a2, arm = cranks(lk, z, model.hardware if model.kit else None) if arms else \
        (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0))
    return particle_rows(lk.p, lk.n, lk.L, lk.v, np.asarray(lk.center, float), lk.bar_ends,
                         lk.bar_hinge, lk.plane_normal, lk.bar_unit, np.ascontiguousarray(z),
                         np.asarray(cb, np.int64), np.asarray(ck, np.int64), a1, a2, arm,
                         int(lk.n_tracks), bool(arms))


def _rows(linkage, model, z):
    """The numpy form of :func:`_compiled_rows` (its twin)."""
    O, A, B, edge, joint = particles(linkage, z)
    K = len(edge)
    nb = linkage.n_bars
    row_keys, box_keys = [np.arange(K)], [np.arange(K)]
    if model.bar_radius > 0:
        cb, ck, (o1, a1, b1), (o2, a2, b2) = crank_rows(
            linkage, z, model.hardware if model.kit else None)
        crank = np.zeros((nb, 2), bool)
        crank[cb, ck] = True
        sb, sk = np.nonzero(~crank)
        n = len(cb)
        first = K + 3 * np.arange(n)  # pad's end, ramp's start, ramp's end
        seg = np.vstack([np.column_stack([3 * sb + sk, 3 * sb + 2]),
                         np.column_stack([3 * cb + ck, first]),
                         np.column_stack([first + 1, first + 2]),
                         np.column_stack([first + 2, 3 * cb + 2])])
        seg_bar = np.concatenate([sb, cb, cb, cb])
        end_id = 2 * cb + ck
        box_keys += [K + 2 * sb + sk] + [K + 2 * nb + 3 * end_id + m for m in range(3)]
        row_keys.append((K + 3 * end_id[:, None] + np.arange(3)).ravel())
        if n:
            O, A, B = (np.concatenate([X, _rows3(x, y)]) for X, x, y in
                       ((O, o1, o2), (A, a1, a2), (B, b1, b2)))
            own = 2 * linkage.n_tracks + 2 * (2 * cb + ck)  # ramp and body: not the hub's
            edge = np.concatenate([edge, np.repeat(edge[3 * cb], 3)])
            joint = np.concatenate([joint, np.column_stack([joint[3 * cb + ck], own, own]).ravel()])
    else:
        seg, seg_bar = np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    return O, A, B, edge, joint, seg, seg_bar, row_keys, box_keys, K


def _rows3(x, y):
    """(3n, 3): each crank's pad end twice (the pad's end is the ramp's start), then its
    ramp's end."""
    out = np.empty((3 * len(x), 3))
    out[0::3], out[1::3], out[2::3] = x, x, y
    return out


def crank_rows(linkage, z, hw):
    """The corners of the bars' cranks (:func:`linkcad.linkage.cranks.cranks`) as particle rows.

    Returns
    -------
    bars, ends : (n,) int
    pad, ramp : ((n, 3), (n, 3), (n, 3)) float
        O, A, B (:func:`particles`) of the pad's end (= the ramp's start) and of
        the ramp's end.
    """
    from linkcad.linkage.cranks import arm_rows, cranks

    z = np.asarray(z, float)
    cb, ck, a1, a2, arm = cranks(linkage, z, hw)
    Ae, Be, Ah = arm_rows(linkage, cb, ck)
    N = linkage.plane_normal[linkage.bar_unit[cb]]

    def at(d, zz):
        f = (d / arm)[:, None]
        return zz[:, None] * N, (1 - f) * Ae + f * Ah, (1 - f) * Be

    return cb, ck, at(a1, z[cb, ck]), at(a2, z[cb, 2])


def parts_box(linkage, model, alpha, bar_z=None, st=None):
    """Bounding box of the modelled parts at alpha (joints, bars, hardware axes with their
    radii), ((3,), (3,)) float, mm: the box the kit's parts fill, to within the capsules'
    margin. ``st``: the :func:`rows`, when the caller has them."""
    st = rows(linkage, model, bar_z) if st is None else st
    return parts_boxes(linkage, model, [alpha], st)[0]


def parts_boxes(linkage, model, alphas, st, compiled=True):
    """:func:`parts_box` at each of ``alphas`` from one :func:`rows`, [((3,), (3,))];
    ``compiled``: by :func:`linkcad.collision.part_kernels.parts_extent` (else numpy,
    its twin)."""
    O, A, B, seg, seg_r = st[0], st[1], st[2], st[5], st[6]
    rad = np.full(len(O), float(model.radius))
    if len(seg):
        np.maximum.at(rad, seg[:, 0], seg_r)
        np.maximum.at(rad, seg[:, 1], seg_r)
    if compiled:
        from linkcad.collision.part_kernels import parts_extent

        c = np.asarray(linkage.center, float)
        return [parts_extent(O, A, B, rad, c, float(alpha)) for alpha in alphas]
    out = []
    for alpha in alphas:
        s = np.sqrt(max(0.0, 1.0 - alpha * alpha))
        X = linkage.center + O + alpha * A + s * B
        out.append(((X - rad[:, None]).min(axis=0), (X + rad[:, None]).max(axis=0)))
    return out


def parts_ratio(linkage, model, alpha, bar_z=None, st=None):
    """V(parts at alpha) / V(parts at alpha_max) of :func:`parts_box`."""
    st = rows(linkage, model, bar_z) if st is None else st
    (lo, hi), (lo1, hi1) = parts_boxes(linkage, model, [alpha, float(linkage.alpha_range[1])],
                                       st)
    return float(np.prod(hi - lo) / np.prod(hi1 - lo1))
