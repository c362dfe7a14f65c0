"""Thickening a surface whose limbs are thinner than the hardware can fold.

A track runs through the shape's thickness (paper 4.2), so a limb a few
joints across gives scissor units whose arms the joints block, or that
barely fold: the octopus's 15 mm arms at 400 mm need a 1,000 mm kit with M3.
Offsetting the surface outwards by ``r`` (the Minkowski sum with a ball,
manifold3d: the morphological dilation, watertight by construction) keeps
the shape's outline and gives every limb ``2 r`` more, so the kit at the size
the user asked for resembles the shape with fuller limbs.

The offset is taken on the mesh scaled to ``size - 2 r`` and the result is
prepared at ``size`` (:func:`linkcad.surface.mesh.prepare_mesh`), so the kit
keeps the asked size and the limbs gain close to ``2 r``. ``graph.json``
records ``thicken`` (mm) so that later stages rebuild the same surface, and the
design stage keeps the surface beside it (``RUN/thickened.npz``, :data:`KEPT_FILE`)
so that a later command reads it instead of offsetting again (7-12 s).
"""

import hashlib
import warnings
from pathlib import Path

import numpy as np

from linkcad.errors import LinkcadError, LinkcadWarning
from linkcad.machine import in_child

#: The input's faces are reduced to this many before the offset: the Minkowski sum of
#: a non-convex mesh costs in proportion to its face count (1,758 faces: about 7 s).
MAX_FACES = 2000
#: Segments round the ball's diameter.
SEGMENTS = 24
#: Offsets remembered per process (``build`` loads the surface once per stage; each is
#: 7-12 s to offset).
REMEMBERED = 4
_OFFSETS = {}


def offset_surface(mesh, radius, max_faces=MAX_FACES, segments=SEGMENTS, source="mesh"):
    """The surface offset outwards by ``radius``: the Minkowski sum with a ball.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Closed (watertight) surface, mm.
    radius : float, mm
    max_faces : int
        Quadric decimation to this many faces first (the offset smooths what it
        removes: detail under ``radius`` disappears anyway).

    Returns
    -------
    trimesh.Trimesh
        Watertight, mm.

    Raises
    ------
    LinkcadError
        When the surface is not closed (an open surface has no inside to offset).
    """
    import manifold3d as m3
    import trimesh

    from linkcad.surface.mesh import manifold_of

    if not radius > 0:
        raise LinkcadError(f"the offset must be positive, got {radius}", item="--thicken",
                           fix="give an offset in mm such as 10, or --thicken 0 for none")
    m = mesh
    if len(m.faces) > max_faces:
        m = m.simplify_quadric_decimation(face_count=max_faces)
    solid = manifold_of(m)
    if solid.status() != m3.Error.NoError or solid.is_empty():
        raise LinkcadError(f"cannot thicken an open or self-intersecting surface "
                           f"({solid.status().name})", source=source, item="--thicken",
                           fix="close the mesh (e.g. MeshLab's Close Holes), or --thicken 0")
    v, f = in_child(minkowski, np.asarray(m.vertices, float), np.asarray(m.faces, np.int64),
                    float(radius), int(segments))
    return trimesh.Trimesh(v, f, process=False)


def minkowski(vertices, faces, radius, segments):
    """The closed mesh's Minkowski sum with a ball of ``radius`` (``segments`` around),
    as arrays: what :func:`offset_surface` runs in a child process, which an interrupt
    can end (manifold3d holds the GIL for the whole sum)."""
    import manifold3d as m3
    import trimesh

    from linkcad.surface.mesh import manifold_of, trimesh_of

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    out = trimesh_of(manifold_of(mesh).minkowski_sum(m3.Manifold.sphere(radius, segments)))
    return np.asarray(out.vertices, float), np.asarray(out.faces, np.int64)


def thickened(mesh, radius, source="mesh"):
    """A prepared mesh (centred, longest side ``size``) with its limbs ``2 radius`` fuller
    and the same size: scaled to ``size - 2 radius``, offset by ``radius`` and prepared
    again at ``size``.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Prepared (:func:`linkcad.surface.mesh.prepare_mesh`).
    radius : float, mm
        Below half the size.
    """
    from linkcad.surface.mesh import prepare_mesh

    size = float(np.ptp(mesh.vertices, axis=0).max())
    if not 0 < radius < size / 4:
        raise LinkcadError(f"the offset must be positive and under a quarter of the size "
                           f"({size / 4:.0f} mm), got {radius}", item="--thicken",
                           fix="give a smaller offset, or a larger --size")
    key = _key(mesh, radius)
    if key in _OFFSETS:
        return _OFFSETS[key].copy()
    small = mesh.copy()
    small.apply_scale((size - 2 * radius) / size)
    out = offset_surface(small, radius, source=source)
    with warnings.catch_warnings():  # the offset's slivers are ours to mend, not the user's
        warnings.simplefilter("ignore", LinkcadWarning)
        out = prepare_mesh(out, size=size, source=f"{source} (thickened {radius:g} mm)")
    if not out.is_watertight:
        raise LinkcadError(f"the surface offset by {radius:g} mm is not closed",
                           source=source, item="--thicken",
                           fix="report this with the mesh, or give --thicken 0")
    while len(_OFFSETS) >= REMEMBERED:
        _OFFSETS.pop(next(iter(_OFFSETS)))
    _OFFSETS[key] = out.copy()
    return out


#: The offset surface a run keeps beside its graph.json: numpy's npz of ``vertices`` (n, 3)
#: float mm, ``faces`` (m, 3) int and ``key`` (:func:`surface_key`); any other key is
#: another surface, and the file may be deleted (the surface is then offset again).
KEPT_FILE = "thickened.npz"


def surface_key(path, size, radius):
    """What a run's offset surface depends on: the mesh file's bytes, the size and the
    offset (mm), and the linkcad that offset it; a hex string."""
    from linkcad import __version__

    h = hashlib.sha1(Path(path).read_bytes())
    h.update(f"|{float(size)!r}|{float(radius)!r}|{__version__}".encode())
    return h.hexdigest()


def write_kept(path, mesh, key):
    """Write :data:`KEPT_FILE` (the exact arrays: float64) to ``path``."""
    with open(path, "wb") as fh:  # (a file object: np.savez adds no suffix to it)
        np.savez(fh, vertices=np.asarray(mesh.vertices, float),
                 faces=np.asarray(mesh.faces, np.int64), key=np.array(key))


def read_kept(folder, key):
    """The surface a run kept (:data:`KEPT_FILE` in ``folder``) when it has ``key``, else
    None (absent, unreadable or another surface's)."""
    import trimesh

    path = Path(folder) / KEPT_FILE
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != key:
                return None
            v, f = np.asarray(z["vertices"], float), np.asarray(z["faces"], np.int64)
    except (OSError, ValueError, KeyError):
        return None
    if v.ndim != 2 or v.shape[1:] != (3,) or f.ndim != 2 or f.shape[1:] != (3,) or \
            not len(f) or f.min() < 0 or f.max() >= len(v):
        return None
    mesh = trimesh.Trimesh(v, f, process=False)
    return mesh if mesh.is_watertight else None


def _key(mesh, radius):
    """What an offset depends on: the mesh's arrays, exactly, and the radius."""
    h = hashlib.sha1(np.ascontiguousarray(mesh.vertices, float).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, np.int64).tobytes())
    return h.hexdigest(), float(radius)
