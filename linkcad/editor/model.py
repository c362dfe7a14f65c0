"""The graph editor's model (paper 4.3): edits, rules, undo, live linkage.

No view here: :mod:`linkcad.editor` draws this model in the browser, and the
tests drive it directly. Every edit either commits (one undo step) or raises
:class:`EditRefused` with the reason and leaves the graph unchanged.

Rules an edit must keep:

- every node on the surface (moves and new nodes are projected onto it);
- valence <= ``max_valence``; no edge twice, no edge from a node to itself;
- no two edges crossing on the surface (seen along the local surface normal),
  and no edge leaving the surface by more than ``MAX_GAP`` x its length;
- tracks that can be made coplanar (the expanding-direction solve succeeds);
- in symmetry mode, the mirror image of every edit is made with it.

A graph in the middle of an edit may have nodes without edges or several
components; the linkage preview is built from the nodes that carry edges,
each component folding on its own, and says so.
"""

import numpy as np

from linkcad.editor.preview import Suggestion, build_preview
from linkcad.editor.rules import (
    MAX_GAP,
    MERGE,
    PLANE_TOL,
    EditRefused,
    crossing_pairs,
    joins,
    narrow_nodes,
    newly_narrow,
    used_nodes,
)
from linkcad.graph.model import LinkageGraph
from linkcad.graph.symmetry import mirror_map, mirror_points


class GraphEditor:
    """A linkage graph being edited on a surface.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Prepared surface, mm.
    graph : linkcad.graph.LinkageGraph or None
        Starting graph (None: empty).
    hardware : linkcad.presets.Hardware or None
        Sets the linkage's range of motion; None for ideal joints.
    max_valence : int
    meta : dict
        ``shape``/``mesh``/``size`` written with the graph on save.
    """

    def __init__(self, mesh, graph=None, hardware=None, max_valence=4, meta=None):
        self.mesh, self.hardware, self.max_valence = mesh, hardware, int(max_valence)
        self.size = float(mesh.extents.max())
        graph = graph or LinkageGraph(np.zeros((0, 3)), np.zeros((0, 2), int))
        self.meta = dict(graph.meta)
        self.meta.update(meta or {})
        self.nodes = graph.nodes.copy()
        self.edges = graph.edges.copy()
        n = len(self.nodes)
        self.L = np.full(n, np.nan) if graph.L is None else graph.L.astype(float).copy()
        self.plane = None
        self.mirror = None
        self._undo, self._redo = [], []
        self._preview = None
        self._narrow = None  # the current graph's narrow nodes, once per edit
        self._normal_cache = {}  # node position (bytes) -> surface normal
        if graph.symmetry is not None:
            self.set_symmetry(graph.symmetry, record=False)

    # -- state ---------------------------------------------------------
    def _state(self):
        return (self.nodes.copy(), self.edges.copy(), self.L.copy(),
                None if self.mirror is None else self.mirror.copy(), self.plane)

    def _restore(self, state):
        self.nodes, self.edges, self.L, self.mirror, self.plane = state
        self._preview = None
        self._narrow = None  # the current graph's narrow nodes, once per edit

    def undo(self):
        """Step back one edit; False when there is none."""
        if not self._undo:
            return False
        self._redo.append(self._state())
        self._restore(self._undo.pop())
        return True

    def redo(self):
        """Redo the last undone edit; False when there is none."""
        if not self._redo:
            return False
        self._undo.append(self._state())
        self._restore(self._redo.pop())
        return True

    def mark(self):
        """A point in the undo history (e.g. where a drag started), for :meth:`squash`."""
        return len(self._undo)

    def squash(self, mark):
        """Merge every edit since ``mark`` into one undo step (a whole drag undoes at once)."""
        del self._undo[mark + 1:]

    def _commit(self, nodes, edges, L, mirror, plane, check=True):
        """Make the new graph current if it keeps the rules (else EditRefused)."""
        if check:
            self._check_tracks(nodes, edges)
        self._undo.append(self._state())
        self._redo.clear()
        self._restore((nodes, edges, L, mirror, plane))

    def graph(self):
        """The current graph, (nodes, edges, L, symmetry, meta) as a LinkageGraph."""
        L = None if np.isnan(self.L).all() else self.filled_lengths(self.nodes, self.edges, self.L)
        sym = None if self.plane is None else {"point": self.plane[0].tolist(),
                                               "normal": self.plane[1].tolist()}
        return LinkageGraph(self.nodes.copy(), self.edges.copy(), L, sym, dict(self.meta))

    def to_dict(self):
        """``graph.json`` content (``linkcad.graph/1``)."""
        return self.graph().to_dict()

    # -- rules ---------------------------------------------------------
    def normals(self, nodes):
        """Surface normals at nodes, (n, 3); remembered per position (edits move few)."""
        from linkcad.surface.mesh import surface_normals

        cache = self._normal_cache
        keys = [p.tobytes() for p in np.asarray(nodes, float)]
        todo = [k for k, key in enumerate(keys) if key not in cache]
        if todo:
            if len(cache) > 20000:
                cache.clear()
                todo = list(range(len(keys)))
            for k, nrm in zip(todo, surface_normals(self.mesh, np.asarray(nodes)[todo])):
                cache[keys[k]] = nrm
        return np.array([cache[key] for key in keys]).reshape(-1, 3)

    def _check_tracks(self, nodes, edges):
        """Refuse a graph whose tracks cannot be made coplanar, or (with hardware) that
        makes a node narrower than the hubs can build (:meth:`narrow_nodes`)."""
        from linkcad.graph.tracks import TracksError

        try:
            narrow = self.narrow_nodes(nodes, edges)
        except TracksError:
            raise EditRefused("the tracks could not be made coplanar with this edit (too many "
                              "edges near it for the directions to satisfy)", item="edges",
                              fix="remove an edge near the edit, or move a node") from None
        why = self.narrowing(nodes, edges, narrow)
        if why:
            raise EditRefused(why[1], item=f"nodes[{why[0]}]",
                              fix="join a node farther round, or move one apart")

    def narrowing(self, nodes, edges, narrow=None):
        """(node, why) when the graph makes a node narrower than the hubs build and
        than it is now, else None (a loaded narrow node may stay while it widens)."""
        from linkcad.graph.tracks import TracksError

        try:
            narrow = self.narrow_nodes(nodes, edges) if narrow is None else narrow
        except TracksError:  # (no linkage at all: the tracks rule says why)
            return None
        if not narrow:
            return None
        if self._narrow is None:
            try:
                self._narrow = self.narrow_nodes(self.nodes, self.edges)
            except TracksError:
                self._narrow = {}
        k = newly_narrow(self.nodes, self._narrow, nodes, narrow)
        return None if k is None else (k, f"node {k} would have units {narrow[k]:.1f} deg apart "
                                          f"around its track; the {self.hardware.name} hubs "
                                          f"need {self.hub_limit:.0f} deg")

    @property
    def hub_limit(self):
        """The narrowest angle between units around a node's track that the hardware's hubs
        build, deg (:func:`linkcad.linkage.stagger.staggered_min_angle`; None: no hardware)."""
        from linkcad.linkage.stagger import staggered_min_angle

        return None if self.hardware is None else staggered_min_angle(self.hardware)

    def narrow_nodes(self, nodes=None, edges=None):
        """Nodes below :attr:`hub_limit`: {node: narrowest angle between its units, deg}.

        Empty without hardware. Raises ``TracksError`` when the tracks of the
        graph cannot be made coplanar.
        """
        from linkcad.graph.tracks import expanding_directions

        nodes = self.nodes if nodes is None else nodes
        edges = self.edges if edges is None else edges
        used, sub = used_nodes(len(nodes), edges)
        if not len(used):
            return {}
        axes, _ = expanding_directions(nodes[used], sub, self.normals(nodes[used]))
        if self.hub_limit is None:
            return {}
        found = narrow_nodes(nodes[used], sub, axes, self.hub_limit)
        return {int(used[k]): a for k, a in found.items()}

    def _project(self, points):
        from linkcad.surface.mesh import project

        return project(self.mesh, np.atleast_2d(points))[0]

    def _check_node(self, i):
        if not 0 <= i < len(self.nodes):
            raise EditRefused(f"node {i} does not exist ({len(self.nodes)} nodes)",
                              item=f"nodes[{i}]")

    def _edge_index(self, i, j):
        hit = np.flatnonzero(joins(self.edges, i, j))
        return int(hit[0]) if len(hit) else None

    def _mirror_edge(self, i, j):
        if self.mirror is None:
            return None
        mi, mj = int(self.mirror[i]), int(self.mirror[j])
        return None if {mi, mj} == {i, j} else (mi, mj)

    def edge_refusal(self, i, j, edges=None):
        """Why edge (i, j) cannot be added to ``edges`` (default current), or None."""
        edges = self.edges if edges is None else edges
        n = len(self.nodes)
        if not (0 <= i < n and 0 <= j < n):
            return f"node {i if not 0 <= i < n else j} does not exist"
        if i == j:
            return f"an edge needs two different nodes (both are {i})"
        if joins(edges, i, j).any():
            return f"nodes {i} and {j} are already joined"
        val = np.bincount(edges.ravel(), minlength=n)
        for v in (i, j):
            if val[v] >= self.max_valence:
                return f"node {v} already has {val[v]} edges (valence limit {self.max_valence})"
        return self._placement_refusal(self.nodes, edges, self.normals(self.nodes), [(i, j)])

    def _placement_refusal(self, nodes, edges, normals, pairs):
        """Why some edge of ``pairs`` at these node positions breaks a surface rule, or None."""
        from linkcad.surface.mesh import project

        for i, j in pairs:
            rest = edges[~joins(edges, i, j)]
            cross = crossing_pairs(nodes, rest, normals, (i, j))
            if len(cross):
                k = int(cross[0])
                return f"edge {i}-{j} would cross edge {rest[k, 0]}-{rest[k, 1]} on the surface"
        pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
        t = np.linspace(0.1, 0.9, 9)[None, :, None]
        a, b = nodes[pairs[:, 0]], nodes[pairs[:, 1]]
        seg = a[:, None] + t * (b - a)[:, None]
        gap = project(self.mesh, seg.reshape(-1, 3))[1].reshape(len(pairs), -1).max(axis=1)
        length = np.linalg.norm(b - a, axis=1)
        bad = np.flatnonzero(gap > MAX_GAP * length)
        if len(bad):
            k = int(bad[0])
            i, j = pairs[k]
            return (f"edge {i}-{j} would leave the surface ({gap[k]:.3g} mm off it, more than "
                    f"{MAX_GAP:g} of its length): join nearer nodes")
        return None

    # -- edits ---------------------------------------------------------
    def add_edge(self, i, j):
        """Join nodes i and j (and their mirror images in symmetry mode)."""
        i, j = int(i), int(j)
        edges = self.edges
        for a, b in [(i, j)] + ([self._mirror_edge(i, j)] if self._mirror_edge(i, j) else []):
            why = self.edge_refusal(a, b, edges)
            if why:
                raise EditRefused(why, item=f"edge {a}-{b}")
            edges = np.vstack([edges, [[a, b]]])
        self._commit(self.nodes.copy(), edges, self.L.copy(), self.mirror, self.plane)

    def delete_edge(self, i, j):
        """Remove the edge between i and j (and its mirror image)."""
        i, j = int(i), int(j)
        k = self._edge_index(i, j)
        if k is None:
            raise EditRefused(f"nodes {i} and {j} are not joined", item=f"edge {i}-{j}")
        drop = [k]
        m = self._mirror_edge(i, j)
        if m is not None and self._edge_index(*m) is not None:
            drop.append(self._edge_index(*m))
        edges = np.delete(self.edges, drop, axis=0)
        self._commit(self.nodes.copy(), edges, self.L.copy(), self.mirror, self.plane,
                     check=False)  # fewer edges never break coplanarity

    def add_node(self, point):
        """A new node at the surface point nearest ``point`` (and its mirror image).

        Returns
        -------
        int
            The new node's index.
        """
        p = self._project(point)[0]
        pts = [p]
        if self.plane is not None:
            off = float((p - self.plane[0]) @ self.plane[1])
            if abs(off) <= PLANE_TOL * self.size:
                p = self._onto_plane(p)
                pts = [p]
            else:
                pts.append(mirror_points(p, self.plane))
        for q in pts:
            if len(self.nodes) and np.linalg.norm(self.nodes - q, axis=1).min() < MERGE * self.size:
                k = int(np.linalg.norm(self.nodes - q, axis=1).argmin())
                raise EditRefused(f"too close to node {k} (closer than {MERGE * self.size:.3g} mm)",
                                  item="new node", fix="click farther from existing nodes")
        n = len(self.nodes)
        nodes = np.vstack([self.nodes, pts])
        L = np.concatenate([self.L, np.full(len(pts), np.nan)])
        mirror = None
        if self.mirror is not None:
            mirror = np.concatenate([self.mirror, [n] if len(pts) == 1 else [n + 1, n]])
        self._commit(nodes, self.edges.copy(), L, mirror, self.plane, check=False)
        return n

    def delete_node(self, i):
        """Remove node i, its edges (and its mirror image)."""
        i = int(i)
        self._check_node(i)
        gone = {i} if self.mirror is None else {i, int(self.mirror[i])}
        keep = np.array([k not in gone for k in range(len(self.nodes))])
        remap = np.cumsum(keep) - 1
        edges = self.edges[keep[self.edges].all(axis=1)]
        mirror = None if self.mirror is None else remap[self.mirror[keep]]
        self._commit(self.nodes[keep], remap[edges], self.L[keep], mirror, self.plane,
                     check=False)

    def move_node(self, i, point):
        """Move node i to the surface point nearest ``point`` (its mirror image with it).

        Returns
        -------
        (3,) float
            Where the node went (on the surface).
        """
        i = int(i)
        self._check_node(i)
        p = self._project(point)[0]
        nodes = self.nodes.copy()
        if self.mirror is not None and self.mirror[i] == i:
            p = self._onto_plane(p)  # a node on the plane stays on it
        nodes[i] = p
        if self.mirror is not None and self.mirror[i] != i:
            nodes[self.mirror[i]] = mirror_points(p, self.plane)
        others = np.delete(nodes, [i] + ([] if self.mirror is None else [int(self.mirror[i])]),
                           axis=0)
        if len(others) and np.linalg.norm(others - p, axis=1).min() < MERGE * self.size:
            raise EditRefused("would land on another node", item=f"nodes[{i}]")
        normals = self.normals(nodes)
        moved = {i} if self.mirror is None else {i, int(self.mirror[i])}
        touched = [(int(a), int(b)) for a, b in self.edges if a in moved or b in moved]
        why = self._placement_refusal(nodes, self.edges, normals, touched) if touched else None
        if why:
            raise EditRefused(why, item=f"nodes[{i}]")
        self._commit(nodes, self.edges.copy(), self.L.copy(), self.mirror, self.plane)
        return p

    def _onto_plane(self, p):
        """A surface point on the symmetry plane near p (alternating projections)."""
        o, nrm = self.plane
        for _ in range(4):
            p = p - ((p - o) @ nrm) * nrm
            p = self._project(p)[0]
        return p - ((p - o) @ nrm) * nrm

    def set_symmetry(self, symmetry, record=True):
        """Turn symmetry mode on with ``{"point", "normal"}`` (or off with None).

        Raises
        ------
        EditRefused
            When some node has no mirror image under the plane.
        """
        if symmetry is None:
            state = (self.nodes.copy(), self.edges.copy(), self.L.copy(), None, None)
        else:
            nrm = np.asarray(symmetry["normal"], float)
            if not np.linalg.norm(nrm) > 0:
                raise EditRefused("the symmetry normal must be non-zero", item="symmetry")
            plane = (np.asarray(symmetry["point"], float), nrm / np.linalg.norm(nrm))
            mirror = mirror_map(self.nodes, plane, self.size)
            if mirror is None:
                m = mirror_points(self.nodes, plane)
                d = np.linalg.norm(m[:, None] - self.nodes[None], axis=-1).min(axis=1)
                k = int(d.argmax())
                raise EditRefused(f"node {k} has no mirror image under the plane "
                                  f"({d[k]:.3g} mm off)", item="symmetry",
                                  fix="make the graph symmetric first")
            medges = np.sort(mirror[self.edges], axis=1)
            have = {tuple(e) for e in np.sort(self.edges, axis=1).tolist()}
            missing = [tuple(e) for e in medges.tolist() if tuple(e) not in have]
            if missing:
                raise EditRefused(f"edge {list(missing[0])} has no mirror edge", item="symmetry",
                                  fix="make the graph symmetric first")
            state = (self.nodes.copy(), self.edges.copy(), self.L.copy(), mirror, plane)
        if record:
            self._commit(*state, check=False)
        else:
            self._restore(state)

    # -- the linkage ---------------------------------------------------
    def filled_lengths(self, nodes, edges, L):
        from linkcad.graph.tracks import default_lengths

        out = L.copy()
        free = np.isnan(out)
        if free.any():
            used, sub = used_nodes(len(nodes), edges)
            d = np.full(len(nodes), np.nan)
            if len(used):
                d[used] = default_lengths(nodes[used], sub)
            out[free] = d[free]
        return out

    def preview(self):
        """The linkage of the current graph (cached until the next edit)."""
        if self._preview is None:
            self._preview = self.build(self.nodes, self.edges, self.L)
        return self._preview

    def build(self, nodes, edges, L):
        """Design and evaluate the linkage of a graph (no state change): a Preview."""
        return build_preview(self, nodes, edges, L)

    # -- topology suggestions (paper Fig. 8) -----------------------------
    def suggestions(self, i, count=4, seed=0, neighbours=8, max_new=2, tries=24):
        """Sample sets of edges that connect node i to nearby nodes.

        Candidates are the ``neighbours`` nearest nodes that are not yet
        joined to i and have room under the valence limit; each sample adds
        1..``max_new`` of them (with mirror images in symmetry mode), keeps
        the rules, and is previewed. Returns up to ``count`` distinct
        suggestions, best contraction ratio first.
        """
        i = int(i)
        self._check_node(i)
        val = np.bincount(self.edges.ravel(), minlength=len(self.nodes))
        room = self.max_valence - int(val[i])
        if room <= 0:
            return []
        d = np.linalg.norm(self.nodes - self.nodes[i], axis=1)
        cand = [int(k) for k in np.argsort(d) if k != i and val[k] < self.max_valence
                and self._edge_index(i, int(k)) is None][:neighbours]
        rng = np.random.default_rng(seed)
        seen, out = set(), []
        for _ in range(tries):
            if not cand or len(out) >= count:
                break
            k = int(rng.integers(1, min(max_new, room, len(cand)) + 1))
            pick = tuple(sorted(rng.choice(cand, size=k, replace=False).tolist()))
            if pick in seen:
                continue
            seen.add(pick)
            edges, ok = self.edges, True
            added = []
            for j in pick:
                pairs = [(i, j)] + ([self._mirror_edge(i, j)] if self._mirror_edge(i, j) else [])
                for a, b in pairs:
                    if self.edge_refusal(a, b, edges):
                        ok = False
                        break
                    edges = np.vstack([edges, [[a, b]]])
                    added.append((a, b))
                if not ok:
                    break
            if not ok or self.narrowing(self.nodes, edges):
                continue
            prev = self.build(self.nodes, edges, self.L)  # no linkage if tracks fail
            if prev.linkage is not None:
                out.append(Suggestion(added, prev))
        out.sort(key=lambda s: s.preview.ratio)
        return out

    def apply(self, suggestion):
        """Add a suggestion's edges (one undo step)."""
        edges = np.vstack([self.edges, np.asarray(suggestion.edges, np.int64).reshape(-1, 2)])
        for a, b in suggestion.edges:
            if self._edge_index(a, b) is not None:
                raise EditRefused(f"nodes {a} and {b} are already joined", item=f"edge {a}-{b}")
        self._commit(self.nodes.copy(), edges, self.L.copy(), self.mirror, self.plane)
        self._preview = suggestion.preview if len(suggestion.preview.nodes) else None

    def replace_graph(self, graph):
        """Take another graph's nodes, edges and L (e.g. the optimiser's), one undo step."""
        n = len(graph.nodes)
        L = np.full(n, np.nan) if graph.L is None else graph.L.astype(float).copy()
        nodes = self._project(graph.nodes) if n else graph.nodes.copy()
        mirror = None
        if self.plane is not None:
            mirror = mirror_map(nodes, self.plane, self.size)
        plane = self.plane if mirror is not None else None
        self._commit(nodes, graph.edges.copy(), L, mirror, plane)
