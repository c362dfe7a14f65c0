"""Linkage graphs (paper 4.2): nodes on the surface, edges between them.

``graph.json`` (format ``linkcad.graph/1``)::

    {"format": "linkcad.graph/1", "units": "mm",
     "nodes": [[x, y, z], ...],          # mm, on the prepared surface
     "edges": [[i, j], ...],             # node indices
     "L": [L_0, ...],                    # optional track length per node, mm
     "symmetry": {"point": [..3], "normal": [..3]},   # optional mirror plane
     "mesh": "path/to/mesh.obj",         # optional, relative to graph.json
     "shape": "cube",                    # optional built-in shape instead of mesh
     "size": 200.0,                      # optional, longest bbox side of the mesh, mm
     "thicken": 14.0}                    # optional, the mesh offset outwards, mm
                                         # (linkcad.surface.thicken; the design
                                         # keeps it beside as thickened.npz)

Coordinates refer to the prepared mesh (bounding-box centre at the origin,
longest side ``size``), see :func:`linkcad.surface.mesh.prepare_mesh`.
"""

from dataclasses import dataclass, field, replace

import numpy as np

from linkcad.errors import LinkcadError, warn
from linkcad.files import read_json

GRAPH_FORMAT = "linkcad.graph/1"
ON_SURFACE = 1e-3  # x model size: closer nodes count as on the surface

#: what a malformed file's every error says to do
GRAPH_FIX = ("correct it to the linkcad.graph/1 format (the README's Files section), or let "
             "'linkcad design MESH' write one")


@dataclass
class LinkageGraph:
    """A linkage graph.

    Attributes
    ----------
    nodes : (n, 3) float, mm
    edges : (m, 2) int
    L : (n,) float, mm, or None
        Track length per node; None means the paper's default (1/3 of the
        shortest incident edge).
    symmetry : dict or None
        ``{"point": (3,), "normal": (3,)}`` mirror plane.
    meta : dict
        ``mesh``, ``shape``, ``size`` and any extra keys, kept on round trip.
    """

    nodes: np.ndarray
    edges: np.ndarray
    L: np.ndarray | None = None
    symmetry: dict | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.nodes = np.asarray(self.nodes, dtype=float).reshape(-1, 3)
        self.edges = np.asarray(self.edges, dtype=np.int64).reshape(-1, 2)
        if self.L is not None:
            self.L = np.asarray(self.L, dtype=float).reshape(-1)

    @property
    def valence(self):
        """(n,) int: number of edges at each node."""
        return np.bincount(self.edges.ravel(), minlength=len(self.nodes))

    def edge_lengths(self):
        """(m,) float, mm."""
        return np.linalg.norm(self.nodes[self.edges[:, 0]] - self.nodes[self.edges[:, 1]], axis=1)

    def components(self):
        """(n,) int component label per node (edges as undirected)."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        n = len(self.nodes)
        a = coo_matrix((np.ones(len(self.edges)), (self.edges[:, 0], self.edges[:, 1])),
                       shape=(n, n))
        return connected_components(a, directed=False)[1]

    def to_dict(self):
        out = {"format": GRAPH_FORMAT, "units": "mm",
               "nodes": self.nodes.tolist(), "edges": self.edges.tolist()}
        if self.L is not None:
            out["L"] = self.L.tolist()
        if self.symmetry is not None:
            out["symmetry"] = {k: [float(x) for x in v] for k, v in self.symmetry.items()}
        for k, v in self.meta.items():
            out.setdefault(k, v)
        return out

    @classmethod
    def from_dict(cls, data, source="graph.json"):
        """Parse a ``linkcad.graph/1`` dict; structural errors name the key."""
        if not isinstance(data, dict):
            raise LinkcadError("top level must be a JSON object", source=source, fix=GRAPH_FIX)
        if data.get("format") != GRAPH_FORMAT:
            raise LinkcadError(f"'format' must be {GRAPH_FORMAT!r}, got {data.get('format')!r}",
                               source=source, item="format", fix=GRAPH_FIX)
        if data.get("units", "mm") != "mm":
            raise LinkcadError(f"'units' must be 'mm', got {data.get('units')!r}",
                               source=source, item="units",
                               fix="convert coordinates to mm")
        for key in ("nodes", "edges"):
            if key not in data:
                raise LinkcadError(f"missing key {key!r}", source=source, item=key, fix=GRAPH_FIX)
        nodes = _array(data["nodes"], float, (-1, 3), source, "nodes", "[x, y, z] triples")
        edges = _array(data["edges"], None, (-1, 2), source, "edges", "[i, j] index pairs")
        if not np.all(np.mod(edges, 1) == 0):
            raise LinkcadError("edge indices must be integers", source=source, item="edges",
                               fix=GRAPH_FIX)
        L = None
        if data.get("L") is not None:
            L = _array(data["L"], float, (-1,), source, "L", "one number per node")
        sym = data.get("symmetry")
        if sym is not None:
            try:
                sym = {"point": [float(x) for x in sym["point"]],
                       "normal": [float(x) for x in sym["normal"]]}
                if len(sym["point"]) != 3 or len(sym["normal"]) != 3:
                    raise ValueError("not 3-vectors")
            except (KeyError, TypeError, ValueError):
                raise LinkcadError("must be {'point': [x, y, z], 'normal': [x, y, z]}",
                                   source=source, item="symmetry", fix=GRAPH_FIX) from None
        meta = {k: v for k, v in data.items()
                if k not in ("format", "units", "nodes", "edges", "L", "symmetry")}
        return cls(nodes, edges.astype(np.int64), L, sym, meta)


def _array(value, dtype, shape, source, key, what):
    try:
        arr = np.asarray(value, dtype=float)
        if arr.size == 0:
            arr = arr.reshape(0, *shape[1:])
        if arr.ndim != len(shape) or any(s != -1 and s != a for s, a in zip(shape, arr.shape)):
            raise ValueError
    except (TypeError, ValueError, OverflowError):
        raise LinkcadError(f"must be a list of {what}", source=source, item=key,
                           fix=GRAPH_FIX) from None
    if not np.isfinite(arr).all():
        bad = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise LinkcadError("non-finite value", source=source, item=f"{key}[{bad}]", fix=GRAPH_FIX)
    return arr


def validate_graph(graph, mesh=None, max_valence=4, surface_tol=None,
                   allow_components=False, source="graph.json"):
    """Check a graph for every rule a linkage needs; project nodes onto the mesh.

    Parameters
    ----------
    graph : LinkageGraph
    mesh : trimesh.Trimesh or None
        When given, nodes farther than ``surface_tol`` from it are refused and
        nearer ones are projected onto it (with a warning).
    max_valence : int
    surface_tol : float, mm
        Default 2% of the mesh's longest bounding-box side. Nodes within
        ``ON_SURFACE`` x size are left unchanged (faceting of the mesh).
    allow_components : bool
        Accept a disconnected graph (each component folds on its own).
    source : str
        File name for messages.

    Returns
    -------
    graph : LinkageGraph
        A copy with nodes on the surface.

    Raises
    ------
    LinkcadError
        Naming the first offending edge or node.
    """
    nodes, edges = graph.nodes, graph.edges
    n = len(nodes)
    if n < 2 or len(edges) == 0:
        raise LinkcadError(f"graph needs at least 2 nodes and 1 edge (has {n} nodes, "
                           f"{len(edges)} edges)", source=source, item="edges", fix=GRAPH_FIX)
    for k, (i, j) in enumerate(edges):
        for v in (i, j):
            if not 0 <= v < n:
                raise LinkcadError(f"node {v} does not exist (graph has {n} nodes, 0..{n - 1})",
                                   source=source, item=f"edges[{k}]", fix=GRAPH_FIX)
        if i == j:
            raise LinkcadError(f"[{i}, {j}] joins node {i} to itself", source=source,
                               item=f"edges[{k}]", fix="remove the self edge")
    key = np.sort(edges, axis=1)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    dup = np.flatnonzero(first[inverse.ravel()] != np.arange(len(edges)))
    if len(dup):
        k = int(dup[0])
        raise LinkcadError(f"{edges[k].tolist()} duplicates edges[{first[inverse.ravel()[k]]}]",
                           source=source, item=f"edges[{k}]", fix="remove the duplicate")
    scale = float(np.ptp(nodes, axis=0).max())
    if mesh is not None:
        scale = float(mesh.extents.max())
    lengths = graph.edge_lengths()
    short = np.flatnonzero(lengths <= 1e-9 * max(scale, 1e-300))
    if len(short):
        k = int(short[0])
        i, j = edges[k]
        raise LinkcadError(f"nodes {i} and {j} coincide (zero-length edge)", source=source,
                           item=f"edges[{k}]", fix="move one node or remove the edge")
    val = graph.valence
    if (val == 0).any():
        i = int(np.flatnonzero(val == 0)[0])
        raise LinkcadError("node has no edges (every node must carry a track)",
                           source=source, item=f"nodes[{i}]",
                           fix="connect it with an edge or remove it")
    if (val > max_valence).any():
        i = int(np.flatnonzero(val > max_valence)[0])
        inc = np.flatnonzero((edges == i).any(axis=1)).tolist()
        raise LinkcadError(f"valence {val[i]} > max valence {max_valence} (edges {inc})",
                           source=source, item=f"nodes[{i}]",
                           fix="remove edges at this node or raise --max-valence")
    if graph.L is not None:
        if len(graph.L) != n:
            raise LinkcadError(f"has {len(graph.L)} values for {n} nodes", source=source, item="L",
                               fix=GRAPH_FIX)
        bad = np.flatnonzero(~((graph.L > 0) & np.isfinite(graph.L)))
        if len(bad):
            raise LinkcadError(f"track length must be a finite number > 0 mm, got "
                               f"{graph.L[bad[0]]}", source=source, item=f"L[{bad[0]}]",
                               fix=GRAPH_FIX)
        if mesh is not None:
            size = float(mesh.extents.max())
            long = np.flatnonzero(graph.L > size)
            if len(long):
                i = int(long[0])
                raise LinkcadError(f"track length {graph.L[i]:.4g} mm is longer than the whole "
                                   f"model ({size:.4g} mm)", source=source, item=f"L[{i}]",
                                   fix="L is each track's half length: keep it below the "
                                       "edges at its node, or leave 'L' out for the default")
    labels = graph.components()
    ncomp = int(labels.max()) + 1
    if ncomp > 1:
        sizes = np.bincount(labels)
        a, b = _closest_between(nodes, labels)
        msg = (f"graph is not connected: {ncomp} components with {sizes.tolist()} nodes; "
               "each component would fold as its own linkage")
        if not allow_components:
            raise LinkcadError(msg, source=source, item="edges",
                               fix=f"add an edge such as [{a}, {b}] (closest nodes of two "
                                   "components) or pass --allow-components")
        warn(msg, source)
    if graph.symmetry is not None and not np.linalg.norm(graph.symmetry["normal"]) > 0:
        raise LinkcadError("normal must be non-zero", source=source, item="symmetry",
                           fix=GRAPH_FIX)
    out = replace(graph, nodes=nodes.copy())
    if mesh is not None:
        from linkcad.surface.mesh import project

        tol = 0.02 * scale if surface_tol is None else surface_tol
        closest, dist, _ = project(mesh, nodes)
        far = np.flatnonzero(dist > tol)
        if len(far):
            i = int(far[0])
            raise LinkcadError(
                f"{dist[i]:.3g} mm from the surface (tolerance {tol:.3g} mm; "
                f"{len(far)} node(s) off the surface)", source=source, item=f"nodes[{i}]",
                fix="move the node onto the surface, check the mesh/size, or raise --surface-tol")
        # within 0.1% of the size a node is on the surface (mesh faceting):
        # left exactly where it is, so analytic node sets keep their symmetry
        moved = np.flatnonzero(dist > ON_SURFACE * scale)
        if len(moved):
            warn(f"projected {len(moved)} node(s) onto the surface (largest move "
                 f"{dist[moved].max():.3g} mm, nodes {moved[:8].tolist()}"
                 f"{'...' if len(moved) > 8 else ''})", source)
        out.nodes[moved] = closest[moved]
    return out


def _closest_between(nodes, labels):
    """Closest pair of nodes (a, b) with labels[a] == 0 and labels[b] != 0."""
    a_idx, b_idx = np.flatnonzero(labels == 0), np.flatnonzero(labels != 0)
    d = np.linalg.norm(nodes[a_idx, None] - nodes[None, b_idx], axis=2)
    ia, ib = np.unravel_index(d.argmin(), d.shape)
    return int(a_idx[ia]), int(b_idx[ib])


def read_graph(path):
    """Load ``graph.json``."""
    return LinkageGraph.from_dict(read_json(path), source=str(path))
