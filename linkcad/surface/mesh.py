"""Input surfaces: loading, repair, scaling, and surface queries.

A prepared mesh is centred (bounding-box centre at the origin) and scaled so
that its longest bounding-box side equals ``size`` mm; graph coordinates refer
to that frame.
"""

from pathlib import Path

import numpy as np

from linkcad.errors import LinkcadError, warn

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")
FLAT = 1e-3  # a bounding box thinner than this x its longest side has no volume


def load_mesh(path):
    """Read a mesh file with trimesh, as one :class:`trimesh.Trimesh`.

    Raises
    ------
    LinkcadError
        Missing file, unsupported format, unreadable or empty content.
    """
    import trimesh

    path = Path(path)
    if path.is_dir():
        raise LinkcadError("is a folder, not a mesh file", source=str(path),
                           fix=f"give one of the mesh files in it ({', '.join(MESH_SUFFIXES)})")
    if not path.is_file():
        raise LinkcadError("file not found", source=str(path),
                           fix="give a mesh file path or a built-in shape (linkcad shapes)")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise LinkcadError(f"unsupported mesh format {path.suffix!r}", source=str(path),
                           fix=f"convert to one of {', '.join(MESH_SUFFIXES)}")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise LinkcadError(f"cannot read mesh ({type(exc).__name__}: {exc})",
                           source=str(path),
                           fix="re-export it from the modelling program; the file is "
                               "incomplete or not the format its name says") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise LinkcadError("mesh has no triangles", source=str(path),
                           fix="export the surface as triangles")
    return loaded


#: A mesh of separate surfaces keeps its largest when that has this share of the area (a
#: character's loose eyes or a tail modelled apart); else it is refused, naming the parts.
KEEP_SHARE = 0.95


#: mm: the largest model size (100 m). A kit's parts must fit a print plate long before it;
#: far past it the thick-part search's bisection works below the coordinates' rounding (a
#: 1e9 mm sphere's design ran for an hour in one compiled sweep, deaf to Ctrl-C)
MAX_SIZE = 1e5


def prepare_mesh(mesh, size=200.0, source="mesh", max_faces=None):
    """Repair, centre and scale a mesh; warn about every repair.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    size : float, mm
        Target length of the longest bounding-box side.
    source : str
        Name used in messages (usually the file path).
    max_faces : int or None
        Decimate (quadric) to at most this many faces.

    Returns
    -------
    mesh : trimesh.Trimesh
        A repaired copy, centred and scaled.
    """
    import trimesh

    if not (np.isfinite(size) and 0 < size <= MAX_SIZE):
        raise LinkcadError(f"must be a finite size > 0 and <= {MAX_SIZE:g} mm, got {size:g}",
                           item="--size", source=source,
                           fix="give the model's longest side in mm (a maker's kit: 200-2000)")
    mesh = trimesh.Trimesh(np.asarray(mesh.vertices, float), np.asarray(mesh.faces),
                           process=False)
    if len(mesh.faces) == 0:
        raise LinkcadError("mesh is empty", source=source,
                           fix="export the surface as triangles")
    bad = ~np.isfinite(mesh.vertices).all(axis=1)
    if bad.any():
        raise LinkcadError(f"{int(bad.sum())} of {len(bad)} vertices have NaN or infinite "
                           "coordinates", source=source, fix="repair or re-export the mesh")
    n0 = len(mesh.faces)
    mesh.merge_vertices()
    keep = mesh.nondegenerate_faces(height=1e-12 * max(mesh.scale, 1e-300))
    if not keep.all():
        mesh.update_faces(keep)
        warn(f"removed {int((~keep).sum())} degenerate (zero-area) faces", source)
    uniq = mesh.unique_faces()
    if uniq.sum() < len(mesh.faces):
        warn(f"removed {len(mesh.faces) - int(uniq.sum())} duplicate faces", source)
        mesh.update_faces(uniq)
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise LinkcadError(f"all {n0} faces are degenerate", source=source,
                           fix="re-export the surface with its real coordinates (every "
                               "triangle has zero area)")
    parts = mesh.split(only_watertight=False)
    if len(parts) > 1 and all(p.is_watertight for p in parts):
        mesh, parts = _joined(mesh, parts, source)
    if len(parts) > 1:
        areas = np.array([p.area for p in parts])
        big = int(areas.argmax())
        if areas[big] >= KEEP_SHARE * areas.sum():
            warn(f"mesh has {len(parts)} separate surfaces; kept the largest "
                 f"({areas[big] / areas.sum():.1%} of the area), dropped the "
                 f"{len(parts) - 1} small ones", source)
            mesh = parts[big]
        else:
            share = ", ".join(f"{a / areas.sum():.0%}" for a in sorted(areas)[::-1][:5])
            raise LinkcadError(
                f"mesh is not one connected surface: {len(parts)} parts with area "
                f"shares {share}", source=source,
                fix="join the parts into one surface or export them separately")
    if max_faces and len(mesh.faces) > max_faces:
        mesh = mesh.simplify_quadric_decimation(face_count=int(max_faces))
    lo, hi = mesh.bounds
    extent = float((hi - lo).max())
    if not extent > 0:
        raise LinkcadError("mesh has zero extent", source=source,
                           fix="re-export the surface with its real coordinates (all its "
                               "vertices are one point)")
    if float((hi - lo).min()) < FLAT * extent:
        dims = " x ".join(f"{x * size / extent:.3g}" for x in hi - lo)
        raise LinkcadError(f"mesh is flat ({dims} mm at --size {size:g}): a deployable linkage "
                           "needs a shape with volume", source=source,
                           fix="give a closed surface (an object, not a sheet or a face)")
    mesh = orient(mesh, source)
    offset, scale = -(lo + hi) / 2, size / extent
    mesh.apply_translation(offset)
    mesh.apply_scale(scale)
    # x_prepared = (x_input + offset) * scale, for points given in input units
    mesh.metadata["linkcad_transform"] = {"offset": offset.tolist(), "scale": float(scale)}
    return mesh


def _joined(mesh, parts, source):
    """(mesh, parts): closed surfaces that overlap or touch (a character's limbs modelled
    as shells through its body) replaced by their union (manifold3d), with a word; the
    mesh as it was where no two meet."""
    import manifold3d as m3

    solids = []
    for p in parts:
        p = p.copy()
        if p.volume < 0:
            p.invert()
        s = manifold_of(p)
        if s.status() != m3.Error.NoError or s.is_empty():
            return mesh, parts  # not a clean closed shell: say so below as before
        solids.append(s)
    union = m3.Manifold.batch_boolean(solids, m3.OpType.Add)
    pieces = union.decompose()
    if len(pieces) == len(parts):
        return mesh, parts
    joined = trimesh_of(union)
    joined.merge_vertices()
    joined.update_faces(joined.nondegenerate_faces(height=1e-12 * max(joined.scale, 1e-300)))
    joined.remove_unreferenced_vertices()
    warn(f"joined {len(parts)} overlapping closed surfaces into {len(pieces)} (their union)",
         source)
    return joined, joined.split(only_watertight=False)


def manifold_of(mesh):
    """A :class:`manifold3d.Manifold` of a trimesh (float64; check its ``status()``)."""
    import manifold3d as m3

    return m3.Manifold(m3.Mesh64(np.ascontiguousarray(mesh.vertices, dtype=np.float64),
                                 np.ascontiguousarray(mesh.faces, dtype=np.uint64)))


def trimesh_of(manifold):
    """The :class:`trimesh.Trimesh` of a manifold, mm, unprocessed."""
    import trimesh

    out = manifold.to_mesh64()
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3],
                           np.asarray(out.tri_verts, dtype=np.int64), process=False)


def orient(mesh, source="mesh"):
    """Close small holes, make the winding consistent and the normals point out (the
    mesh, a new one if flipped); warn about each (tracks follow the outward normals: inward ones would fold the
    linkage inside out)."""
    import trimesh

    if not mesh.is_watertight:
        holes = _boundary_loops(mesh)
        trimesh.repair.fill_holes(mesh)
        left = _boundary_loops(mesh)
        if left < holes:
            warn(f"filled {holes - left} of {holes} holes in the surface", source)
        if left:
            warn(f"the surface is open ({left} holes left): nodes near the rims may get "
                 "poor normals; close the mesh for the best kit", source)
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        warn("faces were wound inconsistently; made them consistent", source)
    c = mesh.vertices.mean(axis=0)
    outward = float(np.sum(mesh.area_faces * np.einsum(
        "ij,ij->i", mesh.triangles_center - c, mesh.face_normals)))
    if mesh.is_watertight:
        outward = float(mesh.volume)
    if outward < 0:  # a fresh mesh: trimesh's invert() can keep stale cached normals
        mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[:, ::-1], process=False)
        warn("the normals pointed inward; flipped them", source)
    return mesh


def _boundary_loops(mesh):
    """How many closed loops of boundary edges (holes) the surface has."""
    import trimesh

    edges = mesh.edges_sorted
    g = trimesh.grouping.group_rows(edges, require_count=1)
    if not len(g):
        return 0
    boundary = edges[g]
    return len(trimesh.graph.connected_components(boundary, min_len=1))


def project(mesh, points):
    """Closest points on the surface.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    points : (n, 3) float, mm

    Returns
    -------
    closest : (n, 3) float, mm
    distance : (n,) float, mm
    face : (n,) int
    """
    import trimesh

    points = np.atleast_2d(np.asarray(points, float))
    closest, distance, face = trimesh.proximity.closest_point(mesh, points)
    return np.asarray(closest), np.asarray(distance), np.asarray(face)


def surface_normals(mesh, points):
    """Outward surface normals at points on (or near) the surface.

    Phong normals: angle-weighted vertex normals (exact pseudo-normals at
    sharp corners and edges, e.g. radial at a cube corner) interpolated
    barycentrically over the closest face.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    points : (n, 3) float, mm

    Returns
    -------
    normals : (n, 3) float, unit
    """
    import trimesh

    points = np.atleast_2d(np.asarray(points, float))
    vn = mesh.metadata.get("linkcad_vertex_normals")
    if vn is None or len(vn) != len(mesh.vertices):
        vn = trimesh.geometry.weighted_vertex_normals(
            len(mesh.vertices), mesh.faces, mesh.face_normals, mesh.face_angles)
        mesh.metadata["linkcad_vertex_normals"] = vn
    closest, _, face = project(mesh, points)
    bary = trimesh.triangles.points_to_barycentric(mesh.triangles[face], closest)
    out = np.einsum("nk,nkj->nj", bary, vn[mesh.faces[face]])
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    bad = norm[:, 0] < 1e-12
    out[bad] = mesh.face_normals[face[bad]]
    norm[bad] = 1.0
    return out / norm
