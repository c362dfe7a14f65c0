"""Automatic linkage-graph proposal for any mesh (a starting point for users).

1. Nodes: farthest-point sampling in geodesic distance over the mesh
   vertices (Dijkstra on the edge graph), started from the vertex farthest
   from the centroid; extremities (ears, tips, tentacles) come first. Edges
   longer than the node spacing are split first
   (:func:`linkcad.surface.refine.split_long_edges`), so that a coarse CAD
   tessellation does not keep the nodes off its long faces.
2. Candidate edges: pairs of nodes whose geodesic Voronoi regions touch (the
   intrinsic Delaunay dual), so edges follow the surface; a candidate whose
   straight segment leaves the surface by more than ``max_gap`` x its length
   (through the interior, or across a gap) is dropped.
3. Edges: a valence-limited spanning tree (Kruskal, shortest first; groups it leaves
   apart are joined by the dropped candidates that leave the surface least, up to
   ``BRIDGE_GAP`` x ``max_gap``), then the
   shortest remaining candidates while both valences allow, up to
   ``max_edge_ratio`` x nodes edges, so the coplanarity system stays
   underdetermined as in the paper.
4. If the tracks still cannot be made coplanar, the worst non-bridge edge is
   dropped and the solve repeated.
5. Two edges that leave a node within ``min_angle`` of each other (around the
   node's track) would put their scissor units in one plane on one side: the
   bars meet as soon as the linkage folds. Extra edges that would do so are
   not added, and after the tracks are solved the longer edge of any such
   pair is dropped (when it is not a bridge).
"""

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.graph.model import LinkageGraph

DEFAULT_NODES = 30  # the paper's graphs have 27-71 nodes


def _edge_matrix(mesh):
    from scipy.sparse import coo_matrix

    e = mesh.edges_unique
    w = mesh.edges_unique_length
    n = len(mesh.vertices)
    a = coo_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                   shape=(n, n))
    return a.tocsr()


def farthest_points(mesh, k, adjacency=None, start=None):
    """Vertex indices of k geodesic farthest points, (k,) int.

    ``start`` is the first vertex; default the one farthest from the centroid.
    """
    from scipy.sparse.csgraph import dijkstra

    adjacency = _edge_matrix(mesh) if adjacency is None else adjacency
    verts = mesh.vertices
    first = int(np.argmax(np.linalg.norm(verts - verts.mean(axis=0), axis=1))) \
        if start is None else int(start)
    chosen = [first]
    dist = dijkstra(adjacency, indices=first)
    for _ in range(k - 1):
        nxt = int(np.argmax(dist))
        if not np.isfinite(dist[nxt]) or dist[nxt] <= 0:
            break
        chosen.append(nxt)
        dist = np.minimum(dist, dijkstra(adjacency, indices=nxt))
    return np.array(chosen)


def propose_graph(mesh, nodes=None, max_valence=4, max_edge_ratio=1.8, max_gap=0.25,
                  tries=8, min_angle=None):
    """Propose a connected graph on a prepared mesh.

    Without ``nodes``, start from ``DEFAULT_NODES`` (paper-sized) and grow by
    25% while the nodes cannot be connected under the valence limit (thin
    limbs need nodes along them). See :func:`graph_with_nodes`.
    """
    if nodes is not None:
        return graph_with_nodes(mesh, nodes, max_valence, max_edge_ratio, max_gap,
                                min_angle=min_angle)
    k, last = DEFAULT_NODES, None
    for _ in range(tries):
        try:
            return graph_with_nodes(mesh, k, max_valence,
                                    max_edge_ratio, max_gap, min_angle=min_angle)
        except LinkcadError as exc:
            last, k = exc, int(np.ceil(k * 1.25))
    raise last


#: Farthest-point sampling picks vertices: edges longer than this many times the node
#: spacing (``sqrt(area / nodes)``) are split first (a CAD cylinder's side is one ring of
#: triangles end to end, on which the nodes could only go to the ends).
SPACING_EDGE = 1.0

#: A pair whose segment leaves the surface up to this many times ``max_gap`` may join
#: groups of nodes the other pairs leave apart.
BRIDGE_GAP = 2.0
MIN_ANGLE = 15.0  # deg, like the optimiser's smallest dihedral angle


def _azimuth(points, axes, a, b):
    """Unit direction from node a to b across the axis at a, (3,)."""
    d = points[b] - points[a]
    d = d - (d @ axes[a]) * axes[a]
    return d / max(np.linalg.norm(d), 1e-300)


def crowded_pairs(points, edges, axes, min_angle=None):
    """Edge pairs (i, j) that leave a common node within ``min_angle`` deg (default
    :data:`MIN_ANGLE`) of each other."""
    min_angle = MIN_ANGLE if min_angle is None else min_angle
    out = []
    cos = np.cos(np.radians(min_angle))
    at = {}
    for k, (a, b) in enumerate(edges):
        at.setdefault(int(a), []).append((k, int(b)))
        at.setdefault(int(b), []).append((k, int(a)))
    for node, inc in at.items():
        dirs = [(k, _azimuth(points, axes, node, other)) for k, other in inc]
        for x in range(len(dirs)):
            for y in range(x + 1, len(dirs)):
                if dirs[x][1] @ dirs[y][1] > cos:
                    out.append((dirs[x][0], dirs[y][0]))
    return out


def graph_with_nodes(mesh, nodes, max_valence=4, max_edge_ratio=1.8, max_gap=0.25, start=None,
                     min_angle=None):
    """Propose a connected linkage graph with ``nodes`` nodes on a prepared mesh.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Prepared (scaled, one connected surface).
    nodes : int
        Number of nodes.
    max_valence : int
    max_edge_ratio : float
        At most this many edges per node.
    max_gap : float
        Largest distance of an edge's segment from the surface, as a fraction
        of its length.
    start : int or None
        First vertex of the farthest-point sampling (vary it for other graphs).

    Returns
    -------
    LinkageGraph
    """
    from scipy.sparse.csgraph import dijkstra

    from linkcad.graph.tracks import expanding_directions
    from linkcad.surface.mesh import project, surface_normals
    from linkcad.surface.refine import split_long_edges

    k = int(nodes)
    if k < 3:
        raise LinkcadError(f"need at least 3 nodes, got {k}", item="--nodes",
                           fix="give --nodes 3 or more, or leave it out to let the "
                               "hardware choose")
    shape = mesh  # projections and normals on the surface as given
    verts = mesh.vertices
    if start is None:  # (the input's own vertex, kept at its index by the refinement)
        start = int(np.argmax(np.linalg.norm(verts - verts.mean(axis=0), axis=1)))
    mesh = split_long_edges(mesh, SPACING_EDGE * np.sqrt(mesh.area / k))
    if k > len(mesh.vertices):
        raise LinkcadError(f"{k} nodes but the mesh has only {len(mesh.vertices)} vertices",
                           item="--nodes", fix="ask for fewer nodes")
    adj = _edge_matrix(mesh)
    seeds = farthest_points(mesh, k, adj, start)
    _, _, region = dijkstra(adj, indices=seeds, min_only=True, return_predecessors=True)
    label = np.full(len(mesh.vertices), -1)
    label[seeds] = np.arange(len(seeds))
    lookup = {int(s): i for i, s in enumerate(seeds)}
    label = np.array([lookup.get(int(r), -1) for r in region])
    e = mesh.edges_unique
    la, lb = label[e[:, 0]], label[e[:, 1]]
    touch = (la != lb) & (la >= 0) & (lb >= 0)
    pairs = np.unique(np.sort(np.column_stack([la[touch], lb[touch]]), axis=1), axis=0)
    pts = mesh.vertices[seeds]
    length = np.linalg.norm(pts[pairs[:, 0]] - pts[pairs[:, 1]], axis=1)
    t = np.linspace(0.1, 0.9, 9)
    seg = pts[pairs[:, 0], None] + t[None, :, None] * (pts[pairs[:, 1]] - pts[pairs[:, 0]])[:, None]
    gap = project(shape, seg.reshape(-1, 3))[1].reshape(len(pairs), -1).max(axis=1)
    ratio = gap / np.maximum(length, 1e-300)
    parent = list(range(k))

    def root(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    val = np.zeros(k, int)
    chosen = np.zeros(len(pairs), bool)
    ok = ratio <= max_gap
    # valence-limited Kruskal, shortest first; then, to join groups the surface does not
    # (a limb whose straight edges leave it), the pairs that leave it least
    nodes_xyz = project(shape, pts)[0]
    normals = surface_normals(shape, nodes_xyz)
    order = np.flatnonzero(ok)[np.argsort(length[ok], kind="stable")]
    bridges = np.flatnonzero(~ok & (ratio <= BRIDGE_GAP * max_gap))
    for idx in np.r_[order, bridges[np.argsort(ratio[bridges], kind="stable")]].astype(int):
        a, b = pairs[idx]
        if val[a] < max_valence and val[b] < max_valence and root(a) != root(b):
            if not ok[idx] and _crowds(nodes_xyz, pairs, chosen, idx, normals, min_angle):
                continue  # a bridge may not make a node narrower than the hubs build
            parent[root(a)] = root(b)
            val[a] += 1
            val[b] += 1
            chosen[idx] = True
    roots = {root(x) for x in range(k)}
    if len(roots) > 1:
        raise LinkcadError(f"could not connect {k} nodes with valence <= {max_valence} "
                           f"({len(roots)} groups left)", item="--nodes",
                           fix="try another --nodes or raise --max-valence")
    limit = int(np.floor(max_edge_ratio * k))
    for idx in order:
        if chosen.sum() >= limit:
            break
        a, b = pairs[idx]
        if not chosen[idx] and val[a] < max_valence and val[b] < max_valence:
            if _crowds(nodes_xyz, pairs, chosen, idx, normals, min_angle):
                continue
            val[a] += 1
            val[b] += 1
            chosen[idx] = True
    edges = pairs[chosen]
    for _ in range(2 * len(edges)):
        try:
            n, _ = expanding_directions(nodes_xyz, edges, normals)
        except LinkcadError:
            edges = _drop_worst(nodes_xyz, edges, normals)
            continue
        crowded = crowded_pairs(nodes_xyz, edges, n, min_angle)
        rest = _drop_crowded(nodes_xyz, edges, crowded) if crowded else None
        if rest is None:
            break
        edges = rest
    return LinkageGraph(nodes_xyz, edges, meta={"generator": "linkcad.graph.autograph",
                                                "nodes_requested": k})


def _crowds(points, pairs, chosen, idx, normals, min_angle):
    """Whether adding candidate ``idx`` to the ``chosen`` pairs makes it leave a node
    within ``min_angle`` of another edge (:func:`crowded_pairs`)."""
    trial = pairs[chosen | (np.arange(len(pairs)) == idx)]
    new = int(np.flatnonzero(np.all(trial == pairs[idx], axis=1))[0])
    return any(new in p for p in crowded_pairs(points, trial, normals, min_angle))


def _drop_crowded(points, edges, crowded):
    """Drop the longer edge of the first crowded pair that is not a bridge (or None)."""
    length = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)
    for i, j in crowded:
        for idx in sorted((i, j), key=lambda e: -length[e]):
            rest = np.delete(edges, idx, axis=0)
            g = LinkageGraph(points, rest)
            if g.components().max() == 0 and (g.valence > 0).all():
                return rest
    return None


def _drop_worst(points, edges, normals):
    """Remove the non-bridge edge with the largest coplanarity residual."""
    from linkcad.graph.tracks import coplanarity_residuals

    r = np.abs(coplanarity_residuals(points, edges, normals / np.linalg.norm(
        normals, axis=1, keepdims=True)))
    for idx in np.argsort(-r):
        rest = np.delete(edges, idx, axis=0)
        g = LinkageGraph(points, rest)
        if g.components().max() == 0 and (g.valence > 0).all():
            return rest
    raise LinkcadError("cannot make the proposed graph's tracks coplanar", item="graph",
                       fix="draw the graph by hand (graph.json)")
