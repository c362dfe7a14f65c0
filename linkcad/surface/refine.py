"""Refining a mesh's long edges, so that vertex-based sampling sees the whole surface.

A CAD export tessellates a flat or ruled face with as few triangles as it can:
a cylinder's side is one ring of triangles as long as the cylinder, an
extruded outline's caps are fans from its corners. Farthest-point sampling
over the vertices (:func:`linkcad.graph.autograph.farthest_points`) can then only
place nodes at the ends. :func:`split_long_edges` bisects edges longer than a
length (each face's longest first, as in longest-edge bisection), keeping the
surface, its orientation and its watertightness, and the input's vertices at
their indices.
"""

import numpy as np


def split_long_edges(mesh, max_edge, max_faces=500_000):
    """A copy of ``mesh`` whose edges are all at most ``max_edge`` long.

    Each pass marks every face's longest edge when it is longer than ``max_edge``,
    puts a vertex at each marked edge's midpoint, shared by the two faces on it,
    and splits each face into 2, 3 or 4 (by how many of its edges are marked), so
    that no face gets a vertex on an edge it was not split at. Faces that are
    already fine are kept as they are, so a skinny triangle grows in proportion to
    its length over ``max_edge``, not its area.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    max_edge : float, mm
    max_faces : int
        Stop refining before the face count passes this (the result then has
        longer edges than asked).

    Returns
    -------
    trimesh.Trimesh
        The refined mesh (``mesh`` itself when no edge is too long); the first
        ``len(mesh.vertices)`` vertices are ``mesh``'s, the rest on its faces.
    """
    import trimesh

    V = np.asarray(mesh.vertices, float)
    F = np.asarray(mesh.faces, np.int64)
    if not len(F) or not float(max_edge) > 0:
        return mesh
    changed = False
    for _ in range(64):
        E = np.stack([F, np.roll(F, -1, axis=1)], axis=2)  # (f, 3, 2): edge k = (f[k], f[k+1])
        length = np.linalg.norm(V[E[:, :, 0]] - V[E[:, :, 1]], axis=2)
        worst = np.argmax(length, axis=1)
        long_face = length[np.arange(len(F)), worst] > max_edge
        if not long_face.any() or len(F) + 3 * int(long_face.sum()) > max_faces:
            break
        key = np.sort(E, axis=2)
        marked = key[long_face, worst[long_face]]
        marked, _ = np.unique(marked, axis=0, return_inverse=True)
        # each face's edges that are marked, and their midpoints' new indices
        flat = key.reshape(-1, 2)
        idx = _find_rows(marked, flat).reshape(len(F), 3)
        mid = len(V) + idx
        V = np.vstack([V, 0.5 * (V[marked[:, 0]] + V[marked[:, 1]])])
        F = _split_faces(F, np.where(idx >= 0, mid, -1))
        changed = True
    if not changed:
        return mesh
    return trimesh.Trimesh(V, F, process=False)


def _find_rows(table, rows):
    """(n,) index of each of ``rows`` ((n, 2) int) in the sorted unique ``table``, -1 where
    absent."""
    if not len(table):
        return -np.ones(len(rows), np.int64)
    base = int(max(table.max(), rows.max())) + 1
    t = table[:, 0] * base + table[:, 1]
    r = rows[:, 0] * base + rows[:, 1]
    at = np.searchsorted(t, r)
    at = np.minimum(at, len(t) - 1)
    return np.where(t[at] == r, at, -1)


def _split_faces(F, mid):
    """Faces ``F`` (f, 3) split at the midpoints ``mid`` (f, 3) of their edges (edge k
    from corner k to k+1; -1: not split), keeping the orientation."""
    count = (mid >= 0).sum(axis=1)
    out = [F[count == 0]]
    for n in (1, 2):
        sel = np.flatnonzero(count == n)
        if not len(sel):
            continue
        # rotate each face so that its split edges come first (edge 0, then edge 1)
        m = mid[sel] >= 0
        if n == 1:
            r = np.argmax(m, axis=1)
        else:
            r = (np.argmin(m, axis=1) + 1) % 3  # the edge after the unsplit one
        k = (r[:, None] + np.arange(3)[None, :]) % 3
        f = np.take_along_axis(F[sel], k, axis=1)
        md = np.take_along_axis(mid[sel], k, axis=1)
        a, b, c, m0, m1 = f[:, 0], f[:, 1], f[:, 2], md[:, 0], md[:, 1]
        if n == 1:
            out += [np.c_[a, m0, c], np.c_[m0, b, c]]
        else:
            out += [np.c_[m0, b, m1], np.c_[a, m0, m1], np.c_[a, m1, c]]
    sel = count == 3
    if sel.any():
        a, b, c = F[sel].T
        m0, m1, m2 = mid[sel].T
        out += [np.c_[a, m0, m2], np.c_[m0, b, m1], np.c_[m2, m1, c], np.c_[m0, m1, m2]]
    return np.concatenate(out).astype(np.int64)
