"""Write a kit (per-part STEP/STL, assemblies, build plates, ``parts.json``) and read it back.

All writers take a directory that the caller later renames into place
(:func:`linkcad.files.atomic_dir`), so a failed run leaves no kit behind.

``parts.json`` (format ``linkcad.parts/1``, units mm): ``parts`` (one entry
per unique part: label, kind, quantity, printed, params, volume, bounding
size, its STEP and STL), ``instances`` (label, ``placement``: the row-major
4 x 4 part -> assembly transform at ``alpha_max``, ``moves_with``: ``{"bar":
b}``, ``{"endpoint": [track, side]}`` or ``{"hinge": j}``, and the joint),
``joints``, ``stacking`` (layer offsets per track, ``stagger_per_unit`` on top of
them or null, :mod:`linkcad.linkage.layers`),
``alpha_range`` (the range the kit claims), ``true_alpha_range``,
``contraction_ratio`` (model and solids), ``clearance`` (the alphas checked,
the body pairs intersected, skipped as congruent to one intersected and proven
at every alpha by their swept ring, and any findings) and ``plates``.
:func:`read_parts` is its one reader.
"""

import json
import os

import numpy as np

from linkcad.errors import LinkcadError, warn
from linkcad.files import read_json
from linkcad.kit.parts import instance_poses
from linkcad.kit.plates import pack_plates

PARTS_FORMAT = "linkcad.parts/1"
COLOURS = {"bar": "orange", "hub": "steelblue", "spacer": "gray", "screw": "black",
           "bolt": "black", "rod": "black", "nut": "silver", "washer": "silver"}


def _location(bd, T):
    from OCP.gp import gp_Trsf

    tr = gp_Trsf()
    tr.SetValues(*np.asarray(T, float)[:3].ravel().tolist())
    return bd.Location(tr)


#: Unique parts from which their files are written in worker processes: starting them
#: costs 0.4 s (4 s with the OCCT server), writing a part here 45-85 ms.
WRITE_IN_WORKERS_FROM = 100


def write_parts(kit, out, workers=1):
    """``parts/LABEL.step`` and ``parts/LABEL.stl`` per unique part, in ``workers``
    processes for :data:`WRITE_IN_WORKERS_FROM` parts or more (each part's files are
    independent of the others'); returns paths."""
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    d = out / "parts"
    d.mkdir(parents=True, exist_ok=True)
    paths = {label: (f"parts/{label}.step", f"parts/{label}.stl") for label in kit.solids}
    jobs = [(label, solid, str(out / paths[label][0]), str(out / paths[label][1]))
            for label, solid in kit.solids.items()]
    if workers > 1 and len(jobs) >= WRITE_IN_WORKERS_FROM:
        from build123d.persistence import serialize_shape

        from linkcad.kit.make import occ_context
        from linkcad.machine import main_hidden

        sent = [(label, serialize_shape(solid.wrapped), step, stl)
                for label, solid, step, stl in jobs]
        try:
            with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=occ_context()) as ex:
                with main_hidden():
                    list(ex.map(_write_part, sent, chunksize=4))
            return paths
        except BrokenProcessPool:
            warn("the writers' worker processes stopped; writing the parts here")
    for job in jobs:
        _write_part(job)
    return paths


def _write_part(job):
    """One part's STEP and STL: (label, solid or its BRep bytes, step path, stl path)."""
    import build123d as bd

    from linkcad.kit.meshes import to_trimesh

    label, solid, step, stl = job
    if isinstance(solid, bytes):
        from build123d.persistence import deserialize_shape

        solid = bd.Solid(deserialize_shape(solid))
    solid.label = label
    bd.export_step(solid, step)
    to_trimesh(solid).export(stl)


def write_assembly(kit, linkage, alpha, path):
    """All instances placed at ``alpha``, named ``LABEL#k`` and coloured by kind."""
    import build123d as bd

    poses = instance_poses(kit.model, linkage, alpha)
    children, count = [], {}
    for ins, T in zip(kit.model.instances, poses):
        # shares the part's B-rep (moved() copies it whole, per instance)
        s = bd.Solid(kit.solids[ins.label].wrapped.Moved(_location(bd, T).wrapped))
        count[ins.label] = count.get(ins.label, 0) + 1
        s.label = f"{ins.label}#{count[ins.label]}"
        s.color = bd.Color(COLOURS[kit.model.parts[ins.label].kind])
        children.append(s)
    asm = bd.Compound(children=children)
    asm.label = f"linkcad kit at alpha={alpha:.4f}"
    bd.export_step(asm, str(path))
    return len(children)


def write_plates(kit, hw, out):
    import trimesh

    flat, plates = pack_plates(kit, hw)
    d = out / "plates"
    d.mkdir(parents=True, exist_ok=True)
    names = []
    for k, plate in enumerate(plates, 1):
        parts = [flat[lab].copy().apply_translation([x, y, 0]) for lab, x, y in plate]
        name = f"plates/plate{k:02d}.stl"
        trimesh.util.concatenate(parts).export(str(out / name))
        names.append({"file": name, "parts": [lab for lab, _, _ in plate]})
    return names


def parts_json(kit, linkage, paths, linkage_path, plates):
    """The ``linkcad.parts/1`` document."""
    m = kit.model
    st = m.stacking
    rep = kit.report
    parts = []
    for label, p in m.parts.items():
        mesh = kit.meshes[label]
        entry = {"label": label, "kind": p.kind, "quantity": p.quantity,
                 "printed": p.printed, "params": p.params,
                 "volume_mm3": float(kit.solids[label].volume),
                 "bounding_size_mm": [float(x) for x in np.sort(mesh.extents)[::-1]]}
        if label in paths:
            entry["step"], entry["stl"] = paths[label]
        parts.append(entry)
    instances = [{"label": i.label, "placement": np.asarray(i.placement).ravel().tolist(),
                  "moves_with": i.moves_with,
                  "joint": i.joint} for i in m.instances]
    joints = [{"kind": j.kind, "at": list(j.at), "bars": [int(b) for b in j.bars],
               "axis": None if j.axis is None else j.axis.tolist(), "z": list(map(float, j.z))}
              for j in m.joints]
    clear = {"alphas": [float(a) for a in rep.alphas], "pairs_checked": rep.pairs_checked,
             "pairs_congruent": rep.pairs_congruent, "pairs_swept": rep.pairs_swept,
             "ok": rep.ok, "seconds": round(rep.seconds, 2),
             "interferences": [_finding(m, f) for f in rep.interferences[:50]],
             "clearance_violations": [_finding(m, f) for f in rep.clearance_violations[:50]]}
    return {"format": PARTS_FORMAT, "units": "mm", "linkage": linkage_path,
            "linkage_fingerprint": fingerprint(linkage),
            "alpha_range": None if kit.claim is None else [float(a) for a in kit.claim],
            "alpha_max": float(m.alpha_max),
            "true_alpha_range": None if kit.true_range is None else
            [float(a) for a in kit.true_range],
            "flagged": bool(kit.flagged), "messages": kit.messages, "notes": kit.notes,
            "contraction_ratio": {"model": kit.ratio_model, "solids": kit.ratio_solids},
            "stacking": {"D_per_track": [float(x) for x in np.asarray(st.D).ravel()],
                         "stagger_per_unit": None if st.stagger is None else
                         [float(x) for x in st.stagger],
                         "pitch": st.pitch,
                         "bar_layers": [float(z) for z in st.bar_z],
                         "end_layers": np.asarray(st.z_rows[:, :2], float).tolist(),
                         "rule": "see linkcad/linkage/layers.py"},
            "clearance": clear, "parts": parts, "instances": instances, "joints": joints,
            "plates": plates}


def fingerprint(linkage):
    """A short hash of a linkage's geometry (tracks, hinges, bars, polylines, range), so a
    report can tell a kit built from another linkage."""
    import hashlib

    d = linkage.to_dict()
    keep = {k: d[k] for k in ("center", "alpha_range", "tracks", "hinges", "bars")}
    return hashlib.sha256(json.dumps(keep, sort_keys=True).encode()).hexdigest()[:16]


def _finding(model, f):
    return {"alpha": f.alpha, "parts": [model.instances[f.a].label, model.instances[f.b].label],
            "instances": [f.a, f.b], "volume_mm3": f.volume, "gap_mm": f.gap}


def read_parts(path):
    """Read and validate a ``parts.json`` (``linkcad.parts/1``), as :func:`parts_json` writes it.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict
        The document; ``parts`` (label, kind, quantity, printed, ...) and
        ``instances`` (label, placement: 16 floats, a row-major 4 x 4 part ->
        assembly transform at ``alpha_max``, and ``moves_with``) checked.

    Raises
    ------
    LinkcadError
        Naming the file and the item that is missing, malformed or inconsistent.
    """
    doc = read_json(path)
    src = str(path)

    def bad(item, what, fix="rebuild the kit with 'linkcad kit RUN'"):
        return LinkcadError(what, source=src, item=item, fix=fix)

    if not isinstance(doc, dict) or doc.get("format") != PARTS_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise bad("format", f"is {got!r}, expected {PARTS_FORMAT!r}")
    if not isinstance(doc.get("alpha_max"), (int, float)) or not 0 < doc["alpha_max"] <= 1:
        raise bad("alpha_max", "must be a number in (0, 1]")
    parts = doc.get("parts")
    if not isinstance(parts, list) or not parts:
        raise bad("parts", "must be a non-empty list")
    labels = set()
    for k, p in enumerate(parts):
        if not isinstance(p, dict) or not isinstance(p.get("label"), str) or \
                not isinstance(p.get("kind"), str) or not isinstance(p.get("quantity"), int):
            raise bad(f"parts[{k}]", "needs a string 'label' and 'kind' and an integer 'quantity'")
        labels.add(p["label"])
    instances = doc.get("instances")
    if not isinstance(instances, list):
        raise bad("instances", "must be a list")
    for k, i in enumerate(instances):
        if not isinstance(i, dict) or not isinstance(i.get("label"), str) or \
                i["label"] not in labels:
            raise bad(f"instances[{k}]", "names no part of 'parts'")
        T = i.get("placement")
        if not isinstance(T, list) or len(T) != 16 or \
                not all(isinstance(x, (int, float)) and not isinstance(x, bool) and
                        np.isfinite(x) for x in T):
            raise bad(f"instances[{k}].placement", "must be 16 finite numbers (a 4 x 4 matrix)")
        mw = i.get("moves_with")
        kind, val = next(iter(mw.items())) if isinstance(mw, dict) and len(mw) == 1 else (0, 0)
        whole = lambda x: isinstance(x, int) and not isinstance(x, bool) and x >= 0  # noqa: E731
        if not (kind in ("bar", "hinge") and whole(val) or kind == "endpoint" and
                isinstance(val, list) and len(val) == 2 and whole(val[0]) and val[1] in (-1, 1)):
            raise bad(f"instances[{k}].moves_with", "must be {'bar': b}, {'endpoint': [t, s]} "
                      "or {'hinge': j}")
    return doc


def write_kit(kit, linkage, hw, out, linkage_path=None, started=None, workers=1):
    """Write a kit's folder whole or not at all; returns its path.

    Parameters
    ----------
    kit : linkcad.kit.build.Kit
    linkage : linkcad.linkage.model.Linkage
        The linkage the kit was built from.
    hw : linkcad.presets.Hardware
    out : str or Path
        The kit folder (replaced atomically).
    linkage_path : Path or None
        The linkage.json the kit came from, recorded relative to the folder.
    started : float or None
        ``time.perf_counter()`` when the kit stage began (``seconds`` in parts.json).
    workers : int
        Processes that write the parts' files.
    """
    import time
    from pathlib import Path

    from linkcad.files import atomic_dir, write_json
    from linkcad.kit import bom

    out = Path(out)
    a_lo = kit.claim[0] if kit.claim is not None else linkage.alpha_range[1]
    with atomic_dir(out, owned_if="parts.json") as tmp:
        paths = write_parts(kit, tmp, workers)
        n1 = write_assembly(kit, linkage, kit.model.alpha_max, tmp / "assembly.step")
        if n1 != len(kit.model.instances):
            raise LinkcadError(f"the assembly holds {n1} of {len(kit.model.instances)} "
                               "instances", item="assembly.step",
                               fix="report this with the linkage.json")
        write_assembly(kit, linkage, a_lo, tmp / "assembly_contracted.step")
        plates = write_plates(kit, hw, tmp)
        (tmp / "bom.csv").write_text(bom.bom_csv(kit, hw))
        (tmp / "bom.md").write_text(bom.bom_md(kit, hw))
        (tmp / "labels.svg").write_text(bom.labels_svg(kit, hw))
        (tmp / "assembly.md").write_text(bom.assembly_md(kit, linkage))
        rel = None if linkage_path is None else \
            os.path.relpath(linkage_path, out.resolve().parent / out.name)
        doc = parts_json(kit, linkage, paths, rel, plates)
        if started is not None:
            doc["seconds"] = round(time.perf_counter() - started, 1)
        doc["hardware"] = hw.name
        write_json(tmp / "parts.json", doc)
    return out
