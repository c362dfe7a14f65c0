"""Built-in shapes, each a procedural mesh with its own linkage graph.

Every shape is also a gallery example (``linkcad design SHAPE``) that the
test suite runs end to end.

- ``cube``: the paper's fabricated CUBE, a node at each corner, an edge along
  each side (8 nodes, 12 edges).
- ``sphere``: Hoberman-like, the icosidodecahedron (30 nodes of valence 4,
  60 edges), as in Hoberman's sphere.
- ``ellipsoid``: the same graph on an ellipsoid with radii 1 : 0.85 : 0.7, so
  the tracks leave the surface normals to become coplanar.
- ``torus``: genus 1 like the paper's BOB, a 6 x 4 grid less three edges of
  the inner ring (24 nodes, 45 edges, 90 scissor units); finer grids need a
  model larger than 200 mm for M3 joints on the inner ring.

A shape may have other graphs (:data:`ALTERNATIVES`): the torus's other grids,
which ``design`` tries when its own graph's kit would not fold at the size asked
(:func:`linkcad.optimize.graphs.builtin_or_automatic`).
"""

from functools import partial

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.graph.model import LinkageGraph


def _icosidodecahedron():
    phi = (1 + 5 ** 0.5) / 2
    base = [(0.0, 0.0, phi), (0.5, phi / 2, phi * phi / 2)]
    even = [(0, 1, 2), (1, 2, 0), (2, 0, 1)]
    pts = set()
    for b in base:
        for perm in even:
            q = np.array([b[k] for k in perm])
            for signs in np.array(np.meshgrid(*[[-1, 1]] * 3)).T.reshape(-1, 3):
                pts.add(tuple(np.round(q * signs, 12)))
    pts = np.array(sorted(pts))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    i, j = np.nonzero(np.triu(np.isclose(d, 1.0)))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    return pts, np.column_stack([i, j])


def _cube():
    import trimesh

    mesh = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    mesh = mesh.subdivide_to_size(0.25)
    nodes = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    d = np.linalg.norm(nodes[:, None] - nodes[None], axis=2)
    i, j = np.nonzero(np.triu(np.isclose(d, 2.0)))
    return mesh, nodes, np.column_stack([i, j])


def _ellipsoid_like(radii):
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=4)
    mesh.apply_scale(radii)
    nodes, edges = _icosidodecahedron()
    return mesh, nodes * radii, edges


def torus_grid(major=1.0, minor=0.4, nu=6, nv=4):
    """A torus and a grid graph on it: ``nu`` nodes around, ``nv`` around the tube.

    Returns
    -------
    mesh : trimesh.Trimesh
        Unit-scale torus (``major``, ``minor`` radii).
    nodes : (nu nv, 3) float
    edges : (m, 2) int
        The grid, less every other edge of the innermost ring.
    """
    import trimesh

    mesh = trimesh.creation.torus(major_radius=major, minor_radius=minor,
                                  major_sections=120, minor_sections=60)
    u = 2 * np.pi * np.arange(nu) / nu
    v = 2 * np.pi * (np.arange(nv) + 0.5) / nv
    U, V = np.meshgrid(u, v, indexing="ij")
    R = major + minor * np.cos(V)
    nodes = np.stack([R * np.cos(U), R * np.sin(U), minor * np.sin(V)], -1).reshape(-1, 3)
    idx = np.arange(nu * nv).reshape(nu, nv)
    around = np.column_stack([idx.ravel(), np.roll(idx, -1, 0).ravel()])
    tube = np.column_stack([idx.ravel(), np.roll(idx, -1, 1).ravel()])
    # drop every other edge of the innermost ring (tube angle 225 deg): fewer
    # edges than twice the nodes, as in all of the paper's graphs, so the
    # coplanarity system keeps its solutions when nodes move
    inner = (np.arange(nu * nv) % nv == nv // 2) & (np.arange(nu * nv) // nv % 2 == 0)
    return mesh, nodes, np.vstack([around[~inner], tube])


SHAPES = {
    "cube": _cube,
    "sphere": lambda: _ellipsoid_like(np.array([1.0, 1.0, 1.0])),
    "ellipsoid": lambda: _ellipsoid_like(np.array([1.0, 0.85, 0.7])),
    "torus": torus_grid,
}


#: One line per shape, as ``linkcad shapes`` prints it.
DESCRIPTIONS = {
    "cube": "the paper's fabricated CUBE: a node per corner, an edge per side "
            "(8 nodes, 12 edges, 24 scissor units)",
    "sphere": "Hoberman-like: the icosidodecahedron on a sphere (30 nodes, 60 edges, "
              "120 units; about 400 mm with M3)",
    "ellipsoid": "the sphere's graph on an ellipsoid 1 : 0.85 : 0.7, so tracks leave the "
                 "surface normals to stay coplanar",
    "torus": "genus 1, like the paper's BOB: a 6 x 4 grid (24 nodes, 45 edges, 90 units)",
}


#: A built-in shape's other graphs: (around, across the tube) grids of the torus, finest
#: first. With M3 joints at 400 mm the 6 x 4 grid's parts meet already expanded, the
#: 7 x 3 grid's kit folds to 0.84 and the 8 x 4 grid's to 0.85.
ALTERNATIVES = {"torus": [(f"{nu} x {nv} grid", [nu, nv], partial(torus_grid, nu=nu, nv=nv))
                          for nu, nv in [(8, 4), (7, 4), (8, 3), (7, 3), (6, 3), (5, 4)]]}


def builtin_alternatives(name, size=200.0):
    """(label, graph) of each of a built-in shape's other graphs (:data:`ALTERNATIVES`:
    label, grid, builder of (mesh, nodes, edges)), on the same mesh as
    :func:`builtin_shape` at ``size``, mm."""
    out = []
    for label, grid, make in ALTERNATIVES.get(name, []):
        _, graph = prepared(*make(), size=size, source=name)
        graph.meta.update({"shape": name, "size": float(size), "grid": grid})
        out.append((f"the {name}'s {label}", graph))
    return out


def shape_names():
    """The built-in shapes' names, sorted."""
    return sorted(SHAPES)


def builtin_shape(name, size=200.0):
    """A built-in shape's prepared mesh and its graph, in mm.

    Parameters
    ----------
    name : str
        One of :func:`shape_names`.
    size : float, mm
        Longest bounding-box side.

    Returns
    -------
    mesh : trimesh.Trimesh
    graph : LinkageGraph
        Nodes on the analytic surface (within faceting of the mesh).
    """
    if name not in SHAPES:
        raise LinkcadError(f"unknown built-in shape {name!r}", item="shape",
                           fix=f"use one of {shape_names()} or a mesh file path")
    mesh, graph = prepared(*SHAPES[name](), size=size, source=name)
    graph.meta.update({"shape": name, "size": float(size)})
    return mesh, graph


def prepared(raw, nodes, edges, size=200.0, source="shape"):
    """Prepare a procedural mesh and carry its graph nodes into the same frame."""
    from linkcad.surface.mesh import prepare_mesh

    mesh = prepare_mesh(raw, size=size, source=source)
    tf = mesh.metadata["linkcad_transform"]
    return mesh, LinkageGraph((nodes + tf["offset"]) * tf["scale"], edges)
