"""Shapes made here for ``linkcad bench kit --meshes``, of the kinds users bring that
``../shared/meshes`` lacks: CAD tessellations (long thin triangles, fan caps), a flat
shape and a character of fused primitives. Written as OBJ files, as a user's would be.
"""

from pathlib import Path

import numpy as np


def _balls(specs, segments=48):
    """The union of scaled spheres, ``(centre, radius, (sx, sy, sz))`` each, as trimesh."""
    import manifold3d as m3

    solid = None
    for c, r, s in specs:
        ball = m3.Manifold.sphere(1.0, segments).scale(tuple(np.asarray(s, float) * r))
        ball = ball.translate(tuple(c))
        solid = ball if solid is None else solid + ball
    return _trimesh(solid)


def _trimesh(solid):
    import trimesh

    m = solid.to_mesh()
    return trimesh.Trimesh(np.asarray(m.vert_properties)[:, :3], np.asarray(m.tri_verts))


def _star(points=5, inner=0.45, height=0.4):
    import manifold3d as m3

    a = np.linspace(0.0, 2 * np.pi, 2 * points + 1)[:-1]
    r = np.where(np.arange(2 * points) % 2 == 0, 1.0, inner)
    outline = np.c_[r * np.cos(a), r * np.sin(a)].tolist()
    return _trimesh(m3.Manifold.extrude(m3.CrossSection([outline]), height))


def made_shapes():
    """{name: trimesh.Trimesh}: ``capsule`` (5:1, one ring of triangles along its side),
    ``star`` (a five-point outline extruded: 36 triangles), ``leaf`` (a 10:6:1
    ellipsoid), ``teddy`` (fused ellipsoids: body, head, ears, snout, arms, legs)."""
    import trimesh

    teddy = [((0, 0, 0), 1, (1, 0.85, 1.2)), ((0, 0, 1.6), 0.7, (1, 1, 1)),
             ((0.45, 0, 2.15), 0.25, (1, 1, 1)), ((-0.45, 0, 2.15), 0.25, (1, 1, 1)),
             ((0.9, 0, 0.4), 0.3, (1.6, 1, 1)), ((-0.9, 0, 0.4), 0.3, (1.6, 1, 1)),
             ((0.45, 0.1, -1.1), 0.35, (1, 1, 1.4)), ((-0.45, 0.1, -1.1), 0.35, (1, 1, 1.4)),
             ((0, -0.6, 1.45), 0.25, (1, 1, 1))]
    return {"capsule": trimesh.creation.capsule(height=8, radius=1, count=[32, 32]),
            "star": _star(),
            "leaf": _balls([((0, 0, 0), 1, (1, 0.6, 0.12))], 32),
            "teddy": _balls(teddy)}


def write_made_shapes(folder):
    """[(name, path)] of :func:`made_shapes` written to ``folder`` as ``made-NAME.obj``."""
    folder = Path(folder)
    out = []
    for name, mesh in made_shapes().items():
        path = folder / f"made-{name}.obj"
        mesh.export(path)
        out.append((f"made-{name}", str(path)))
    return out
