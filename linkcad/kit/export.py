"""Write a kit: per-part STEP/STL, assemblies, build plates and ``parts.json``.

All writers take a directory that the caller later renames into place
(:func:`linkcad.files.atomic_dir`), so a failed run leaves no kit behind.
"""

import numpy as np

from .parts import instance_poses

PARTS_FORMAT = "linkcad.parts/1"
COLOURS = {"bar": "orange", "hub": "steelblue", "spacer": "gray", "screw": "black",
           "bolt": "black", "rod": "black", "nut": "silver", "washer": "silver"}
PLATE_GAP = 5.0  # mm between parts on a build plate


def _location(bd, T):
    from OCP.gp import gp_Trsf

    tr = gp_Trsf()
    tr.SetValues(*np.asarray(T, float)[:3].ravel().tolist())
    return bd.Location(tr)


def write_parts(kit, out):
    """``parts/LABEL.step`` and ``parts/LABEL.stl`` per unique part; returns paths."""
    import build123d as bd

    from .solids import to_trimesh

    d = out / "parts"
    d.mkdir(parents=True, exist_ok=True)
    paths = {}
    for label, solid in kit.solids.items():
        step, stl = d / f"{label}.step", d / f"{label}.stl"
        solid.label = label
        bd.export_step(solid, str(step))
        to_trimesh(solid).export(str(stl))
        paths[label] = (f"parts/{label}.step", f"parts/{label}.stl")
    return paths


def write_assembly(kit, linkage, alpha, path):
    """All instances placed at ``alpha``, named ``LABEL#k`` and coloured by kind."""
    import build123d as bd

    poses = instance_poses(kit.model, linkage, alpha)
    children, count = [], {}
    for ins, T in zip(kit.model.instances, poses):
        s = kit.solids[ins.label].moved(_location(bd, T))
        count[ins.label] = count.get(ins.label, 0) + 1
        s.label = f"{ins.label}#{count[ins.label]}"
        s.color = bd.Color(COLOURS[kit.model.parts[ins.label].kind])
        children.append(s)
    asm = bd.Compound(children=children)
    asm.label = f"linkcad kit at alpha={alpha:.4f}"
    bd.export_step(asm, str(path))
    return len(children)


def _flat(mesh, kind):
    """A copy lying on z = 0 on its largest flat face (bars: their face)."""
    import trimesh

    m = mesh.copy()
    if kind != "bar":
        # stable pose with the biggest footprint: trimesh's first stable pose
        poses, _ = trimesh.poses.compute_stable_poses(m, n_samples=1, sigma=0)
        if len(poses):
            m.apply_transform(poses[0])
    m.apply_translation(-m.bounds[0])
    return m


def pack_plates(kit, hw):
    """Shelf-pack every printed instance onto plates; returns a list of trimesh scenes
    as (plate meshes, [(label, x, y)])."""
    W, H = hw.plate
    items = []
    for ins in kit.model.instances:
        part = kit.model.parts[ins.label]
        if part.printed:
            items.append(ins.label)
    flat = {}
    for label in set(items):
        m = _flat(kit.meshes[label], kit.model.parts[label].kind)
        ext = m.extents[:2]
        if ext[0] < ext[1]:  # long side along x
            R = np.eye(4)
            R[:2, :2] = [[0, -1], [1, 0]]
            m.apply_transform(R)
            m.apply_translation(-m.bounds[0])
        flat[label] = m
    items.sort(key=lambda lab: (-flat[lab].extents[1], -flat[lab].extents[0], lab))
    plates, cur = [], []
    x = y = shelf = 0.0
    for lab in items:
        w, h = flat[lab].extents[:2]
        if x + w > W:
            x, y, shelf = 0.0, y + shelf + PLATE_GAP, 0.0
        if y + h > H:
            plates.append(cur)
            cur, x, y, shelf = [], 0.0, 0.0, 0.0
        cur.append((lab, x, y))
        x += w + PLATE_GAP
        shelf = max(shelf, h)
    if cur:
        plates.append(cur)
    return flat, plates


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
             "ok": rep.ok, "seconds": round(rep.seconds, 2),
             "interferences": [_finding(m, f) for f in rep.interferences[:50]],
             "clearance_violations": [_finding(m, f) for f in rep.clearance_violations[:50]]}
    return {"format": PARTS_FORMAT, "units": "mm", "linkage": linkage_path,
            "alpha_range": None if kit.claim is None else [float(a) for a in kit.claim],
            "alpha_max": float(m.alpha_max),
            "true_alpha_range": None if kit.true_range is None else
            [float(a) for a in kit.true_range],
            "flagged": bool(kit.flagged), "messages": kit.messages, "notes": kit.notes,
            "contraction_ratio": {"model": kit.ratio_model, "solids": kit.ratio_solids},
            "stacking": {"D_per_track": [float(x) for x in np.asarray(st.D).ravel()],
                         "pitch": st.pitch,
                         "bar_layers": [float(z) for z in st.bar_z],
                         "rule": "see linkcad/joints.py"},
            "clearance": clear, "parts": parts, "instances": instances, "joints": joints,
            "plates": plates}


def _finding(model, f):
    return {"alpha": f.alpha, "parts": [model.instances[f.a].label, model.instances[f.b].label],
            "instances": [f.a, f.b], "volume_mm3": f.volume, "gap_mm": f.gap}
