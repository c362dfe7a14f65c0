"""Mirror symmetry of a graph (``symmetry`` in ``graph.json``: a plane's point and normal).

The optimiser moves a node and its mirror image together, and the editor
mirrors every edit; both pair the nodes with :func:`mirror_map`.
"""

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.surface.mesh import project


def mirror_points(points, plane):
    """Mirror images of points, (n, 3) float, mm, under plane (point, unit normal)."""
    o, nrm = plane
    points = np.asarray(points, float)
    return points - 2 * ((points - o) @ nrm)[..., None] * nrm


def detect_symmetry(mesh, nodes, tol=0.005):
    """A mirror plane through the mesh's centre that fits the mesh and the nodes, or None.

    The prepared mesh is centred at its bounding box, so its symmetry planes
    (if any) pass through the origin; the three coordinate planes are tried.

    Returns
    -------
    dict or None
        ``{"point": (3,), "normal": (3,)}`` as in ``graph.json``.
    """
    size = float(mesh.extents.max())
    rng = np.random.default_rng(0)
    verts = mesh.vertices[rng.choice(len(mesh.vertices), min(400, len(mesh.vertices)),
                                     replace=False)]
    for axis in range(3):
        nrm = np.eye(3)[axis]
        plane = (np.zeros(3), nrm)
        if project(mesh, mirror_points(verts, plane))[1].max() > tol * size:
            continue
        if mirror_map(nodes, plane, size) is None:
            continue
        return {"point": [0.0, 0.0, 0.0], "normal": nrm.tolist()}
    return None


def plane_of(symmetry):
    """(point, unit normal) of a graph's ``symmetry`` entry, or None."""
    if symmetry is None:
        return None
    nrm = np.asarray(symmetry["normal"], float)
    return np.asarray(symmetry["point"], float), nrm / np.linalg.norm(nrm)


def mirror_pairing(nodes, plane, size, tol=1e-3):
    """Each node's nearest mirror image and the nodes farther than ``tol x size`` from theirs.

    Returns
    -------
    index : (n,) int
        Index of the node nearest each node's mirror image (itself on the plane).
    unmatched : (k,) int
        Nodes with no image within the tolerance.
    involution : bool
        Whether the pairing is its own inverse (every pair mutual).
    """
    nodes = np.asarray(nodes, float)
    m = mirror_points(nodes, plane)
    d = np.linalg.norm(m[:, None] - nodes[None], axis=-1)
    idx = d.argmin(axis=1)
    unmatched = np.flatnonzero(d[np.arange(len(nodes)), idx] > tol * size)
    return idx, unmatched, bool((idx[idx] == np.arange(len(nodes))).all())


def mirror_map(nodes, plane, size, tol=1e-3):
    """Index of each node's mirror image (itself on the plane), or None if some has none."""
    if not len(nodes):
        return np.zeros(0, int)
    idx, unmatched, involution = mirror_pairing(nodes, plane, size, tol)
    return idx if not len(unmatched) and involution else None


def require_mirror_map(nodes, plane, size):
    """:func:`mirror_map` of a graph that must be symmetric (None without a plane).

    Raises
    ------
    LinkcadError
        Naming the first node without a mirror image.
    """
    if plane is None:
        return None
    idx, unmatched, involution = mirror_pairing(nodes, plane, size)
    if len(unmatched) or not involution:
        raise LinkcadError(f"node {int(unmatched[0]) if len(unmatched) else 0} has no mirror "
                           "image under the symmetry plane", item="symmetry",
                           fix="make the graph symmetric or remove 'symmetry'")
    return idx
