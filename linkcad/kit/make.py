"""Every part of a kit made once: its engraved solid and its check mesh, across processes.

B-rep booleans (bosses, holes, labels) are most of the kit stage's time and
each part is independent of the others, so the parts are shared out among
worker processes. A solid comes back as OCCT's binary BRep (exact, as
build123d pickles shapes), a mesh as its arrays.
"""

from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np

from linkcad.errors import warn
from linkcad.kit.meshes import hardware_check_mesh, to_trimesh
from linkcad.kit.solids import engrave, part_solid
from linkcad.machine import clean_context, main_hidden


def make_part(part, hw):
    """(engraved solid, check mesh) of one part: a printed part's solid is built once,
    meshed for the check (:func:`linkcad.kit.meshes.check_mesh`), then engraved."""
    if not part.printed:
        return part_solid(part, hw, engraved=True), hardware_check_mesh(part)
    plain = part_solid(part, hw, engraved=False)
    return engrave(part, plain, hw), to_trimesh(plain)


def _make(job):
    """Worker: (label, part, hw) -> (label, brep bytes, vertices, faces)."""
    from build123d.persistence import serialize_shape

    label, part, hw = job
    solid, mesh = make_part(part, hw)
    return label, serialize_shape(solid.wrapped), np.asarray(mesh.vertices), \
        np.asarray(mesh.faces)


def make_parts(parts, hw, workers=1, progress=None):
    """(solids, meshes) of ``parts`` (dict label -> :class:`linkcad.kit.parts.Part`).

    Parameters
    ----------
    workers : int
        Processes (1: here, in order).
    progress : callable(done, total) or None

    Returns
    -------
    solids : dict label -> build123d.Solid
        Engraved, each in its own frame.
    meshes : dict label -> trimesh.Trimesh
        Unengraved and watertight (:func:`linkcad.kit.meshes.check_mesh`).
    """
    import trimesh
    from build123d import Solid
    from build123d.persistence import deserialize_shape

    solids, meshes, jobs = {}, {}, [(k, p, hw) for k, p in parts.items()]
    if workers <= 1 or len(jobs) < 2:
        for n, (label, part, _) in enumerate(jobs):
            solids[label], meshes[label] = make_part(part, hw)
            if progress:
                progress(n + 1, len(jobs))
        return solids, meshes
    # the largest first, so that no worker is left with a slow one at the end
    jobs.sort(key=lambda j: -_weight(j[1]))
    try:
        with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=occ_context()) as ex:
            with main_hidden():  # (the workers start here, on the first submissions)
                done = ex.map(_make, jobs)
            for n, (label, brep, v, f) in enumerate(done):
                solid = Solid(deserialize_shape(brep))
                solid.label = label
                solids[label] = solid
                meshes[label] = trimesh.Trimesh(v, f, process=False)
                if progress:
                    progress(n + 1, len(jobs))
    except BrokenProcessPool:
        warn("the parts' worker processes stopped; building the parts here")
        return make_parts(parts, hw, 1, progress)
    return {k: solids[k] for k in parts}, {k: meshes[k] for k in parts}


def occ_context():
    """The start method of processes that run OCCT or manifold3d
    (:func:`linkcad.machine.clean_context`), their modules preloaded."""
    return clean_context(["build123d", "manifold3d", "linkcad.kit.make",
                          "linkcad.kit.clearance"])


def _weight(part):
    # printed parts carry the booleans; bent bars the lofts
    return (2 if part.printed else 0) + ("polyline" in part.params)
