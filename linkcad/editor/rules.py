"""The editor's rules (paper 4.3): what an edit may not do, and why it is refused.

An edit is refused (:class:`EditRefused`, with the reason) when it breaks the
valence limit, makes edges cross on the surface (:func:`crossing_pairs`),
puts an edge through the model, places nodes too near each other, gives
tracks that cannot be coplanar, or (with hardware) makes a node narrower than
its hubs can build (:func:`narrow_nodes`; the paper's dihedral threshold, 5.2).
"""

import numpy as np

from linkcad.collision.distance import segment_distance
from linkcad.errors import LinkcadError

MERGE = 0.01  # x model size: a new node nearer an existing one is refused


MAX_GAP = 0.25  # x edge length: an edge farther from the surface cuts through it (as autograph)


PLANE_TOL = 0.005  # x model size: a node this near the symmetry plane lies on it


class EditRefused(LinkcadError):
    """An edit that would break a rule; ``message`` is the reason shown to the user."""


def joins(edges, i, j):
    """(m,) bool: which rows of ``edges`` join nodes i and j (either order)."""
    return ((edges[:, 0] == i) & (edges[:, 1] == j)) | ((edges[:, 0] == j) & (edges[:, 1] == i))


def used_nodes(n, edges):
    """Nodes that carry an edge and the edges renumbered over them: ((k,) int, (m, 2) int)."""
    used = np.flatnonzero(np.bincount(edges.ravel(), minlength=n) > 0)
    remap = np.full(n, -1)
    remap[used] = np.arange(len(used))
    return used, remap[edges]


def crossing_pairs(points, edges, normals, new):
    """Indices into ``edges`` of the edges that cross the candidate ``new`` on the surface.

    Two edges without a shared node cross when their segments, seen along the
    mean surface normal of their four nodes, intersect, and they are near in
    space (closer than a quarter of the shorter): edges on the far side of a
    thin part never cross.

    Parameters
    ----------
    points : (n, 3) float, mm
    edges : (m, 2) int
    normals : (n, 3) float, unit
    new : (2,) int

    Returns
    -------
    (k,) int
    """
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    a, b = int(new[0]), int(new[1])
    keep = ~((edges == a) | (edges == b)).any(axis=1)
    idx = np.flatnonzero(keep)
    if not len(idx):
        return idx
    c, d = points[edges[idx, 0]], points[edges[idx, 1]]
    pa, pb = points[a], points[b]
    nrm = normals[a] + normals[b] + normals[edges[idx, 0]] + normals[edges[idx, 1]]
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)

    def side(p, q, r):  # orientation of r against p->q, seen along nrm
        return np.einsum("ij,ij->i", np.cross(q - p, r - p), nrm)

    s1, s2 = side(pa, pb, c), side(pa, pb, d)
    s3, s4 = side(c, d, pa), side(c, d, pb)
    hit = np.flatnonzero((s1 * s2 < 0) & (s3 * s4 < 0))
    near = segment_distance(pa, pb, c[hit], d[hit]) < 0.25 * np.minimum(
        np.linalg.norm(pb - pa), np.linalg.norm(d[hit] - c[hit], axis=1))
    return idx[hit[near]]


def narrow_nodes(points, edges, axes, limit):
    """Nodes whose edges leave within ``limit`` deg of each other around their track.

    A hub there cannot clear its units, not even staggered
    (:func:`linkcad.linkage.stagger.staggered_min_angle` is the hardware's limit), so
    no kit has that node.

    Parameters
    ----------
    points : (n, 3) float, mm
    edges : (m, 2) int
    axes : (n, 3) float
        Each node's track direction (:func:`linkcad.graph.tracks.expanding_directions`).
    limit : float, deg

    Returns
    -------
    dict int -> float
        Node -> its narrowest angle between edges, deg, for the nodes below ``limit``.
    """
    from linkcad.graph.autograph import crowded_pairs

    out = {}
    for x, y in crowded_pairs(points, edges, axes, limit):
        (a, b), (c, d) = edges[x], edges[y]
        node = ({int(a), int(b)} & {int(c), int(d)}).pop()
        u, v = (int(b) if a == node else int(a)), (int(d) if c == node else int(c))
        du, dv = (points[u] - points[node]), (points[v] - points[node])
        n = axes[node] / np.linalg.norm(axes[node])
        du, dv = du - (du @ n) * n, dv - (dv @ n) * n
        cos = du @ dv / max(np.linalg.norm(du) * np.linalg.norm(dv), 1e-300)
        ang = float(np.degrees(np.arccos(np.clip(cos, -1, 1))))
        out[node] = min(out.get(node, np.inf), ang)
    return out


def newly_narrow(old_nodes, old, nodes, new):
    """The narrowest node that an edit makes narrow or narrower, or None.

    ``old`` and ``new`` are :func:`narrow_nodes` of the graph before and after
    (a node already narrow may stay so while it does not narrow further). Nodes
    match by index when the edit keeps their number, else by position.
    """
    same = len(nodes) == len(old_nodes)
    if same:
        before = old
    else:
        before = {np.asarray(old_nodes[k], float).tobytes(): a for k, a in old.items()}
    for k, ang in sorted(new.items(), key=lambda kv: kv[1]):
        key = k if same else np.asarray(nodes[k], float).tobytes()
        if ang < before.get(key, np.inf) - 1e-6:
            return k
    return None
