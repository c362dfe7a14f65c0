"""Geometric saliency of surface points: multi-scale mesh saliency.

Lee, Varshney and Jacobs, "Mesh Saliency" (SIGGRAPH 2005): the mean
curvature, Gaussian-weighted at scale sigma, minus the same at 2 sigma,
taken at sigma = 2, 3, 4, 5, 6 epsilon (epsilon = 0.3% of the bounding-box
diagonal), each scale normalised to [0, 1] and the scales summed. We drop
the paper's local-maxima suppression step (it sharpens the map for
display; we only need a ranking of the graph nodes). The annealer lets
salient nodes (tips, ridges, the bunny's ears) move less than flat ones, as
the paper does with Schelling points.
"""

import numpy as np


def mean_curvature(mesh):
    """Unsigned mean curvature per vertex from the cotangent Laplacian, 1/mm.

    Parameters
    ----------
    mesh : trimesh.Trimesh

    Returns
    -------
    H : (n,) float, 1/mm
        ``|Delta x| / 2`` with Delta the cotangent Laplacian over the
        barycentric vertex area.
    """
    from scipy.sparse import coo_matrix

    V, F = mesh.vertices, mesh.faces
    rows, cols, w = [], [], []
    for k in range(3):
        a, b, c = F[:, k], F[:, (k + 1) % 3], F[:, (k + 2) % 3]
        u, v = V[b] - V[a], V[c] - V[a]
        cot = np.einsum("ij,ij->i", u, v) / np.maximum(np.linalg.norm(np.cross(u, v), axis=1),
                                                       1e-300)
        rows += [b, c]
        cols += [c, b]
        w += [0.5 * cot, 0.5 * cot]
    n = len(V)
    W = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(n, n)).tocsr()
    lap = W @ V - np.asarray(W.sum(axis=1)) * V
    area = np.zeros(n)
    np.add.at(area, F.ravel(), np.repeat(mesh.area_faces / 3.0, 3))
    return 0.5 * np.linalg.norm(lap, axis=1) / np.maximum(area, 1e-300)


def vertex_saliency(mesh, scales=(2, 3, 4, 5, 6), epsilon=0.003):
    """Multi-scale saliency per vertex in [0, 1] (module docstring).

    Parameters
    ----------
    mesh : trimesh.Trimesh
    scales : sequence of float
        Multiples of ``epsilon x diagonal``.

    Returns
    -------
    s : (n,) float
    """
    from scipy.spatial import cKDTree

    H = mean_curvature(mesh)
    H = np.minimum(H, np.percentile(H, 99))  # a few sliver triangles must not dominate
    V = mesh.vertices
    eps = epsilon * float(np.linalg.norm(mesh.extents))
    tree = cKDTree(V)
    total = np.zeros(len(V))
    for k in scales:
        sigma = k * eps
        D = tree.sparse_distance_matrix(tree, 4 * sigma, output_type="coo_matrix")
        # the diagonal (distance 0) is absent from the sparse result; add it
        r = np.r_[D.row, np.arange(len(V))]
        c = np.r_[D.col, np.arange(len(V))]
        d = np.r_[D.data, np.zeros(len(V))]
        g = []
        for s in (sigma, 2 * sigma):
            w = np.exp(-d * d / (2 * s * s)) * (d <= 2 * s)
            num = np.bincount(r, w * H[c], len(V))
            den = np.bincount(r, w, len(V))
            g.append(num / den)
        S = np.abs(g[0] - g[1])
        span = np.ptp(S)
        total += (S - S.min()) / span if span > 0 else 0.0
    span = np.ptp(total)
    return (total - total.min()) / span if span > 0 else np.zeros(len(V))


def point_saliency(mesh, points):
    """Saliency at surface points (nearest vertex), (k,) float in [0, 1]."""
    cache = mesh.metadata.setdefault("linkcad_cache", {})
    if "saliency" not in cache:
        cache["saliency"] = vertex_saliency(mesh)
    _, idx = mesh.kdtree.query(np.asarray(points, float))
    return cache["saliency"][idx]
