"""Continuous collision detection of the thick parts: joints (the fixed particles
of paper 5.3) and bars on their layers.

The bar CCD (:mod:`linkcad.collision.ccd`) has zero thickness and puts every bar on its
unit plane. The kit stacks bars on layers 10-50 mm off those planes, where
joints meet joints, joints sit on other bars and plates cross, often
already at the expanded state. Bending (:mod:`linkcad.deform.model`) moves a bar a
printable 3 mm at most: it cannot move a joint, cannot clear the 5 mm of an
M3 joint and bar, and cannot undo dozens of crossings at once. This module
finds where the first of these contacts happens, so that the optimiser
(:mod:`linkcad.optimize.anneal`) moves it away and scores what the parts can do.

Model (:mod:`linkcad.collision.thick_parts`): joints of radius ``r`` at each
bar's endpoints and hinge on its layer ``z`` (the kit's stacking rule,
:mod:`linkcad.linkage.layers`), the arms between them of radius ``r_b``, and
each joint's hardware along its axis as segments of radius ``r``. With the
kit's sizes these are the kit's capsules (what ends its claimed range); with
``kit=False`` the bend's fixed particles and centrelines
(:func:`linkcad.deform.model.make_chains`). Relative to the centre a point
moves as ``O + cos(phi) A + sin(phi) B`` with ``phi = acos(alpha)``.

- Joint pairs: the squared distance minus ``(2 r)^2`` is a trigonometric
  polynomial of degree 2, ``g = a0 + a1 cos phi + b1 sin phi + a2 cos 2 phi
  + b2 sin 2 phi``, with ``|g'| <= |(a1, b1)| + 2 |(a2, b2)|``.
- Joint against a segment (arm or axis): the point-segment distance minus
  the radii, whose slope is at most the particle's larger relative speed to
  either end (``|(dA, dB)|``; every point of the segment is a convex
  combination).
- Segment against segment: the segment-segment distance minus the radii,
  with the largest relative speed of two of their ends.

Each one's first negative phi is found by bisection with its Lipschitz bound,
which proves every skipped interval clear (no contact is missed, however
brief). Pairs that never count are those of the rods and the kit: bars of one
graph edge (its two coplanar units), and parts at the same joint (one bolt
stack or hub).

Search: alpha intervals from alpha_max down, as the bar CCD's broad phase.
Over each, a sort and sweep of swept boxes (particles inflated by ``r``,
arms by ``r_b``) gives the pairs to solve; the first interval with a contact
holds the earliest.
"""

import numpy as np

from linkcad.collision.broadphase import point_boxes
from linkcad.collision.joint_kernels import joint_boxes, sweep
from linkcad.collision.thick_parts import rows

INTERVALS = 16  # over phi in [0, pi / 2], as the bar CCD's
NOISE = 1e-12  # x the rows' largest |A| (their reach from the centre): rounding, not a move
PHI_TOL = 1e-11  # rad: the contact phi is found to this


def swept_part_boxes(O, A, B, K, seg, seg_r, p0, p1, r_joint):
    """Inflated boxes of the K joint particles, then of the segments, over phi in
    [p0, p1], (N, 3) lo and hi: the numpy reference of
    :func:`linkcad.collision.joint_kernels.joint_boxes`."""
    lo, hi = point_boxes(A, B, p0, p1)
    lo, hi = O + lo, O + hi
    blo, bhi = [lo[:K] - r_joint], [hi[:K] + r_joint]
    if len(seg):
        blo.append(np.minimum(lo[seg[:, 0]], lo[seg[:, 1]]) - seg_r[:, None])
        bhi.append(np.maximum(hi[seg[:, 0]], hi[seg[:, 1]]) + seg_r[:, None])
    return np.concatenate(blo), np.concatenate(bhi)


def earliest_joint_contact(linkage, model, floor=None, intervals=INTERVALS, bar_z=None,
                           base=None, state=False):
    """Largest alpha in [max(alpha_min, floor), alpha_max] where two joints overlap,
    a joint meets another bar, or two thick bars meet on their layers.

    Parameters
    ----------
    linkage : linkcad.linkage.Linkage
    model : JointModel
    floor : float or None
        Contacts below it are not wanted (e.g. below the bars' earliest
        collision): the search stops there.
    bar_z : (B,) float, mm, or None
        ``model.bar_z(linkage)``, when the caller has it already.
    base : ContactSearch or None
        A previous search on a linkage of the same rows (an optimiser's last
        sample): pairs whose parts did not move are taken as proven clear where
        it proved them, so only pairs with a moved part are solved there.
    state : bool
        Also return this search's :class:`ContactSearch` (for the next ``base``).

    Returns
    -------
    alpha : float or None
        alpha_max itself when they already overlap there.
    bars : (int, int) or None
        The two bars (of the joints, the joint's and the one it meets, or the
        two that meet).
    kind : {"joints", "joint-bar", "bar-bar", "crank"} or None
        A joint's hardware axis counts as the joint; "crank": a unit's lower crank
        and its partner's far arm (:func:`linkcad.linkage.cranks.partner_limit`).
    search : ContactSearch
        Only with ``state``.
    """
    lo_a, hi_a = (float(a) for a in linkage.alpha_range)
    if floor is not None:
        lo_a = max(lo_a, float(floor))
    p0, p1 = np.arccos(min(hi_a, 1.0)), np.arccos(max(lo_a, 0.0))
    if not p1 >= p0:
        return (None, None, None) + ((None,) if state else ())
    z = model.layer_rows(linkage) if bar_z is None else np.asarray(bar_z, float)
    st = rows(linkage, model, z)
    K, seg_bar = st[8], st[9]
    (phi, i, j), search = _search(st, model, p0, p1, intervals, base)
    found = None, None, None
    if np.isfinite(phi):
        n_arms = st[7]
        arm = [k >= K and k - K < n_arms for k in (i, j)]
        kind = "bar-bar" if all(arm) else "joint-bar" if any(arm) else "joints"
        bars = tuple(int(k // 3 if k < K else seg_bar[k - K]) for k in (i, j))
        found = float(np.cos(phi)) if phi > p0 else hi_a, bars, kind
    if model.kit and model.hardware is not None and model.chirality is not None:
        from linkcad.linkage.cranks import partner_limit

        z = np.repeat(z[:, None], 3, axis=1) if z.ndim == 1 else z
        a, bars = partner_limit(linkage, z, model.hardware,
                                lo_a if found[0] is None else found[0], hi_a)
        if a is not None:
            found = a, bars, "crank"
    return found + ((search,) if state else ())


class ContactSearch:
    """What one thick-part search proved: over phi in [p0, end] every pair is clear but
    those of ``hits``, (n, 3) float rows (phi, i, j), each clear before its phi and in
    contact there. The search records every contact of the interval that holds the
    first one, so that a later sample which moves the first contact's parts still
    knows where the others' pairs meet.

    As a base (an optimiser's current state, asked by every sample until one is
    accepted) it also proves its own pairs beyond that range, once, for the samples
    that need it (:meth:`proof_above`, :meth:`proof_below`): those samples then solve
    only the pairs they moved there too. A search made on a base keeps it as its
    ``parent`` (with the boxes it moved), so that its own proofs beyond its range are
    made the same way: its moved pairs solved, the others from the parent's proofs
    (a chain's samples are each other's bases: proved afresh, each cost a full sweep).
    """

    def __init__(self, st, p0, end, hits, parent=None):
        self.rows, self.p0, self.end = st, p0, end
        self.key_order = None  # the keys' argsorts, once a sample asks (a base is asked often)
        self.key_tables = None  # (rows, boxes): the keys' lookup tables, once a sample asks
        self.hits = np.asarray(hits, float).reshape(-1, 3)
        self.above = None  # (lo, hits): every pair over [lo, p0]
        self.below = {}  # from phi: (to, hits) beyond end
        # (base, moved boxes, base's boxes here): the proofs' source; kept MAX_DEPTH deep
        self.depth = 0 if parent is None else parent[0].depth + 1
        self.parent = parent if self.depth <= MAX_DEPTH else None
        if self.parent is None:
            self.depth = 0

    def proof_above(self, model, p0):
        """Every contact of this search's pairs over [p0, self.p0] (more open than its own
        range), (n, 3) (phi, i, j), the first of each pair; None when too many to keep.
        Proved once, from :data:`ABOVE` further up, for every sample that asks."""
        if self.above is None or self.above[0] > p0:
            # derived, it costs a sweep of the moved boxes: as far as asked, and a little
            lo = max(0.0, min(p0, self.p0 - ABOVE_DERIVED))
            got = self._derive(model, lo, self.p0, stop=False)
            if got is None:
                lo = max(0.0, min(p0, self.p0 - ABOVE))
                got = _sweep_range(self.rows, model, lo, self.p0, 1, None)  # one interval
            self.above = (lo, got[1] if got[0] >= self.p0 else None)
        return self.above[1]

    def proof_below(self, model, start, p1):
        """(to, hits): this search's pairs over [start, to] (``start``: its ``end``, or a
        ``to`` this gave), every one clear but those of ``hits``, as the search's own range
        (:func:`_sweep_range` up to ``p1``); kept for the samples that ask again."""
        if start not in self.below:
            got = self._derive(model, start, p1, stop=True)
            self.below[start] = got if got is not None else \
                _sweep_range(self.rows, model, start, p1, INTERVALS, None)
        return self.below[start]

    def known(self, model, a, b):
        """(to, hits) of the proved range holding phi ``a`` (to > a): its pairs clear over
        it but for ``hits``, the first contact of each in it; proved when ``a`` starts a
        range this search can prove (its ``end``, a ``to`` it gave, or above its ``p0``);
        None when it cannot say."""
        if self.p0 <= a < self.end:
            return self.end, self.hits
        for s, (to, h) in self.below.items():
            if s <= a < to:
                return to, h
        if a < b and (a == self.end or any(a == to for to, _ in self.below.values())):
            to, h = self.proof_below(model, a, b)
            return (to, h) if to > a else None
        if a < self.p0:
            h = self.proof_above(model, a)
            return None if h is None else (self.p0, h)
        return None

    def _derive(self, model, a, b, stop):
        """:func:`_walk` over [a, b] on the parent's proofs; None without a parent or where
        it cannot say."""
        if self.parent is None:
            return None
        base, moved, now = self.parent
        return _walk(self.rows, model, base, moved, now, a, b, stop)

    @property
    def hit(self):
        """The earliest contact (phi, i, j), or (inf, -1, -1)."""
        return _earliest(self.hits)

    def moved(self, st, compiled=True):
        """(N,) bool per box of ``st`` (particles, then segments) whose part is new or
        differs from this search's, and (M,) int, the index in ``st`` of each of this
        search's boxes (-1: gone); or None for another topology (search afresh).

        A row whose O, A and B moved by at most :data:`NOISE` of the parts' reach (the
        rounding of a re-solved track: up to 8e-12 mm on the 400 mm sphere's samples, where
        38% of the changed boxes changed by that alone) is the same row: the proofs it
        keeps are off by under 5e-12 of that reach (1e-9 mm at 400 mm), 40x below the
        track solver's own tolerance (1e-10 of the model's size).

        Boxes correspond by their keys (:func:`linkcad.collision.thick_parts.rows`), so
        that a sample which cranks or straightens a bar end keeps what the others proved.
        ``compiled``: compare by :func:`linkcad.collision.part_kernels.moved_boxes`, the
        keys found by :func:`key_table` lookups (else numpy and sorted keys, its twin).
        """
        old = self.rows
        if st[8] != old[8]:
            return None
        (rk, bk), (ork, obk) = st[10], old[10]
        K = st[8]
        tol = NOISE * float(np.abs(old[1]).max(initial=0.0))
        if compiled:
            from linkcad.collision.part_kernels import moved_boxes

            r, b = self._find(0, rk), self._find(1, bk)
            box = moved_boxes(*st[:7], *old[:5], *old[5:7], r, b, K, tol)
            now = inverse(b, len(obk))
            return box, _index(bk, obk) if now is None else now
        if self.key_order is None:
            self.key_order = (np.argsort(ork, kind="stable"), np.argsort(obk, kind="stable"))
        r = _index(ork, rk, self.key_order[0])
        b = _index(obk, bk, self.key_order[1])
        ok = r >= 0
        rc = np.maximum(r, 0)
        row = ~ok | np.any((np.abs(st[0] - old[0][rc]) > tol) | (np.abs(st[1] - old[1][rc]) > tol)
                           | (np.abs(st[2] - old[2][rc]) > tol), axis=1) | \
            (st[3] != old[3][rc]) | (st[4] != old[4][rc])
        seg, oseg = st[5], old[5]
        box = np.empty(len(bk), np.bool_)
        box[:K] = row[:K]
        bs = np.maximum(b[K:] - K, 0)
        same = (b[K:] >= 0) & (st[6] == old[6][bs]) & (r[seg[:, 0]] == oseg[bs, 0]) & \
            (r[seg[:, 1]] == oseg[bs, 1])
        box[K:] = ~same | row[seg[:, 0]] | row[seg[:, 1]]
        return box, _index(bk, obk)

    def _find(self, which, wanted):
        """Index in this search's rows (``which`` 0) or boxes (1) of each key of
        ``wanted``, -1 where absent: by :func:`key_table` lookup, else sorted
        (:func:`_index`)."""
        keys = self.rows[10][which]
        if self.key_tables is None:
            self.key_tables = tuple(key_table(k) for k in self.rows[10])
        if self.key_tables[which] is not None:
            return lookup(self.key_tables[which], wanted)
        if self.key_order is None:
            self.key_order = tuple(np.argsort(k, kind="stable") for k in self.rows[10])
        return _index(keys, wanted, self.key_order[which])


def _index(keys, wanted, order=None):
    """Index in ``keys`` of each of ``wanted`` (-1 where absent), (n,) int; ``order``:
    ``keys``' stable argsort, when known."""
    o = np.argsort(keys, kind="stable") if order is None else order
    s = keys[o]
    i = np.minimum(np.searchsorted(s, wanted), max(len(s) - 1, 0))
    if not len(s):
        return np.full(len(wanted), -1, np.int64)
    return np.where(s[i] == wanted, o[i], -1)


def key_table(keys):
    """(k,) int: the index of each key at the key, -1 elsewhere, for :func:`lookup`; None
    unless the keys are distinct, non-negative and under 64x their count (then
    :func:`_index` sorts and searches)."""
    n = len(keys)
    if not n or keys.min() < 0 or keys.max() > 64 * n + 1024:
        return None
    t = np.full(int(keys.max()) + 1, -1, np.int64)
    t[keys] = np.arange(n)
    return t if np.array_equal(t[keys], np.arange(n)) else None


def lookup(table, wanted):
    """Index of each of ``wanted`` by a :func:`key_table` (-1 where absent), (n,) int:
    :func:`_index`'s answer without its sort and search."""
    ok = (wanted >= 0) & (wanted < len(table))
    return np.where(ok, table[np.where(ok, wanted, 0)], -1)


def inverse(b, m):
    """(m,) int: for each of m old boxes the new box that ``b`` (new -> old, -1: new)
    maps to it, -1 where none; None when two new boxes map to one old (then
    :func:`_index` decides, the first of them)."""
    now = np.full(m, -1, np.int64)
    k = np.flatnonzero(b >= 0)
    now[b[k]] = k
    return now if np.array_equal(now[b[k]], k) else None


def _first_of_each(hits):
    """(n, 3) hits with one row per pair, its earliest."""
    if len(hits) < 2:
        return hits
    h = hits[np.lexsort((hits[:, 0], hits[:, 2], hits[:, 1]))]
    keep = np.ones(len(h), bool)
    keep[1:] = (h[1:, 1] != h[:-1, 1]) | (h[1:, 2] != h[:-1, 2])
    return h[keep]


def _earliest(hits):
    """(phi, i, j) of the earliest of (n, 3) hits (lowest pair on ties), or (inf, -1, -1)."""
    if not len(hits):
        return np.inf, -1, -1
    k = np.lexsort((hits[:, 2], hits[:, 1], hits[:, 0]))[0]
    return float(hits[k, 0]), int(hits[k, 1]), int(hits[k, 2])


#: rad: how much more open than its own range a base proves its pairs, once, when a
#: sample opens further (:meth:`ContactSearch.proof_above`)
ABOVE = 0.1
#: rad: the same for a search that derives its proof from its base's (it sweeps only its
#: moved boxes, so it proves little more than asked: 0.003 / 0.01 / 0.03 rad gave 8.0 / 6.7 /
#: 8.9 ms a replayed sphere sample)
ABOVE_DERIVED = 0.01
#: generations of bases a search derives its proofs through (each holds its rows)
MAX_DEPTH = 8


def _search(st, model, p0, p1, intervals, base=None):
    """Earliest (phi, i, j) over [p0, p1] and the :class:`ContactSearch` that records it;
    with a ``base`` search, unmoved pairs are solved only where ``base`` did not prove
    them (clear, or meeting at one of its hits), and where this range reaches past
    base's, base proves its own pairs there once for every sample that asks."""
    corr = None if base is None else base.moved(st)
    if corr is None or base.end < p0:
        end, hits = _sweep_range(st, model, p0, p1, intervals, None)
        return _earliest(hits), ContactSearch(st, p0, end, hits)
    known = base.hits
    if p0 < base.p0:  # more open than base's range
        above = base.proof_above(model, p0)
        if above is None:  # (too many contacts to keep): all pairs there first
            end, hits = _sweep_range(st, model, p0, min(base.p0, p1), intervals, None,
                                     collect=False)
            if len(hits) or base.p0 >= p1:
                return _earliest(hits), ContactSearch(st, p0, end, hits)
            return _on_base(st, model, base.p0, p0, p1, intervals, base, corr, known)
        known = np.vstack([known, above])
    return _on_base(st, model, p0, p0, p1, intervals, base, corr, known)


def _on_base(st, model, start, p0, p1, intervals, base, corr, known):
    """:func:`_search` from ``start`` (>= p0; below it, every pair is proven clear): the
    moved pairs solved, the others taken from base's ``known`` contacts (its indices)
    and, past base's range, from :meth:`ContactSearch.proof_below`."""
    moved, now = corr
    moved, known = _unmoved(moved, now, known, start, p1)
    b = min(base.end, p1)
    end, hits = _sweep_moved(st, model, start, b, intervals, moved)
    hits = np.vstack([hits, known[known[:, 0] <= end]])
    if not len(hits) and b < p1:  # nothing up to where base proved: on from there
        got = _walk(st, model, base, moved, now, b, p1, True, intervals)
        end, hits = got if got is not None else _sweep_range(st, model, b, p1, intervals, None)
    return _earliest(hits), ContactSearch(st, p0, end, hits, parent=(base, corr[0], now))


def _walk(st, model, base, moved, now, a, b, stop, intervals=INTERVALS):
    """(end, hits) over [a, end] of the rows ``st``, from ``base``'s proofs
    (:meth:`ContactSearch.known`, proved as asked) for the pairs with no ``moved`` box, the
    others swept (a pair base saw meet before a range is swept there too). ``stop``: end
    at the first range with a contact (else all of [a, b]). None where base cannot say."""
    out, x = [], a
    while x < b:
        got = base.known(model, x, b)
        if got is None:
            return None
        to = min(got[0], b)
        moved, known = _unmoved(moved, now, got[1], x, to)
        if stop:
            end, hits = _sweep_moved(st, model, x, to, intervals, moved)
        elif moved.any():
            end, hits = _sweep_range(st, model, x, to, 1, moved)
            if end < to:  # too many to keep
                return None
        else:
            end, hits = to, np.zeros((0, 3))
        hits = np.vstack([hits, known[known[:, 0] <= end]])
        out.append(hits)
        x = end
        if stop and len(hits):
            break
    return x, _first_of_each(np.vstack(out) if out else np.zeros((0, 3)))


def _sweep_moved(st, model, lo, hi, intervals, moved):
    """:func:`_sweep_range` over [lo, hi] of the pairs with a ``moved`` box, in 2x longer
    intervals (few boxes moved: fewer sorts pay); (hi, no hits) when none moved."""
    if not moved.any():
        return hi, np.zeros((0, 3))
    return _sweep_range(st, model, lo, hi, max(1, intervals // 2), moved)


def _unmoved(moved, now, known, start, p1):
    """(moved, known): base's contacts ``known`` (its box indices) in this layout's boxes,
    those of pairs this sample did not move; a pair base saw meet before ``start`` is
    unknown from there, so its boxes join ``moved`` (a copy when changed)."""
    if not len(known):
        return moved, np.zeros((0, 3))
    known = known.copy()
    ij = np.sort(now[known[:, 1:].astype(int)], axis=1)
    known = known[ij[:, 0] >= 0]
    ij = ij[ij[:, 0] >= 0]
    known[:, 1:] = ij
    early = known[:, 0] < start  # met before this range: unknown in it, solve afresh
    if early.any():
        moved = moved.copy()
        moved[ij[early].ravel()] = True
    keep = ~(early | moved[ij[:, 0]] | moved[ij[:, 1]]) & (known[:, 0] <= p1)
    return moved, known[keep]


#: contacts one interval's sweep records for the next sample; past this, only its first
HIT_BUFFER = 4096


def _sweep_range(st, model, p0, p1, intervals, changed, collect=True):
    """(end, hits) over [p0, p1] by intervals: the first interval with a contact, its end
    and every contact in it (pairs with a ``changed`` box only; None: all); or (p1, no
    hits). When the buffer overflows, the end is the first contact and it alone is kept."""
    O, A, B, edge, joint, seg, seg_r, n_arms, K = st[:9]
    if changed is None:
        changed = np.ones(K + len(seg), np.bool_)
    n = max(1, int(np.ceil(intervals * (p1 - p0) / (np.pi / 2) - 1e-9)))
    grid = np.linspace(p0, p1, n + 1)
    buf = np.empty((HIT_BUFFER if collect else 0, 3))
    for u, w in zip(grid[:-1], grid[1:]):
        lo, hi = joint_boxes(O, A, B, K, seg, seg_r, u, w, model.radius)
        phi, i, j, nh = sweep(O, A, B, lo, hi, edge, joint, seg, seg_r, n_arms, model.radius,
                               model.bar_pairs, u, w, PHI_TOL, False, model.stack is not None,
                               changed, buf)
        if np.isfinite(phi):
            if nh <= 0:
                return phi, np.array([[phi, i, j]], float)
            return w, buf[:nh].copy()
    return p1, np.zeros((0, 3))


def overlap_depth(linkage, model, alpha, bar_z=None, st=None):
    """Summed overlap (reach - distance) of the joints, joints on bars and thick bars
    that overlap at alpha, mm (0: none).

    Where they already overlap at alpha_max the earliest contact is flat in
    the linkage's shape; this measure tells an optimiser which way is apart.
    ``st``: the :func:`linkcad.collision.thick_parts.rows`, when the caller has them.
    """
    O, A, B, edge, joint, seg, seg_r, n_arms, K = (rows(linkage, model, bar_z)
                                                   if st is None else st)[:9]
    phi = float(np.arccos(np.clip(alpha, 0.0, 1.0)))
    lo, hi = joint_boxes(O, A, B, K, seg, seg_r, phi, phi, model.radius)
    return float(sweep(O, A, B, lo, hi, edge, joint, seg, seg_r, n_arms, model.radius,
                        model.bar_pairs, phi, phi, PHI_TOL, True, model.stack is not None,
                        np.ones(len(lo), np.bool_), np.empty((0, 3)))[0])


