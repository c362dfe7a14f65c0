"""Proof that the kit folds: interference and clearance of the real solids (manifold3d).

The check works on *bodies*, the rigid groups of the mechanism: each bar,
and each joint's hub or stack with its hardware (they translate together).
At every alpha each body is posed, pairs are pruned with bounding boxes and
then with capsules that contain each part, and the remaining pairs are
intersected with manifold3d (interference volume) and, for bodies that do
not mate, measured with ``min_gap``. A body pair that fails is resolved into
the instance pairs responsible, which the report names.

Relations:

- *mates*: a bar and a joint it is attached to; two bars sharing a joint.
  They touch by design (axial gaps, bolts in clearance holes), so only
  interference counts, not the clearance.
- *fixed*: a bar and a bolt stack on its own pivot (the stack is
  axisymmetric about the bar's rotation axis): their relative pose never
  changes, so they are checked once. So are the parts within one body.
"""

from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from itertools import product

import numpy as np

from linkcad.collision.broadphase import box_pairs
from linkcad.collision.distance import point_segment_distance, segment_distance
from linkcad.errors import warn
from linkcad.kit.parts import poses
from linkcad.kit.swept import axis_frame, fixed_axis, ring_clear, turns_about
from linkcad.machine import clean_context, main_hidden


#: An interference below this volume is numerical noise, mm^3.
VOLUME_TOL = 1e-3
#: A mate's swept ring is made when it is asked at this many alphas at once.
RING_FROM = 2


@dataclass
class Finding:
    alpha: float
    a: int  # instance indices
    b: int
    volume: float  # mm^3
    gap: float  # mm (0 when interfering)


@dataclass
class Report:
    alphas: np.ndarray
    pairs_checked: int
    pairs_congruent: int = 0  # pairs not intersected: congruent to one that was
    pairs_swept: int = 0  # mates not intersected: proven at every alpha (kit.swept)
    interferences: list = field(default_factory=list)
    clearance_violations: list = field(default_factory=list)
    seconds: float = 0.0

    @property
    def ok(self):
        return not self.interferences and not self.clearance_violations


def bodies(model):
    """(members per body, body of each instance, kind per body: 'bar' or 'joint')."""
    members, kind, of = [], [], np.empty(len(model.instances), int)
    by_joint = {}
    for i, ins in enumerate(model.instances):
        if "bar" in ins.moves_with:
            of[i] = len(members)
            members.append([i])
            kind.append(("bar", ins.moves_with["bar"]))
        else:
            by_joint.setdefault(ins.joint, []).append(i)
    for ji, idx in sorted(by_joint.items()):
        for i in idx:
            of[i] = len(members)
        members.append(idx)
        kind.append(("joint", ji))
    return members, of, kind


def relations(model, kinds):
    """(mates, fixed): sets of body pairs (i < j)."""
    body_of_bar = {k[1]: b for b, k in enumerate(kinds) if k[0] == "bar"}
    body_of_joint = {k[1]: b for b, k in enumerate(kinds) if k[0] == "joint"}
    mates, fixed = set(), set()
    for ji, j in enumerate(model.joints):
        bars = [body_of_bar[b] for b in j.bars]
        jb = body_of_joint.get(ji)
        for x in bars:
            for y in bars:
                if x < y:
                    mates.add((x, y))
            if jb is not None:
                p = (min(x, jb), max(x, jb))
                mates.add(p)
                if j.kind == "stack":
                    fixed.add(p)
    return mates, fixed


def part_capsules(part, mesh):
    """Capsules (k, 2, 3) and radii (k,) in the part's frame that contain its mesh.

    Bars: one per arm (per polyline segment when bent); hubs: one per pin; everything else: one along z. The
    radii grow until every mesh vertex is inside (capsules are convex, so they
    then contain the whole mesh).
    """
    v = np.asarray(mesh.vertices)
    if part.kind == "bar" and "polyline" in part.params:
        q = np.asarray(part.params["polyline"], float)
        segs = np.stack([q[:-1], q[1:]], axis=1)
    elif part.kind == "bar":
        (ax, _), (bx, by) = part.params["arms"]
        segs = np.array([[[0, 0, 0], [ax, 0, 0]], [[0, 0, 0], [bx, by, 0]]], float)
    elif part.kind == "hub":
        segs = np.array([[[0, 0, 0], np.asarray(p) * L]
                         for p, L in zip(part.params["pins"], part.params["boss_lengths"])])
    else:
        segs = np.array([[[0, 0, v[:, 2].min()], [0, 0, v[:, 2].max()]]])
    d = np.min([point_segment_distance(v, s[0], s[1]) for s in segs], axis=0)
    return segs, np.full(len(segs), float(d.max()) * (1 + 1e-9) + 1e-9)


def _boxes(lo_hi, T):
    """AABBs (n, 2, 3) of boxes lo_hi (n, 2, 3) moved by T (n, 4, 4)."""
    c, r = lo_hi.mean(axis=1), 0.5 * (lo_hi[:, 1] - lo_hi[:, 0])
    wc = np.einsum("nij,nj->ni", T[:, :3, :3], c) + T[:, :3, 3]
    wr = np.einsum("nij,nj->ni", np.abs(T[:, :3, :3]), r)
    return np.stack([wc - wr, wc + wr], axis=1)


class _Geometry:
    """Per body: capsules and box in the assembly frame at alpha_max."""

    def __init__(self, model, meshes, members):
        caps = {k: part_capsules(model.parts[k], m) for k, m in meshes.items()}
        self.segs, self.rad, self.owner, boxes = [], [], [], []
        for b, idx in enumerate(members):
            lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
            for i in idx:
                ins = model.instances[i]
                P = ins.placement
                s, r = caps[ins.label]
                self.segs.append(np.einsum("ij,kpj->kpi", P[:3, :3], s) + P[:3, 3])
                self.rad.append(r)
                self.owner.append(np.full(len(r), b))
                box = _boxes(np.array(meshes[ins.label].bounds)[None], P[None])[0]
                lo, hi = np.minimum(lo, box[0]), np.maximum(hi, box[1])
            boxes.append([lo, hi])
        self.segs, self.rad = np.concatenate(self.segs), np.concatenate(self.rad)
        self.owner, self.boxes = np.concatenate(self.owner), np.array(boxes)
        self.first = np.searchsorted(self.owner, np.arange(len(members)))
        self.count = np.bincount(self.owner, minlength=len(members))

    def candidates(self, M, pad):
        """Body pairs whose boxes and then capsules come within ``pad`` under motions M."""
        boxes = _boxes(self.boxes, M)
        pairs = box_pairs(boxes[:, 0] - pad / 2, boxes[:, 1] + pad / 2)
        if len(pairs) == 0:
            return pairs
        W = np.einsum("nij,nkj->nki", M[self.owner][:, :3, :3], self.segs) + \
            M[self.owner][:, None, :3, 3]
        ia, ib, own = [], [], []
        ci, cj = self.count[pairs[:, 0]], self.count[pairs[:, 1]]
        for (ni, nj), sel in _group(ci, cj):
            P = pairs[sel]
            a = self.first[P[:, 0]][:, None] + np.repeat(np.arange(ni), nj)[None]
            b = self.first[P[:, 1]][:, None] + np.tile(np.arange(nj), ni)[None]
            ia.append(a.ravel())
            ib.append(b.ravel())
            own.append(np.repeat(sel, ni * nj))
        ia, ib, own = np.concatenate(ia), np.concatenate(ib), np.concatenate(own)
        d = segment_distance(W[ia, 0], W[ia, 1], W[ib, 0], W[ib, 1]) - self.rad[ia] - self.rad[ib]
        best = np.full(len(pairs), np.inf)
        np.minimum.at(best, own, d)
        return pairs[best < pad + 1e-6]


def _group(ci, cj):
    keys = ci * 100000 + cj
    for k in np.unique(keys):
        sel = np.flatnonzero(keys == k)
        yield (int(ci[sel[0]]), int(cj[sel[0]])), sel


_W = {}


def _init_worker(meshes, placements, labels, members):
    import manifold3d as m3d

    parts = {}
    for label, (v, f) in meshes.items():
        man = m3d.Manifold(m3d.Mesh(np.ascontiguousarray(v, np.float32),
                                    np.ascontiguousarray(f, np.uint32)))
        if man.status() != m3d.Error.NoError:
            raise RuntimeError(f"part {label} is not a manifold mesh ({man.status()})")
        parts[label] = man
    inst = [parts[labels[i]].transform(placements[i][:3].tolist()) for i in range(len(labels))]
    _W.update(inst=inst, body=[m3d.Manifold.compose([inst[i] for i in idx]) for idx in members],
              members=members)


def body_shapes(placements, labels, members):
    """An id per body for its shape: bodies of the same parts placed alike in their own
    frame (the first instance's part frame) share it, (n_bodies,) int."""
    ids, out = {}, []
    for idx in members:
        inv = np.linalg.inv(placements[idx[0]])
        sig = tuple(sorted((labels[i], _rounded(inv @ placements[i])) for i in idx))
        out.append(ids.setdefault(sig, len(ids)))
    return np.array(out, np.int64)


def _rounded(T):
    # 1e-7 in rotation, 1e-5 mm in translation; + 0.0 folds -0.0 into 0.0
    return (np.round(T[:3, :3], 7) + 0.0).tobytes() + (np.round(T[:3, 3], 5) + 0.0).tobytes()


def pair_key(shape, frame, pair, need_gap):
    """What an exact check of a body pair depends on: both shapes, whether the gap counts,
    and the second body's pose in the first's frame (``frame``: (n, 4, 4) at this alpha)."""
    x, y = pair
    rel = np.linalg.solve(frame[x], frame[y])
    return int(shape[x]), int(shape[y]), bool(need_gap), _rounded(rel)


def _pair(a, b, need_gap, clearance):
    vol = (a ^ b).volume()
    if vol > VOLUME_TOL:
        return vol, 0.0
    if need_gap:
        gap = a.min_gap(b, clearance * 2)
        if gap < clearance - 1e-6:
            return vol, gap
    return None


def _check_pairs(task):
    """Worker: body pairs at one alpha -> instance-level findings."""
    alpha, M, pairs, need_gap, clearance = task
    body, inst, members = _W["body"], _W["inst"], _W["members"]
    posed = {}

    def at(b):
        if b not in posed:
            posed[b] = body[b].transform(M[b][:3].tolist())
        return posed[b]

    out = []
    for (x, y), gap_needed in zip(pairs, need_gap):
        if _pair(at(x), at(y), gap_needed, clearance) is None:
            continue
        for i, j in product(members[x], members[y]):  # name the instances
            hit = _pair(inst[i].transform(M[x][:3].tolist()), inst[j].transform(M[y][:3].tolist()),
                        gap_needed, clearance)
            if hit is not None:
                out.append(Finding(float(alpha), int(min(i, j)), int(max(i, j)), *map(float, hit)))
    return out


def _self_pairs(model, members, meshes, clearance, shape=None):
    """Interference inside joint bodies (their parts never move relative to each other).

    ``shape`` (n_bodies,) int: bodies of one shape are checked once, through the
    first of them, unless that one fails (then each is, to name its parts).
    """
    out, clean = [], set()
    P = np.array([ins.placement for ins in model.instances])
    box = _boxes(np.array([meshes[ins.label].bounds for ins in model.instances]), P)
    for b, idx in enumerate(members):
        if len(idx) < 2 or (shape is not None and int(shape[b]) in clean):
            continue
        found = []
        for k, i in enumerate(idx):
            for j in idx[k + 1:]:
                if np.all(box[i, 0] <= box[j, 1]) and np.all(box[j, 0] <= box[i, 1]):
                    hit = _pair(_W["inst"][i], _W["inst"][j], False, clearance)
                    if hit is not None:
                        found.append(Finding(float(model.alpha_max), i, j, *map(float, hit)))
        if not found and shape is not None:
            clean.add(int(shape[b]))
        out += found
    return out


class Clearance:
    """The exact check of one kit, prepared once and asked at any alphas.

    What does not depend on alpha (bodies, relations, capsules, the parts
    inside a joint body, the worker pool) is done once; a pair already proven
    clean in the same relative pose (a congruent pair, or one repeated by a
    later call) is not intersected again. Use as a context manager to close
    the pool.

    Parameters
    ----------
    meshes : dict label -> trimesh.Trimesh
        Part meshes in their own frames (watertight), e.g. from
        :func:`linkcad.kit.meshes.check_mesh`.
    clearance : float, mm
        Required gap between bodies that do not mate.
    congruent : bool
        Intersect one pair of each congruent set (False: every pair, the oracle).
    """

    def __init__(self, model, linkage, meshes, clearance, workers=1, congruent=True):
        self.model, self.linkage, self.clearance = model, linkage, clearance
        self.workers, self.congruent = max(1, int(workers)), congruent
        self.members, self.of, kinds = bodies(model)
        self.mates, self.fixed = relations(model, kinds)
        self.geo = _Geometry(model, meshes, self.members)
        self.placements = np.array([ins.placement for ins in model.instances])
        self.first = np.array([idx[0] for idx in self.members])
        self.inv0 = np.linalg.inv(self.placements[self.first])
        self.moves = [model.instances[i].moves_with for i in self.first]
        labels = model.instance_labels()
        arrays = {k: (np.asarray(m.vertices), np.asarray(m.faces)) for k, m in meshes.items()}
        self.init = (arrays, self.placements, labels, self.members)
        self.shape = body_shapes(self.placements, labels, self.members)
        self._here()
        self.inner = _self_pairs(model, self.members, meshes, clearance,
                                 self.shape if congruent else None)
        self.clean, self.done_fixed, self.pool = set(), set(), None
        # pair -> (axis point, direction, proven); congruent pair and axis -> proven
        self.rings, self.ring_of, self.body_mesh = {}, {}, {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self.pool is not None:
            self.pool.shutdown()
            self.pool = None

    def _here(self):
        # this process's part manifolds are this kit's (another Clearance may have set them)
        if _W.get("owner") is not self:
            _init_worker(*self.init)
            _W["owner"] = self

    def _map(self, tasks):
        self._here()
        if self.workers > 1 and len(tasks) > 1:
            if self.pool is None:
                # (this process has run manifold3d: a worker forked from it can hang)
                self.pool = ProcessPoolExecutor(
                    self.workers, mp_context=clean_context(["manifold3d", __name__]),
                    initializer=_init_worker, initargs=self.init)
            with main_hidden():  # (the workers start on the first submissions)
                return self.pool.map(_check_pairs, tasks)
        return map(_check_pairs, tasks)

    def _results(self, tasks, progress):
        """Every task's findings, in order; when the pool breaks (a worker killed: out of
        memory), the check says so and runs here, from the first task."""
        try:
            out = []
            for k, found in enumerate(self._map(tasks)):
                out.append(found)
                if progress:
                    progress(k + 1, len(tasks))
            return out
        except BrokenProcessPool:
            warn("the clearance check's worker processes stopped; checking here")
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool, self.workers = None, 1
            return self._results(tasks, progress)

    def _mesh(self, b):
        """Body ``b``'s check mesh at alpha_max, (vertices (n, 3), triangles (t, 3))."""
        if b not in self.body_mesh:
            self._here()
            m = _W["body"][b].to_mesh()
            self.body_mesh[b] = (np.asarray(m.vert_properties, float)[:, :3],
                                 np.asarray(m.tri_verts))
        return self.body_mesh[b]

    def _swept(self, motions, pairs):
        """The mates in ``pairs`` whose relative motion over ``motions`` (A, n, 4, 4) turns
        about one axis, and whose swept ring (:func:`linkcad.kit.swept.ring_clear`, either
        body turning) proves them clean. A ring is made for a pair asked at ``RING_FROM``
        alphas or more and kept for later calls on the same axis, and for the congruent
        pairs on the same axis."""
        out = set()
        F = self.placements[self.first]
        for x, y in sorted(p for p in pairs if p in self.mates and p not in self.fixed):
            rel = np.linalg.solve(motions[:, y], motions[:, x])  # x in y's frame
            got = self.rings.get((x, y))
            if got is None or not turns_about(rel, got[0], got[1]):
                ax = fixed_axis(rel) if len(motions) >= RING_FROM else None
                if ax is None:
                    continue
                inv = np.linalg.inv(F[y])
                key = (int(self.shape[x]), int(self.shape[y]), _rounded(inv @ F[x]),
                       _rounded(axis_frame(inv[:3, :3] @ ax[0] + inv[:3, 3], inv[:3, :3] @ ax[1])))
                if key not in self.ring_of:
                    a, b = self._mesh(x), self._mesh(y)
                    self.ring_of[key] = ring_clear(a, b, *ax) or ring_clear(b, a, *ax)
                got = self.rings[(x, y)] = (*ax, self.ring_of[key])
            if got[2]:
                out.add((x, y))
        return out

    def check(self, alphas, progress=None):
        """:class:`Report` of the solids at ``alphas`` (A,) float; the parts inside
        joint bodies are reported with every call.

        ``pairs_checked`` counts body pairs intersected with manifold3d;
        ``pairs_congruent`` those skipped as congruent to one checked (the same
        two body shapes in the same relative pose: a symmetric linkage's copies);
        ``pairs_swept`` the mates proven at every alpha by the ring they turn in
        (:mod:`linkcad.kit.swept`).
        """
        import time

        t0, cl = time.perf_counter(), self.clearance
        tasks, n_pairs, seen, same, n_all, motions, keys = [], 0, {}, {}, 0, [], {}
        cands = []
        for a in alphas:
            # body motions from alpha_max: one pose per body (its first instance)
            motions.append(poses(self.placements[self.first], self.moves, self.linkage,
                                 self.model.alpha_max, a) @ self.inv0)
            cands.append([(int(x), int(y)) for x, y in self.geo.candidates(motions[-1], cl)])
        swept = self._swept(np.asarray(motions), {p for c in cands for p in c}) \
            if self.congruent else set()
        n_swept = 0
        for ai, a in enumerate(alphas):
            M = motions[ai]
            frame = M @ self.placements[self.first]  # each body's frame at alpha
            keep, need = [], []
            for p in cands[ai]:
                if p in swept:
                    n_swept += 1
                    continue
                if p in self.fixed:
                    if p in self.done_fixed:
                        continue
                    self.done_fixed.add(p)
                n_all += 1
                key = pair_key(self.shape, frame, p, p not in self.mates)
                if self.congruent and (key in seen or key in self.clean):
                    if key in seen:  # congruent to one checked (symmetric linkages)
                        same.setdefault(seen[key], []).append((ai, p, p not in self.mates))
                    continue
                seen[key] = (ai, p)
                keys[(ai, p)] = key
                keep.append(p)
                need.append(p not in self.mates)
            n_pairs += len(keep)
            size = max(1, min(300, -(-len(keep) // self.workers)))
            for s in range(0, len(keep), size):
                tasks.append((float(a), M, keep[s:s + size], need[s:s + size], cl))
        report = Report(np.asarray(alphas), n_pairs, pairs_congruent=n_all - n_pairs,
                        pairs_swept=n_swept)
        _collect(report, self.inner)
        for found in self._results(tasks, progress):
            _collect(report, found)
        # a congruent pair fails with its representative: check those to name their parts
        index = {float(a): ai for ai, a in enumerate(alphas)}
        hit = {(index[f.alpha], (int(self.of[f.a]), int(self.of[f.b])))
               for f in report.interferences + report.clearance_violations if f.alpha in index}
        hit |= {(ai, (y, x)) for ai, (x, y) in hit}
        self.clean |= {k for rep, k in keys.items() if rep not in hit}
        self.done_fixed -= {p for _, p in hit}  # (a failing fixed pair is asked again)
        self._here()
        for rep in sorted(hit & set(same)):
            for ai, p, nd in same[rep]:
                _collect(report, _check_pairs((float(alphas[ai]), motions[ai], [p], [nd], cl)))
        report.seconds = time.perf_counter() - t0
        return report


def check(model, linkage, meshes, alphas, clearance, workers=1, progress=None, congruent=True):
    """Exact interference and clearance check of the kit's solids at ``alphas`` (A,) float:
    one call of :meth:`Clearance.check` (see there)."""
    with Clearance(model, linkage, meshes, clearance, workers, congruent) as c:
        return c.check(alphas, progress)


def _collect(report, found):
    for f in found:
        (report.interferences if f.volume > VOLUME_TOL else report.clearance_violations).append(f)
