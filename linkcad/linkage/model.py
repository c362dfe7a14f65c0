"""3D Hoberman linkages (paper 4.1-4.2): construction and kinematics.

With ``alpha = cos(theta / 2)`` in ``[alpha_min, alpha_max]``:

- endpoint (track k, side s in {-1, +1}): ``c + alpha (p_k - c) + s sqrt(1 - alpha^2) L_k n_k``
- hinge j: ``c + alpha (v_j - c)``

Each graph edge (i, j) becomes a mid track t_ij and two scissor units
(i, ij) and (j, ij); each unit has two angulated bars, endpoint - hinge -
endpoint, which rotate about the unit's plane normal in opposite senses.
Ids are list indices: the units of graph edge e are 2e and 2e + 1, unit u
uses hinge u and bars 2u, 2u + 1, and the mid track of edge e is
``n_nodes + e``.
"""

from dataclasses import dataclass, field

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.files import read_json

LINKAGE_FORMAT = "linkcad.linkage/1"

#: what a malformed file's every error says to do
LINKAGE_FIX = ("rewrite it with 'linkcad design' (or correct it: the README's Files section "
               "gives the linkcad.linkage/1 format)")


@dataclass
class Linkage:
    """A uniformly deployable scissor linkage.

    Attributes
    ----------
    center : (3,) float, mm
        Point every hinge contracts towards.
    p, n, L : (T, 3) float mm, (T, 3) float unit, (T,) float mm
        Tracks.
    track_node : (T,) int
        Graph node of each track, -1 for mid tracks.
    v : (H,) float, mm
        Hinges at alpha = 1.
    bar_ends : (B, 2, 2) int
        ``[[track, side], [track, side]]`` per bar.
    bar_hinge, bar_unit : (B,) int
    unit_tracks : (U, 2) int
    unit_hinge : (U,) int
    unit_bars : (U, 2) int
    unit_edge : (U, 2) int
        Graph edge (node indices) of each unit.
    plane_normal : (U, 3) float, unit
    alpha_range : (2,) float
        ``[alpha_min, alpha_max]``.
    polylines : dict int -> (k, 3) float, mm
        Bent bars (paper 5.3): the bar's centreline, end - hinge - end, in world
        coordinates at alpha_max (``bars[b].polyline`` in linkage.json).
    extra : dict
        Other linkage.json keys (``collision``, ``contraction_ratio``, ...).
    """

    center: np.ndarray
    p: np.ndarray
    n: np.ndarray
    L: np.ndarray
    track_node: np.ndarray
    v: np.ndarray
    bar_ends: np.ndarray
    bar_hinge: np.ndarray
    bar_unit: np.ndarray
    unit_tracks: np.ndarray
    unit_hinge: np.ndarray
    unit_bars: np.ndarray
    unit_edge: np.ndarray
    plane_normal: np.ndarray
    alpha_range: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0]))
    extra: dict = field(default_factory=dict)
    polylines: dict = field(default_factory=dict)

    # -- sizes ---------------------------------------------------------
    @property
    def n_tracks(self):
        return len(self.p)

    @property
    def n_units(self):
        return len(self.unit_tracks)

    @property
    def n_bars(self):
        return len(self.bar_ends)

    @property
    def n_joints(self):
        """Endpoint joints (two per track) plus hinges."""
        return 2 * self.n_tracks + len(self.v)

    @property
    def size(self):
        """Longest bounding-box side of the tracks' p and the hinges, mm."""
        pts = np.vstack([self.p, self.v])
        return float(np.ptp(pts, axis=0).max())

    # -- kinematics ----------------------------------------------------
    def endpoints(self, alpha):
        """Endpoint positions.

        Parameters
        ----------
        alpha : float or (A,) float

        Returns
        -------
        e : (T, 2, 3) or (A, T, 2, 3) float, mm
            ``[..., 0, :]`` is side -1, ``[..., 1, :]`` side +1.
        """
        a = np.asarray(alpha, float)
        s = np.sqrt(np.clip(1.0 - a * a, 0.0, None))
        a_, s_ = a[..., None, None, None], s[..., None, None, None]
        mid = self.center + a_ * (self.p - self.center)[:, None, :]
        off = (self.L[:, None] * self.n)[:, None, :] * np.array([-1.0, 1.0])[:, None]
        return mid + s_ * off

    def hinges(self, alpha):
        """Hinge positions, (H, 3) or (A, H, 3) float, mm."""
        a = np.asarray(alpha, float)[..., None, None]
        return self.center + a * (self.v - self.center)

    def bar_points(self, alpha):
        """Each bar as [end0, hinge, end1], (B, 3, 3) or (A, B, 3, 3) float, mm."""
        e = self.endpoints(alpha)
        h = self.hinges(alpha)
        t, side = self.bar_ends[:, :, 0], (self.bar_ends[:, :, 1] + 1) // 2
        e0 = e[..., t[:, 0], side[:, 0], :]
        e1 = e[..., t[:, 1], side[:, 1], :]
        return np.stack([e0, h[..., self.bar_hinge, :], e1], axis=-2)

    def joints(self, alpha):
        """All joint positions (endpoints then hinges), (2T + H, 3) float, mm."""
        e = self.endpoints(alpha)
        e = e.reshape(*e.shape[:-3], -1, 3)
        return np.concatenate([e, self.hinges(alpha)], axis=-2)

    def bbox_volume(self, alpha):
        """Bounding-box volume of all joints, mm^3 (float or (A,) float)."""
        j = self.joints(alpha)
        return np.prod(j.max(axis=-2) - j.min(axis=-2), axis=-1)

    def scaled(self, k):
        """A copy scaled by k about the origin (lengths x k)."""
        from dataclasses import replace

        return replace(self, center=self.center * k, p=self.p * k, L=self.L * k, v=self.v * k,
                       extra=dict(self.extra),
                       polylines={b: np.asarray(q) * k for b, q in self.polylines.items()})

    def arms(self):
        """Bar arms as (track, side, hinge, bar), (2B, 4) int: arm 2b + k is bar b's end k."""
        b = np.repeat(np.arange(self.n_bars), 2)
        ends = self.bar_ends.reshape(-1, 2)
        return np.column_stack([ends[:, 0], ends[:, 1], self.bar_hinge[b], b])

    # -- linkage.json ----------------------------------------------------
    def to_dict(self):
        tracks = [{"p": self.p[k].tolist(), "n": self.n[k].tolist(), "L": float(self.L[k]),
                   "node": int(self.track_node[k]) if self.track_node[k] >= 0 else None}
                  for k in range(self.n_tracks)]
        bars = [{"ends": self.bar_ends[b].tolist(), "hinge": int(self.bar_hinge[b]),
                 "unit": int(self.bar_unit[b])} for b in range(self.n_bars)]
        for b, poly in self.polylines.items():
            bars[b]["polyline"] = np.asarray(poly, float).tolist()
        units = [{"tracks": self.unit_tracks[u].tolist(), "hinge": int(self.unit_hinge[u]),
                  "bars": self.unit_bars[u].tolist(), "edge": self.unit_edge[u].tolist(),
                  "plane_normal": self.plane_normal[u].tolist()} for u in range(self.n_units)]
        out = {"format": LINKAGE_FORMAT, "units": "mm", "center": self.center.tolist(),
               "alpha_range": [float(x) for x in self.alpha_range], "tracks": tracks,
               "hinges": [{"v": h.tolist()} for h in self.v], "bars": bars,
               "scissor_units": units,
               "collision": {"alpha": None, "bars": None}, "contraction_ratio": None}
        for k, val in self.extra.items():
            out[k] = val
        return out

    @classmethod
    def from_dict(cls, data, source="linkage.json"):
        """Parse a ``linkcad.linkage/1`` dict; a wrong format or missing key is named."""
        if not isinstance(data, dict):
            raise LinkcadError("top level must be a JSON object", source=source, fix=LINKAGE_FIX)
        if data.get("format") != LINKAGE_FORMAT:
            raise LinkcadError(f"'format' must be {LINKAGE_FORMAT!r}, got "
                               f"{data.get('format')!r}", source=source, item="format",
                               fix=LINKAGE_FIX)
        for key in ("units", "center", "alpha_range", "tracks", "hinges", "bars",
                    "scissor_units", "collision", "contraction_ratio"):
            if key not in data:
                raise LinkcadError(f"missing key {key!r}", source=source, item=key,
                                   fix=LINKAGE_FIX)
        if data["units"] != "mm":
            raise LinkcadError(f"'units' must be 'mm', got {data['units']!r}",
                               source=source, item="units", fix=LINKAGE_FIX)

        def col(items, name, key, dtype=float):
            try:
                return np.array([it[key] for it in items], dtype=dtype)
            except (KeyError, TypeError, ValueError, OverflowError):
                bad = next((k for k, it in enumerate(items)
                            if not isinstance(it, dict) or key not in it), None)
                raise LinkcadError(f"missing or malformed key {key!r}", source=source,
                                   item=f"{name}[{bad}]" if bad is not None else name,
                                   fix=LINKAGE_FIX) from None

        tr, hg, bs, us = data["tracks"], data["hinges"], data["bars"], data["scissor_units"]
        for name, items in (("tracks", tr), ("hinges", hg), ("bars", bs),
                            ("scissor_units", us)):
            if not isinstance(items, list) or not items or \
                    not all(isinstance(it, dict) for it in items):
                raise LinkcadError("must be a non-empty list of objects", source=source,
                                   item=name, fix=LINKAGE_FIX)
        try:
            link = cls._from_lists(data, tr, hg, bs, us, col)
        except (TypeError, ValueError, OverflowError) as exc:
            raise LinkcadError(f"malformed numbers or shapes ({exc})", source=source,
                               fix="rewrite it with 'linkcad design'") from None
        known = {"format", "units", "center", "alpha_range", "tracks", "hinges", "bars",
                 "scissor_units"}
        link.extra = {k: v for k, v in data.items() if k not in known}
        link.check_indices(source)
        link.polylines = _polylines(link, bs, source)
        return link

    @classmethod
    def _from_lists(cls, data, tr, hg, bs, us, col):
        node = [(-1 if t.get("node") is None else t["node"]) if isinstance(t, dict) else None
                for t in tr]
        link = cls(center=np.array(data["center"], float),
                   p=col(tr, "tracks", "p").reshape(-1, 3), n=col(tr, "tracks", "n").reshape(-1, 3),
                   L=col(tr, "tracks", "L"), track_node=np.array(node, np.int64),
                   v=col(hg, "hinges", "v").reshape(-1, 3),
                   bar_ends=col(bs, "bars", "ends", np.int64).reshape(-1, 2, 2),
                   bar_hinge=col(bs, "bars", "hinge", np.int64),
                   bar_unit=col(bs, "bars", "unit", np.int64),
                   unit_tracks=col(us, "scissor_units", "tracks", np.int64).reshape(-1, 2),
                   unit_hinge=col(us, "scissor_units", "hinge", np.int64),
                   unit_bars=col(us, "scissor_units", "bars", np.int64).reshape(-1, 2),
                   unit_edge=col(us, "scissor_units", "edge", np.int64).reshape(-1, 2),
                   plane_normal=col(us, "scissor_units", "plane_normal").reshape(-1, 3),
                   alpha_range=np.array(data["alpha_range"], float))
        return link

    def check_indices(self, source="linkage.json"):
        """Refuse out-of-range ids, bad sides, mismatched counts and non-finite numbers,
        naming the item."""
        T, H, B, U = self.n_tracks, len(self.v), self.n_bars, self.n_units
        for name, arr in (("center", self.center), ("tracks[].p", self.p),
                          ("tracks[].n", self.n), ("tracks[].L", self.L),
                          ("hinges[].v", self.v), ("scissor_units[].plane_normal",
                                                   self.plane_normal)):
            if not np.isfinite(arr).all():
                raise LinkcadError("holds a non-finite number", source=source, item=name,
                                   fix=LINKAGE_FIX)
        if self.center.shape != (3,) or len(self.n) != T or len(self.L) != T or \
                len(self.track_node) != T or len(self.plane_normal) != U:
            raise LinkcadError("tracks or scissor units have inconsistent entries",
                               source=source, item="tracks", fix=LINKAGE_FIX)
        bad = np.flatnonzero(~(self.L > 0))
        if len(bad):
            raise LinkcadError(f"track length must be > 0 mm, got {self.L[bad[0]]}",
                               source=source, item=f"tracks[{bad[0]}].L", fix=LINKAGE_FIX)
        checks = [("bars", "ends", self.bar_ends[:, :, 0], T),
                  ("bars", "hinge", self.bar_hinge, H), ("bars", "unit", self.bar_unit, U),
                  ("scissor_units", "tracks", self.unit_tracks, T),
                  ("scissor_units", "hinge", self.unit_hinge, H),
                  ("scissor_units", "bars", self.unit_bars, B)]
        for name, key, arr, limit in checks:
            bad = np.flatnonzero(((arr < 0) | (arr >= limit)).reshape(len(arr), -1).any(axis=1))
            if len(bad):
                raise LinkcadError(f"{key} refers to a missing item (only {limit})",
                                   source=source, item=f"{name}[{bad[0]}]", fix=LINKAGE_FIX)
        bad = np.flatnonzero(~np.isin(self.bar_ends[:, :, 1], (-1, 1)).all(axis=1))
        if len(bad):
            raise LinkcadError("side must be -1 or +1", source=source, item=f"bars[{bad[0]}].ends",
                               fix=LINKAGE_FIX)
        if len(self.alpha_range) != 2 or not 0 <= self.alpha_range[0] < self.alpha_range[1] <= 1:
            raise LinkcadError(f"must be [alpha_min, alpha_max] with 0 <= alpha_min < alpha_max"
                               f" <= 1, got {self.alpha_range.tolist()}", source=source,
                               item="alpha_range", fix=LINKAGE_FIX)


def _polylines(link, bars, source):
    """Validated ``bars[b].polyline`` entries: they must pass through the bar's joints."""
    out = {}
    if not any(isinstance(b, dict) and "polyline" in b for b in bars):
        return out
    pts = link.bar_points(link.alpha_range[1])
    tol = 1e-6 * max(link.size, 1.0) + 1e-6
    for b, entry in enumerate(bars):
        if "polyline" not in entry:
            continue
        try:
            poly = np.asarray(entry["polyline"], float).reshape(-1, 3)
            if not np.isfinite(poly).all():
                raise ValueError("non-finite")
        except (TypeError, ValueError):
            raise LinkcadError("polyline must be a list of [x, y, z] points", source=source,
                               item=f"bars[{b}].polyline", fix=LINKAGE_FIX) from None
        hinge = np.min(np.linalg.norm(poly - pts[b, 1], axis=1)) if len(poly) else np.inf
        if len(poly) < 3 or np.linalg.norm(poly[0] - pts[b, 0]) > tol or \
                np.linalg.norm(poly[-1] - pts[b, 2]) > tol or hinge > tol:
            raise LinkcadError("polyline must run end - hinge - end through the bar's joints "
                               "at alpha_max", source=source, item=f"bars[{b}].polyline",
                               fix="write it in world coordinates at alpha_range[1]")
        out[b] = poly
    return out


def build_linkage(points, edges, normals, L, center=None):
    """Paper 4.2: convert a graph with coplanar tracks into a linkage.

    Parameters
    ----------
    points : (n, 3) float, mm
        Graph nodes (track positions p_i).
    edges : (m, 2) int
    normals : (n, 3) float, unit
        Expanding directions, coplanar along every edge.
    L : (n,) float, mm
    center : (3,) float, mm
        Contraction centre; default the nodes' bounding-box centre.

    Returns
    -------
    Linkage
        With ``alpha_range`` [0, 1]; see :func:`linkcad.linkage.mechanics.alpha_range`.

    Raises
    ------
    LinkcadError
        An edge whose tracks span no plane, or whose completed polygon side
        has zero length; names the edge.
    """
    points, normals = np.asarray(points, float), np.asarray(normals, float)
    edges, L = np.asarray(edges, np.int64).reshape(-1, 2), np.asarray(L, float)
    nn, m = len(points), len(edges)
    if center is None:
        center = 0.5 * (points.min(axis=0) + points.max(axis=0))
    r = _edge_rows(points, edges, normals, L, np.arange(m))
    U = 2 * m
    return Linkage(center=np.asarray(center, float), p=np.vstack([points, r["pk"]]),
                   n=np.vstack([normals, r["nk"]]), L=np.r_[L, r["Lk"]],
                   track_node=np.r_[np.arange(nn), -np.ones(m, np.int64)],
                   v=r["hinge"], bar_ends=r["bar_ends"],
                   bar_hinge=np.repeat(np.arange(U), 2), bar_unit=np.repeat(np.arange(U), 2),
                   unit_tracks=r["unit_tracks"], unit_hinge=np.arange(U),
                   unit_bars=np.arange(2 * U).reshape(U, 2),
                   unit_edge=np.repeat(edges, 2, axis=0), plane_normal=r["plane_normal"])


def rebuild_linkage(base, points, normals, L):
    """:func:`build_linkage` of the same graph and centre, recomputing only changed edges.

    Every part of an edge is computed from that edge's own nodes, so an edge
    whose two nodes kept p, n and L keeps bit-identical parts: the result
    equals ``build_linkage(points, edges, normals, L, base.center)``.

    Parameters
    ----------
    base : Linkage
        Built by :func:`build_linkage` (or this function) from the same edges.
    points, normals, L
        As in :func:`build_linkage`, for all nodes.

    Returns
    -------
    Linkage
        With ``alpha_range`` [0, 1], no ``extra`` and no polylines.
    """
    from dataclasses import replace

    points, normals, L = (np.asarray(x, float) for x in (points, normals, L))
    nn = len(points)
    changed = (np.any(points != base.p[:nn], axis=1) | np.any(normals != base.n[:nn], axis=1)
               | (L != base.L[:nn]))
    edges = base.unit_edge[::2]
    rows = np.flatnonzero(changed[edges[:, 0]] | changed[edges[:, 1]])
    p, n, Ls = base.p.copy(), base.n.copy(), base.L.copy()
    p[:nn], n[:nn], Ls[:nn] = points, normals, L
    v, bar_ends, unit_tracks = base.v.copy(), base.bar_ends.copy(), base.unit_tracks.copy()
    plane_normal = base.plane_normal.copy()
    if len(rows):
        r = _edge_rows(points, edges, normals, L, rows)
        p[nn + rows], n[nn + rows], Ls[nn + rows] = r["pk"], r["nk"], r["Lk"]
        units = np.column_stack([2 * rows, 2 * rows + 1]).ravel()
        bars = np.column_stack([2 * units, 2 * units + 1]).ravel()
        v[units], unit_tracks[units], plane_normal[units] = (r["hinge"], r["unit_tracks"],
                                                             r["plane_normal"])
        bar_ends[bars] = r["bar_ends"]
    return replace(base, p=p, n=n, L=Ls, v=v, bar_ends=bar_ends, unit_tracks=unit_tracks,
                   plane_normal=plane_normal, alpha_range=np.array([0.0, 1.0]), extra={},
                   polylines={})


def _edge_rows(points, edges, normals, L, rows):
    """The parts of graph edges ``rows``: mid tracks, hinges, units and bars, in id order."""
    from linkcad.linkage.kernels import FLAT, edge_rows

    size = float(np.ptp(points, axis=0).max())
    pk, nk, Lk, hinge, plane, bar_ends, unit_tracks, status = edge_rows(
        *(np.require(x, t, "CW") for x, t in ((points, float), (edges, np.int64),
                                               (normals, float), (L, float))),
        np.require(rows, np.int64, "CW"), size)
    bad = np.flatnonzero(status)
    if len(bad):
        k = int(bad[0])
        i, j = edges[rows[k]]
        if status[k] == FLAT:
            raise LinkcadError(f"tracks of nodes {i} and {j} are both along the edge, so "
                               "they span no plane", item=f"edges[{rows[k]}]",
                               fix="move a node off the line of the two tracks")
        raise LinkcadError(f"the polygon side between nodes {i} and {j} has zero length "
                           f"(L = {L[i]:.3g}, {L[j]:.3g} mm)", item=f"edges[{rows[k]}]",
                           fix="shorten the tracks (L) of these nodes")
    return {"pk": pk, "nk": nk, "Lk": Lk, "hinge": hinge, "plane_normal": plane,
            "bar_ends": bar_ends, "unit_tracks": unit_tracks}


def node_unit_pairs(edges, n_nodes):
    """Pairs of scissor units that share a graph node's track, (K, 2) int, plus the node.

    Unit 2e sits at node edges[e, 0], unit 2e + 1 at edges[e, 1].

    Returns
    -------
    pairs : (K, 2) int
    node : (K,) int
    """
    at = np.asarray(edges, np.int64).ravel()
    pairs, node = [], []
    for k in range(n_nodes):
        u = np.flatnonzero(at == k)
        for a in range(len(u)):
            for b in range(a + 1, len(u)):
                pairs.append((u[a], u[b]))
                node.append(k)
    return np.array(pairs, np.int64).reshape(-1, 2), np.array(node, np.int64)


def dihedral_angles(linkage, pairs):
    """Dihedral angle of each pair of units sharing a node's track (paper 5.2), (K,) float,
    deg: the angle around the track between the two units' half-planes (from the track
    to each unit's hinge). Units on opposite sides of the track are coplanar but 180 deg
    apart, which no hub minds; the angle between their planes (0) would call them
    the narrowest pair."""
    from linkcad.linkage.nodes import unit_directions

    m, _ = unit_directions(linkage)
    c = np.einsum("ij,ij->i", m[pairs[:, 0]], m[pairs[:, 1]])
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def _units(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _rowdot(a, b):
    return np.einsum("ij,ij->i", a, b)


def read_linkage(path):
    """Load ``linkage.json``."""
    return Linkage.from_dict(read_json(path), source=str(path))
