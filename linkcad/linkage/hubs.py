"""The 2D clearance of a hub and the table of offsets that clear it (paper Fig. 11).

At a graph node the hubs only translate and the bars only turn in their
unit planes, so whether the parts of two units at a hub clear each other is
a 2D question in the plane across the node's track, exact for every alpha:
each unit's plate, washer, screw head and boss is a rectangle at the unit's
azimuth. :func:`hub_offset_table` tabulates the smallest layer offset that
clears two units a given gap apart, which the optimiser reads per sample
instead of restacking (:mod:`linkcad.linkage.layers`).
"""

import functools

import numpy as np

#: Modelled gap between parts that touch when assembled (head/washer/nut); avoids
#: coplanar faces in the boolean checks.
TOUCH = 0.02

#: Sides of the polygons the clearance check meshes round hardware with
#: (:func:`linkcad.kit.meshes.hardware_check_mesh`); they circumscribe the circle.
CHECK_SEGMENTS = 24


def round_radius(diameter, sides=CHECK_SEGMENTS):
    """Radius that contains a round hardware part of this diameter as the clearance check
    meshes it (a circumscribed polygon of ``sides``), mm."""
    return 0.5 * diameter / np.cos(np.pi / sides)


# -- hub cross-section check ---------------------------------------------------
def capsule_sizes(hw):
    """The sizes of the kit's conservative capsules, mm, shared by the kit's claimed range
    (:mod:`linkcad.kit.envelope`) and the thick-part CCD that design and optimise score
    (:mod:`linkcad.collision.joint_ccd`), so that what they predict is what the kit claims.

    Returns
    -------
    dict
        ``bar``: a bar's capsule radius (half its section's diagonal); ``joint``: a
        joint's (washer, head, nut across corners, as the clearance check meshes them:
        :func:`round_radius`); both with half the clearance.
        ``below``, ``above``: how far a bolt stack reaches past its lowest and highest
        bar layer; ``hub``: how far a hub's screw reaches past its bar's layer.
    """
    c, t, g = hw.clearance, hw.bar_thickness, hw.axial_gap
    side = t / 2 + g + hw.washer_thickness + TOUCH
    return {"bar": float(np.hypot(hw.bar_width / 2, t / 2)) + c / 2,
            "joint": max(round_radius(hw.washer_od), round_radius(hw.head_diameter),
                         0.5 * hw.nut_width / np.cos(np.pi / 6), hw.joint_radius) + c / 2,
            "below": side + hw.nut_height + hw.bolt_diameter,
            "above": side + max(hw.head_height, hw.nut_height + hw.bolt_diameter),
            "hub": t / 2 + 2 * g + hw.washer_thickness + TOUCH + hw.head_height}


def hub_min_angle(hw, margin=4.0):
    """The narrowest gap between neighbouring units at a node that the hardware's
    flat-plate hubs clear with room, deg: the offset table's first clearable gap plus
    ``margin`` (what an automatic graph should keep at its nodes)."""
    table = hub_offset_table(hw)
    ok = np.flatnonzero(np.isfinite(table))
    return float(ok[0]) + margin if len(ok) else 90.0


ELEMENTS = ("plate", "washer", "head", "boss")


def unit_rects(D, hw):
    """Rectangles of one unit at a hub, per offset: the bar plate, washer and screw head
    (bar side) and the boss (hub side), in the unit's frame (b along its direction m,
    c along its pin), (n, 4, 4, 2) float, mm, in :data:`ELEMENTS` order.

    Parameters
    ----------
    D : (n,) float, mm
        The unit's layer offset.
    """
    D = np.atleast_1d(np.asarray(D, float))
    t, g = hw.bar_thickness, hw.axial_gap
    top = D + t / 2
    rw, rh = round_radius(hw.washer_od), round_radius(hw.head_diameter)
    w0 = top + g
    h0 = w0 + hw.washer_thickness + TOUCH
    one = np.ones_like(D)
    b = np.array([[-hw.bar_width / 2, 1e4], [-rw, rw], [-rh, rh],
                  [-hw.joint_radius, hw.joint_radius]])  # (4, 2) b0, b1
    c = np.stack([np.stack([D - t / 2, top], -1), np.stack([w0, w0 + hw.washer_thickness], -1),
                  np.stack([h0, h0 + hw.head_height], -1),
                  np.stack([0.0 * one, D - t / 2 - g], -1)], axis=1)  # (n, 4, 2) c0, c1
    bb = np.broadcast_to(b, c.shape)
    return np.stack([np.stack([bb[..., 0], c[..., 0]], -1), np.stack([bb[..., 1], c[..., 0]], -1),
                     np.stack([bb[..., 1], c[..., 1]], -1), np.stack([bb[..., 0], c[..., 1]], -1)],
                    axis=2)


def _unit_elements(D, hw, pilot_depth):
    """:func:`unit_rects` of one offset, by element name."""
    return dict(zip(ELEMENTS, unit_rects([D], hw)[0]))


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


def poly_distance(P, Q):
    """Distance between convex polygons (k, 2); 0 when they overlap (the loop reference
    that :func:`poly_distances` is held equal to)."""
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


def poly_distances(P, Q):
    """Distances between pairs of convex polygons, (n, k, 2) and (n, k, 2) -> (n,), mm;
    0 where a pair overlaps (separating axes, then vertex-to-edge distances both ways)."""
    P, Q = np.asarray(P, float), np.asarray(Q, float)
    sep = np.zeros(len(P), bool)
    for poly in (P, Q):
        e = np.roll(poly, -1, axis=1) - poly
        nrm = np.stack([-e[..., 1], e[..., 0]], axis=-1)  # (n, k, 2)
        a = np.einsum("nvc,nkc->nvk", P, nrm)
        b = np.einsum("nvc,nkc->nvk", Q, nrm)
        sep |= np.any((a.max(1) < b.min(1)) | (b.max(1) < a.min(1)), axis=1)
    best = np.full(len(P), np.inf)
    for A, B in ((P, Q), (Q, P)):
        s0 = B[:, None, :, :]  # (n, 1, k, 2): edges
        d = np.roll(B, -1, axis=1)[:, None] - s0
        w = A[:, :, None, :] - s0  # (n, v, k, 2)
        u = np.clip(np.sum(w * d, -1) / np.sum(d * d, -1), 0.0, 1.0)
        r = w - u[..., None] * d
        best = np.minimum(best, np.sqrt(np.sum(r * r, -1)).min(axis=(1, 2)))
    return np.where(sep, best, 0.0)


@functools.lru_cache(maxsize=16)
def _unit_pairs(d):
    """Index pairs (unit i, element ki, unit j, element kj) a hub's check needs: every
    element of unit i but its boss against every element of unit j != i (element order
    plate, washer, head, boss; a symmetric pair once)."""
    out = [(i, ki, j, kj) for i in range(d) for j in range(d) if i != j
           for ki in range(3) for kj in range(4) if kj == 3 or j > i]
    return np.array(out, np.int64).reshape(-1, 4)


def hub_clearance(phis, offsets, hw, pilot_depth=0.0):
    """Smallest clearance between different units' parts at one hub, mm.

    Parameters
    ----------
    phis : (d,) float, rad
        Azimuth of each unit's direction m around the track (side -1 view).
    offsets : (d,) float, mm
        Each unit's layer offset D_u.
    """
    elems = np.array([[_place(r, phi) for r in _unit_elements(D, hw, pilot_depth).values()]
                      for phi, D in zip(phis, offsets)])  # (d, 4, 4, 2)
    idx = _unit_pairs(len(elems))
    if not len(idx):
        return np.inf
    from linkcad.linkage.hub_kernels import poly_distances as compiled

    return float(compiled(np.ascontiguousarray(elems[idx[:, 0], idx[:, 1]], dtype=float),
                          np.ascontiguousarray(elems[idx[:, 2], idx[:, 3]], dtype=float)).min())


def hub_clearance_reference(phis, offsets, hw, pilot_depth=0.0):
    """:func:`hub_clearance` pair by pair with :func:`poly_distance` (the test oracle)."""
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
                    best = min(best, poly_distance(elems[i][ki], elems[j][kj]))
    return best


def crank_elements(c_hub, c_body, a1, a2, arm, hw, compiled=True):
    """The capsules of cranked bars at their hub in the plane across the track (at
    alpha = 1, where that plane holds the bar), as the thick-part CCD sizes them
    (:func:`capsule_sizes`): pad, ramp, body (to the hinge) and pin, (n, 4, 4, 2)
    polygons (b along the unit's direction, c along its pin; ``c_body`` negative when
    the body lies across the unit plane). A bar left straight (``a1 >= arm``) is all
    pad.

    Parameters
    ----------
    c_hub, c_body, a1, a2, arm : (n,) float, mm
    compiled : bool
        By :func:`linkcad.linkage.hub_kernels.crank_elements` (else numpy, its twin).
    """
    s = capsule_sizes(hw)
    rb, r = s["bar"], s["joint"]
    if compiled:
        from linkcad.linkage.hub_kernels import crank_elements as kernel

        n = len(np.atleast_1d(c_hub))
        f = [np.ascontiguousarray(np.broadcast_to(np.asarray(x, float), (n,)))
             for x in (c_hub, c_body, a1, a2, arm)]
        return kernel(*f, float(rb), float(r), float(s["hub"]))
    c_hub, c_body, a2, arm = (np.asarray(x, float) for x in (c_hub, c_body, a2, arm))
    a1 = np.minimum(np.asarray(a1, float), arm)
    straight = a1 >= arm - 1e-9

    def rect(b0, b1, c0, c1):
        return np.stack([np.stack([b0, c0], -1), np.stack([b1, c0], -1),
                         np.stack([b1, c1], -1), np.stack([b0, c1], -1)], axis=1)

    pad = rect(np.full_like(a1, -rb), a1, c_hub - rb, c_hub + rb)
    d = np.stack([a2 - a1, c_body - c_hub], -1)
    length = np.linalg.norm(d, axis=1, keepdims=True)
    nrm = np.stack([-d[:, 1], d[:, 0]], -1) / np.maximum(length, 1e-12) * rb
    p0, p1 = np.stack([a1, c_hub], -1), np.stack([a2, c_body], -1)
    ramp = np.stack([p0 - nrm, p1 - nrm, p1 + nrm, p0 + nrm], axis=1)
    body = rect(a2, np.maximum(arm, a2 + 1e-6), c_body - rb, c_body + rb)
    flat = (straight | (length[:, 0] < 1e-9))[:, None, None]
    ramp = np.where(flat, pad, ramp)
    body = np.where(straight[:, None, None], pad, body)
    pin = rect(np.full_like(a1, -r), np.full_like(a1, r), np.zeros_like(a1), c_hub + s["hub"])
    return np.stack([pad, ramp, body, pin], axis=1)


def crank_gaps_reference(phis, elements, i, j):
    """Smallest distance between bar i's ramp and body and bar j's capsules (pad, ramp,
    body, pin), per pair, in the plane across their node's track at alpha = 1 (<= 0:
    they meet; inf where their boxes are apart): numpy, the twin of the compiled
    :func:`crank_gaps`.

    Parameters
    ----------
    phis : (n,) float, rad
        Each bar's unit azimuth (chirality-mirrored, so that its pin is at +c).
    elements : (n, 4, 4, 2) float, mm
        :func:`crank_elements`.
    i, j : (P,) int
        The pairs: bars of two units at one node.
    """
    c, s = np.cos(phis), np.sin(phis)
    m = np.stack([c, s], -1)[:, None, None, :]
    tau = np.stack([-s, c], -1)[:, None, None, :]
    placed = elements[..., :1] * m + elements[..., 1:] * tau  # (n, 4, 4, 2)
    ki, kj = np.meshgrid([1, 2], np.arange(4), indexing="ij")
    ki, kj = ki.ravel(), kj.ravel()
    I, J = np.repeat(i, len(ki)), np.repeat(j, len(ki))
    KI, KJ = np.tile(ki, len(i)), np.tile(kj, len(i))
    lo, hi = placed.min(axis=2), placed.max(axis=2)  # (n, 4, 2) boxes
    near = np.all((lo[I, KI] <= hi[J, KJ]) & (lo[J, KJ] <= hi[I, KI]), axis=1)
    d = np.full(len(I), np.inf)
    if np.any(near):
        d[near] = poly_distances(np.ascontiguousarray(placed[I[near], KI[near]]),
                                 np.ascontiguousarray(placed[J[near], KJ[near]]))
    return d.reshape(len(i), len(ki)).min(axis=1) if len(i) else d


def crank_gaps(phis, elements, i, j):
    """:func:`crank_gaps_reference` compiled (:func:`linkcad.linkage.hub_kernels.crank_gaps`):
    an optimiser asks it of every sample."""
    from linkcad.linkage.hub_kernels import crank_gaps as compiled

    if not len(i):
        return np.full(0, np.inf)
    return compiled(np.ascontiguousarray(phis, float), np.ascontiguousarray(elements, float),
                    np.ascontiguousarray(i, np.int64), np.ascontiguousarray(j, np.int64))


def min_offset(hw, pitch):
    """Smallest D the pins and bosses need, mm."""
    boss = hw.pin_engagement + 0.5 + 2.0  # pilot hole depth plus 2 mm of core
    return max(boss + hw.bar_thickness / 2 + hw.axial_gap, pitch / 2 + 1e-9)


def smallest_offset(clears, lo, max_offset, steps=20):
    """Smallest offset >= lo (on a 0.05 mm grid) for which ``clears(D)``, or inf.

    The feasible offsets are an interval, not a half-line (at small angles a
    neighbour's screw head comes back into a plate): scan in 0.5 mm, then
    bisect ``steps`` times.
    """
    first = next((g for g in np.arange(lo, max_offset + 1e-9, 0.5) if clears(g)), None)
    if first is None:
        return np.inf
    if first == lo:
        return np.ceil(lo * 20) / 20
    a, b = max(lo, first - 0.5), first
    for _ in range(steps):
        m = 0.5 * (a + b)
        a, b = (a, m) if clears(m) else (m, b)
    return np.ceil(b * 20) / 20  # 0.05 mm grid: reproducible, printable


@functools.lru_cache(maxsize=8)
def _offset_table(hw, step_deg, max_offset):
    pitch = hw.bar_thickness + hw.axial_gap
    lo = min_offset(hw, pitch)
    gaps = np.radians(np.arange(0.0, 180.0 + 1e-9, step_deg))
    out = np.full(len(gaps), np.inf)
    prev = lo
    for k in range(len(gaps) - 1, -1, -1):  # from wide to narrow, until none clears
        g = gaps[k]
        # a narrower gap needs at least the wider one's offset: scan on from there
        prev = out[k] = smallest_offset(
            lambda d: min(hub_clearance([0.0, g], [d, d], hw),
                          hub_clearance([0.0, g], [d + pitch, d + pitch], hw)) >= hw.clearance - 1e-9,
            max(lo, prev - 0.5), max_offset, steps=6)
        if not np.isfinite(out[k]):
            break
    return out


def hub_offset_table(hw, step_deg=1.0, max_offset=80.0):
    """Smallest layer offset D for two units ``gap`` apart at a hub, per gap.

    The stacking rule's pairwise core (both hubs of the node: the layers D and
    D + pitch), on gaps 0, step, ..., 180 deg; inf where no offset up to
    ``max_offset`` clears (and below: the table is filled from 180 deg down
    and stops there). Looked up at the gap rounded down, it stands in for
    :func:`stacking` while an optimiser reshapes a linkage (seconds a call).

    Returns
    -------
    D : (G,) float, mm
    """
    return _offset_table(hw, float(step_deg), float(max_offset))
