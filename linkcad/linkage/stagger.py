"""Staggered hub layers: per-unit offsets for nodes whose units are a narrow gap apart.

The hub rule (:mod:`linkcad.linkage.layers`) offsets every bar at a node
towards its counter-clockwise neighbour. With one offset ``D`` for all of a
node's units, two units a gap ``g`` apart have their plates cross near the
pins unless ``D`` is of order ``width / (1 - cos g)``: with M3 nothing clears
below 26 deg (:func:`linkcad.linkage.hubs.hub_offset_table`). Stacked a few
millimetres further out than its clockwise neighbour, the neighbour's plate
passes over that one's screw head instead, and the same 2D check clears it
(M3: 15 deg at 28.3 and 35.3 mm, 30 deg at 14.8 and 21.3 mm; one offset: none
up to 80 mm, and 59.7 mm). The kit builds each pin's boss to its own length
(:func:`linkcad.kit.parts.build_model`), so nothing else changes.

Everything here is the 2D cross-section of :mod:`linkcad.linkage.hubs`, on
both hubs of a node (the side +1 hub a pitch further out), exact for every
alpha.
"""

import functools

import numpy as np

from linkcad.linkage.hub_kernels import pair_gaps
from linkcad.linkage.hubs import hub_offset_table, min_offset, unit_rects
from linkcad.linkage.hubs import poly_distances as poly_distances_reference

#: The longest hub layer offset the angle limits allow, mm (a pin's boss is about as long).
LIMIT_OFFSET = 40.0

# element pairs of two units i, j: i's plate, washer, head against each of j's four;
# j's plate, washer, head against i's boss (as hubs.hub_clearance pairs them)
_PI = np.array([0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2])
_PJ = np.array([0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3])


def placed_rects(D, phi, hw):
    """:func:`linkcad.linkage.hubs.unit_rects` turned to azimuth ``phi`` (rad, one or (n,))
    around the track, (n, 4, 4, 2) float, mm."""
    r = unit_rects(D, hw)
    phi = np.asarray(phi, float)[..., None, None]
    m = np.stack([np.cos(phi), np.sin(phi)], -1)
    tau = np.stack([-np.sin(phi), np.cos(phi)], -1)
    return r[..., :1] * m + r[..., 1:] * tau


def pair_clearances(phi_i, D_i, phi_j, D_j, hw):
    """Clearance between two units' parts at a node, on both of its hubs, mm.

    Parameters
    ----------
    phi_i, phi_j : float or (n,) float, rad
        The units' azimuths (:func:`linkcad.linkage.nodes.hub_azimuths`).
    D_i, D_j : float or (n,) float, mm
        Their layer offsets at the side -1 hub (all four broadcast together).

    Returns
    -------
    (n,) float, mm
        Equal to :func:`linkcad.linkage.hubs.hub_clearance` of the two, the smaller of
        the offsets and the offsets plus a pitch.
    """
    phi_i, D_i, phi_j, D_j = (np.ascontiguousarray(np.ravel(x)) for x in np.broadcast_arrays(
        *(np.asarray(x, float) for x in (phi_i, D_i, phi_j, D_j))))
    b, c_rel = _extents(hw)
    return pair_gaps(phi_i, D_i, phi_j, D_j, b, c_rel, hw.bar_thickness, hw.axial_gap,
                     hw.bar_thickness + hw.axial_gap)


@functools.lru_cache(maxsize=8)
def _extents(hw):
    """The rectangles' extents along the unit's direction, and the washer's and head's
    along the pin from the plate's top (:func:`linkcad.linkage.hub_kernels.pair_gaps`)."""
    r = unit_rects([0.0], hw)[0]
    return (np.ascontiguousarray(r[:, [0, 1], 0]),
            np.ascontiguousarray(r[:, [0, 2], 1] - hw.bar_thickness / 2))


def pair_clearances_reference(phi_i, D_i, phi_j, D_j, hw):
    """:func:`pair_clearances` in numpy (:func:`linkcad.linkage.hubs.poly_distances` on
    :func:`placed_rects`): the reference the tests hold it equal to."""
    phi_i, D_i, phi_j, D_j = (np.ravel(x) for x in np.broadcast_arrays(
        *(np.asarray(x, float) for x in (phi_i, D_i, phi_j, D_j))))
    pitch = hw.bar_thickness + hw.axial_gap
    out = np.full(len(D_i), np.inf)
    if not len(out):
        return out
    for extra in (0.0, pitch):
        ei, ej = placed_rects(D_i + extra, phi_i, hw), placed_rects(D_j + extra, phi_j, hw)
        P = np.concatenate([ei[:, _PI], ej[:, :3]], axis=1)
        Q = np.concatenate([ej[:, _PJ], ei[:, [3, 3, 3]]], axis=1)
        d = poly_distances_reference(P.reshape(-1, 4, 2), Q.reshape(-1, 4, 2))
        out = np.minimum(out, d.reshape(len(D_i), -1).min(axis=1))
    return out


def staggered_offsets(phis, hw, lo, max_offset=80.0, step=0.25, ids=None):
    """:func:`search_offsets` on the node's azimuths from a canonical unit, kept.

    The search starts from the unit after the widest gap (of equal gaps, to 1e-9
    rad, the one with the smallest ``ids``: the scissor units' indices), so that
    its answer per unit does not depend on where the caller's azimuths start or
    in which order it lists the units; and it is kept for those relative
    azimuths (to 1e-9 rad) and sizes: a node's units keep their azimuths when a
    linkage is scaled, so a design scored at several sizes searches each node
    once. Returns a new (d,) array (or None).
    """
    phis = np.mod(np.asarray(phis, float), 2 * np.pi)
    ids = np.arange(len(phis)) if ids is None else np.asarray(ids)
    order = np.lexsort((ids, phis))
    a = phis[order]
    gaps = np.diff(np.r_[a, a[0] + 2 * np.pi])
    after = (np.flatnonzero(gaps >= gaps.max() - 1e-9) + 1) % len(a)
    first = after[np.argmin(ids[order][after])]
    order = np.roll(order, -first)
    rel = np.round(np.mod(phis[order] - phis[order[0]], 2 * np.pi), 9)
    D = _kept(tuple(rel), hw, float(lo), float(max_offset), float(step))
    if D is None:
        return None
    out = np.empty(len(phis))
    out[order] = D
    return out


@functools.lru_cache(maxsize=4096)
def _kept(phis, hw, lo, max_offset, step):
    D = search_offsets(np.array(phis), hw, lo, max_offset, step)
    return None if D is None else tuple(D)


def search_offsets(phis, hw, lo, max_offset=80.0, step=0.25):
    """Per-unit layer offsets that clear one node's hubs, (d,) float, mm (on a ``step``
    grid from ``lo``), or None when none up to ``max_offset`` do.

    Going counter-clockwise from each unit in turn (it at ``lo``), each next unit
    takes the smallest offset that clears every unit placed before it; where none
    does, the one before it is raised to the smallest offset at which both clear
    (the rest placed). The round whose largest offset is smallest is kept (then
    the smallest sum): at a node that one offset clears, every unit gets ``lo``
    or close to it.

    Parameters
    ----------
    phis : (d,) float, rad
        The units' azimuths around the track (:func:`linkcad.linkage.nodes.hub_azimuths`).
    lo : float, mm
        The smallest offset the pins need (:func:`linkcad.linkage.hubs.min_offset`).
    """
    phis = np.asarray(phis, float)
    grid = lo + step * np.arange(int(np.floor((max_offset - lo) / step + 1e-9)) + 1)
    need = hw.clearance + 1e-6  # a micrometre over the exact checks, which see unrounded azimuths

    def fits(j, D, placed, values):
        ok = np.ones(len(values), bool)
        for i in placed:
            if not ok.any():
                break
            ok[ok] = pair_clearances(phis[i], D[i], phis[j], values[ok], hw) >= need
        return ok

    def raise_prev(D, order, k):
        prev, cur = order[k - 1], order[k]
        cand = grid[grid > D[prev]]
        cand = cand[fits(prev, D, order[:k - 1], cand)]
        free = grid[fits(cur, D, order[:k - 1], grid)]
        if not len(free):
            return False
        for s in range(0, len(cand), 16):  # in blocks: the first few usually do
            c = cand[s:s + 16]
            ok = (pair_clearances(phis[prev], np.repeat(c, len(free)), phis[cur],
                                  np.tile(free, len(c)), hw) >= need).reshape(len(c), -1)
            rows = np.flatnonzero(ok.any(axis=1))
            if len(rows):
                r = rows[0]
                D[prev], D[cur] = c[r], free[int(np.argmax(ok[r]))]
                return True
        return False

    def round_from(order):
        D = np.full(len(phis), np.nan)
        D[order[0]] = lo
        for k in range(1, len(order)):
            ok = fits(order[k], D, order[:k], grid)
            if ok.any():
                D[order[k]] = grid[int(np.argmax(ok))]
            elif not raise_prev(D, order, k):
                return None
        return D

    best = None
    ccw = np.argsort(np.mod(phis, 2 * np.pi), kind="stable")
    for r in range(len(phis)):
        D = round_from(list(np.roll(ccw, -r)))
        if D is not None and (best is None or (D.max(), D.sum()) < (best.max() - 1e-9,
                                                                    best.sum() - 1e-9)):
            best = D
    return best


@functools.lru_cache(maxsize=8)
def _narrowest(hw, max_offset):
    pitch = hw.bar_thickness + hw.axial_gap
    lo = min_offset(hw, pitch)
    ok = np.flatnonzero(np.isfinite(hub_offset_table(hw)))
    hi = int(ok[0]) if len(ok) else 90  # one offset for all clears from here
    a = 0  # bisection: the narrowest whole degree two staggered units clear at
    while hi - a > 1:
        g = (a + hi) // 2
        D = search_offsets(np.radians([0.0, g]), hw, lo, max_offset)
        a, hi = (a, g) if D is not None else (g, hi)
    return float(hi)


def staggered_min_angle(hw, margin=0.0, max_offset=LIMIT_OFFSET):
    """The narrowest gap between neighbouring units at a node that staggered hub layers
    clear with no offset over ``max_offset``, deg (whole degrees; M3: 13), plus
    ``margin``: the kit's limit (:func:`linkcad.linkage.hubs.hub_min_angle` is the one
    offset's)."""
    return _narrowest(hw, float(max_offset)) + margin
