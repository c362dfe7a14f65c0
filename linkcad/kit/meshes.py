"""The meshes of the kit's parts: watertight tessellations of the solids, and light
check meshes of the hardware, for the clearance check and the STLs.

The clearance check uses the printed parts' solids without engraving
(engraving only removes material, so the check is conservative) and
circumscribed polygons for the hardware.
"""

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.kit.solids import TESSELLATION, VOLUME_REL, part_solid
from linkcad.linkage.hubs import CHECK_SEGMENTS, round_radius


def _circ(r, n):
    """Radius of an n-gon that circumscribes a circle of radius r."""
    return round_radius(2 * r, n)


def hardware_check_mesh(part, segments=CHECK_SEGMENTS):
    """A light watertight mesh that contains a hardware part or spacer (trimesh).

    Outer surfaces are circumscribed polygons, bores inscribed ones, so the
    mesh contains the true solid: the clearance check stays conservative with
    ~10x fewer triangles than the tessellated B-rep.
    """
    import manifold3d as m3d
    import trimesh

    P, n = part.params, segments
    k = part.kind

    def cyl(h, r, z0, sides=n, outer=True):
        rr = _circ(r, sides) if outer else r
        return m3d.Manifold.cylinder(h, rr, rr, sides).translate((0, 0, z0))

    if k in ("screw", "bolt"):
        # a thread-forming screw is checked at its pilot hole (less the tessellation's
        # deflection): the thread it cuts is designed, a screw too long for its hole is not
        shank = P["diameter"] / 2 if "pilot_hole" not in P else \
            P["pilot_hole"] / 2 - 2 * TESSELLATION[0]
        m = cyl(P["head_height"], P["head_diameter"] / 2, 0.0) + \
            cyl(P["length"] + 0.01, shank, -P["length"], outer="pilot_hole" not in P)
    elif k == "rod":
        m = cyl(P["length"], P["diameter"] / 2, -P["length"])
    elif k in ("washer", "spacer"):
        h = P.get("thickness", P.get("length"))
        m = cyl(h, P["outer"] / 2, 0.0) - cyl(h + 2, P["inner"] / 2, -1.0, outer=False)
    elif k == "nut":
        hexagon = m3d.Manifold.cylinder(P["height"], P["width"] / 2 / np.cos(np.pi / 6),
                                        P["width"] / 2 / np.cos(np.pi / 6), 6)
        # the thread the bolt engages is designed: bore the check mesh past the bolt's
        m = hexagon - cyl(P["height"] + 2, _circ(P["hole"] / 2, n) + 0.02, -1.0, outer=False)
    else:
        raise ValueError(k)
    mesh = m.to_mesh()
    out = trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts),
                          process=True)
    if not (out.is_watertight and out.volume > 0):
        raise LinkcadError(f"the clearance mesh of a {k} is not a closed solid",
                           item=part.label, fix="report this with the hardware preset")
    return out


def check_mesh(part, hw):
    """The mesh the clearance check uses: unengraved printed parts, light hardware."""
    if part.printed:
        return to_trimesh(part_solid(part, hw, engraved=False))
    return hardware_check_mesh(part)


#: A binary STL triangle record: normal, three vertices (float32), attribute.
STL_RECORD = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attr", "<u2")])


def triangulation(solid, tolerance=TESSELLATION):
    """OCC's triangulation of a solid at (linear, angular) deflection, mm / rad.

    OCC writes it as a binary STL (C++, about 5x faster than reading its nodes one by
    one through Python), whose coinciding vertices are then shared; the coordinates are
    float32, as the STL files and the manifold3d clearance check keep them.

    Returns
    -------
    vertices : (n, 3) float, mm
    faces : (m, 3) int
        Outward-oriented; none with a repeated vertex. Empty when OCC meshed nothing.
    """
    import os
    import tempfile

    from OCP.StlAPI import StlAPI_Writer

    solid.mesh(*tolerance)
    writer = StlAPI_Writer()
    writer.ASCIIMode = False
    with tempfile.TemporaryDirectory(prefix="linkcad-") as tmp:
        path = os.path.join(tmp, "part.stl")
        ok = writer.Write(solid.wrapped, path)
        rec = np.fromfile(path, dtype=STL_RECORD, offset=84) if ok else np.zeros(0, STL_RECORD)
    corners = rec["vertices"].reshape(-1, 3)
    if not len(corners):
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    V, inv = np.unique(corners, axis=0, return_inverse=True)
    F = inv.reshape(-1, 3).astype(np.int64)
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    return V.astype(float), F


def to_trimesh(solid, tolerance=TESSELLATION):
    """Watertight trimesh of a solid, mm: its OCC tessellation made manifold by construction.

    OCC can leave slivers where faces meet (open edges, extra bodies) even on a
    valid B-rep; manifold3d merges the open edges' vertices within its
    tolerance and builds a manifold (watertight, oriented). The result must
    hold the B-rep's volume to :data:`VOLUME_REL` and be one body.
    """
    import manifold3d
    import trimesh

    from OCP.BRepTools import BRepTools

    man, why = None, "no triangulation"
    for tol in (tolerance, (tolerance[0] / 2, tolerance[1] / 2),
                (tolerance[0] * 2, tolerance[1] * 2), (tolerance[0] / 5, tolerance[1] / 2)):
        BRepTools.Clean_s(solid.wrapped)  # a failed or coarser mesh must not be reused
        V, F = triangulation(solid, tol)  # OCC can fail to mesh a face, or leave a crack
        if not len(F):
            continue
        mesh = manifold3d.Mesh64(vert_properties=np.ascontiguousarray(V),
                                 tri_verts=np.ascontiguousarray(F, dtype=np.uint64))
        mesh.merge()
        cand = manifold3d.Manifold(mesh)
        bodies = len(cand.decompose()) if cand.num_tri() else 0
        if cand.status() == manifold3d.Error.NoError and bodies == 1:
            man = cand
            break
        why = f"{cand.status().name}, {bodies} bodies"
        # trimesh's vertex merge and hole filling close other cracks (a lofted bar's seams)
        tm = trimesh.Trimesh(V, F, process=True)
        tm.merge_vertices(digits_vertex=6)
        trimesh.repair.fill_holes(tm)
        trimesh.repair.fix_normals(tm)
        if tm.is_watertight and tm.is_volume and len(tm.split(only_watertight=False)) == 1:
            man = manifold3d.Manifold(manifold3d.Mesh64(
                vert_properties=np.ascontiguousarray(tm.vertices, float),
                tri_verts=np.ascontiguousarray(tm.faces, dtype=np.uint64)))
            if man.status() == manifold3d.Error.NoError:
                break
            man = None
    if man is None:
        raise LinkcadError(f"the tessellated part is not one closed solid ({why})",
                           item=solid.label, fix="report this with the linkage.json")
    out = man.to_mesh64()
    result = trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts),
                             process=True)
    want = float(solid.volume)
    if not (result.is_watertight and abs(result.volume - want) <= VOLUME_REL * want):
        raise LinkcadError(f"the part's mesh holds {result.volume:.1f} mm^3, its solid "
                           f"{want:.1f} mm^3", item=solid.label,
                           fix="report this with the linkage.json")
    return result
