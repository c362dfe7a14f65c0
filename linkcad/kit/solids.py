"""B-rep solids of the kit's parts (build123d on OpenCascade).

Each part is built in its own frame (see :mod:`linkcad.kit.parts`) from small
operations: a flat bar is the 2D offset of its centreline (slots round the
arms, discs at the joints) extruded by the bar thickness, minus clearance
holes along the joint axis; a hub is a core sphere plus one boss per pin
with a pilot hole. Labels are engraved last (:func:`engrave`), into the
solid the clearance check meshes (:mod:`linkcad.kit.meshes`).

build123d is imported lazily: ``import linkcad`` stays light.
"""

import functools
import itertools
import os
import re

import numpy as np

from linkcad.errors import LinkcadError, warn

_WARNED = set()  # threads already warned about (once per process)

#: How far a part's mesh volume may stray from its B-rep's (tessellation chords).
VOLUME_REL = 0.01

#: Tessellation: linear deflection, mm, and angular deflection, rad.
TESSELLATION = (0.05, 0.2)


def _bd():
    try:
        import build123d as bd
    except ImportError as exc:  # pragma: no cover - core dependency
        raise LinkcadError(f"build123d is not importable ({exc})",
                           fix="pip install 'build123d>=0.13,<0.14'") from None
    return bd


def font_path():
    """A TTF that exists everywhere matplotlib does (DejaVu Sans Bold)."""
    import matplotlib

    path = os.path.join(matplotlib.get_data_path(), "fonts", "ttf", "DejaVuSans-Bold.ttf")
    if not os.path.isfile(path):  # pragma: no cover
        raise LinkcadError("no label font", source=path, fix="reinstall matplotlib")
    init_fonts()
    return path


#: What :func:`init_fonts` keeps off the terminal: OCP's bundled fontconfig (2.12) reading a
#: newer system's configuration (Debian 12's ``reset-dirs``, read though the labels' font is
#: a file path), once per process, a line the user can do nothing about.
FONTCONFIG_NOISE = re.compile(r'^Fontconfig warning: ".*", line \d+: unknown element ".*"$')


@functools.cache
def init_fonts():
    """Make OpenCascade's font manager (its fontconfig scan of the system's fonts), once
    per process, with file descriptor 2 caught, passing on all it wrote but
    :data:`FONTCONFIG_NOISE`."""
    import sys
    import tempfile

    from OCP.Font import Font_FontMgr

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            Font_FontMgr.GetInstance_s()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        caught.seek(0)
        lines = caught.read().decode("utf-8", "replace").splitlines()
    kept = [line for line in lines if not FONTCONFIG_NOISE.match(line)]
    if kept:
        sys.stderr.write("\n".join(kept) + "\n")


def _engrave(bd, solid, label, size, depth, location, above=0.01):
    """Cut ``label`` ``depth`` deep into the face at ``location`` (text on its XY plane);
    the cutter reaches ``above`` past it (a bent bar's face curves away from the plane:
    a cutter short of it leaves a sealed void, a second body)."""
    text = bd.Text(label, font_size=size, font_path=font_path())
    cutter = bd.extrude(text, amount=depth + above)
    cutter = location * bd.Pos(0, 0, -depth) * cutter
    return solid - cutter


def _flat_outline(bd, pts, w):
    """The 2D offset of a polyline (k, 2) by w/2 with round ends and joins."""
    sk = bd.Pos(*pts[0]) * bd.Circle(w / 2)
    for (x0, y0), (x1, y1) in itertools.pairwise(pts):
        length = float(np.hypot(x1 - x0, y1 - y0))
        if length < 1e-9:
            continue
        ang = float(np.degrees(np.arctan2(y1 - y0, x1 - x0)))
        slot = bd.SlotCenterToCenter(length, w)
        sk = sk + bd.Pos((x0 + x1) / 2, (y0 + y1) / 2) * bd.Rot(0, 0, ang) * slot
    return sk


BEND_SECTIONS_TOL = 0.01  # mm: sections kept where the centreline bends more than this


def _simplified_arms(poly, hinge):
    """A bent bar's two arms (end to hinge, hinge to end) as (k, 3) centrelines with only
    the points they bend at by more than :data:`BEND_SECTIONS_TOL` (ends and hinge kept):
    a slot or a section per particle makes unions and lofts OCC meshes into no closed
    solid."""
    from linkcad.kit.envelope import simplify_polyline

    poly = np.asarray(poly, float)
    return [arm[simplify_polyline(arm, BEND_SECTIONS_TOL)]
            for arm in (poly[:hinge + 1], poly[hinge:])]


def _lofted(bd, poly, w, t, hinge):
    """A bar bent out of its plane: per arm (the hinge is a corner), rectangles w x t
    normal to the path with the thickness kept along the joint axis (z), ruled from
    section to section. A smooth loft through the hinge's corner, or through a
    hundred sections, makes shells OCC cannot close."""
    solid = None
    for q in _simplified_arms(poly, hinge):
        tang = np.gradient(q, axis=0) if len(q) > 2 else np.repeat(q[1:] - q[:1], len(q), 0)
        tang /= np.linalg.norm(tang, axis=1, keepdims=True)
        sections = []
        for p, T in zip(q, tang):
            u = np.cross([0.0, 0.0, 1.0], T)
            u /= np.linalg.norm(u)
            plane = bd.Plane(origin=tuple(p), x_dir=tuple(u), z_dir=tuple(T))
            sections.append(plane * bd.Rectangle(w, t))
        piece = bd.loft(sections, ruled=True)
        solid = piece if solid is None else solid + piece
    return solid


def _cranked(bd, solid, params):
    """Cut a bar's plate (extruded well past its layers) to its crank: the side profile
    along the cranked arm (pad on ``dz``, ramp, body on z = 0, round inner and outer
    corners), extruded across the arm; the other arm, on its side of the bisector at
    the hinge, stays on z = 0 (the profile across it would cut its end into the ramp
    where an angulated bar folds that end back alongside the ramp)."""
    (ax, _), (bx, by) = params["arms"]
    c = params["crank"]
    w, t = params["width"], params["thickness"]
    e = np.array([ax, 0.0]) if c["arm"] == 0 else np.array([bx, by])
    o = np.array([bx, by]) if c["arm"] == 0 else np.array([ax, 0.0])
    d = -e / np.linalg.norm(e)
    big = 2.0 * (np.hypot(ax, 0.0) + np.hypot(bx, by)) + 2 * w
    dz, a1, a2 = c["dz"], c["a1"], c["a2"]
    plane = bd.Plane(origin=(float(e[0]), float(e[1]), 0.0), x_dir=(float(d[0]), float(d[1]), 0.0),
                     z_dir=(float(d[1]), float(-d[0]), 0.0))  # local y = +z
    prof = bd.Pos((a1 - w) / 2, dz) * bd.Rectangle(a1 + w, t)
    prof = prof + bd.Pos((a2 + big) / 2, 0.0) * bd.Rectangle(big - a2, t)
    run = float(np.hypot(a2 - a1, dz))
    if run > 1e-6:
        ang = float(np.degrees(np.arctan2(-dz, a2 - a1)))
        prof = prof + bd.Pos((a1 + a2) / 2, dz / 2) * bd.Rot(0, 0, ang) * bd.Rectangle(run, t)
    prof = prof + bd.Pos(a1, dz) * bd.Circle(t / 2) + bd.Pos(a2, 0.0) * bd.Circle(t / 2)
    side = bd.extrude(plane * prof, amount=big, both=True)
    n = -d - o / np.linalg.norm(o)  # towards the cranked arm, across the bisector
    n = n / np.linalg.norm(n)
    turn = bd.Rot(0, 0, float(np.degrees(np.arctan2(n[1], n[0]))))
    deep = 4 * (abs(c["dz"]) + t)
    mine = bd.Pos(*(n * big / 2), 0.0) * turn * bd.Box(big, 2 * big, deep)
    rest = bd.Pos(*(-n * big / 2), 0.0) * turn * bd.Box(big, 2 * big, t)
    return (solid & side & mine) + (solid & rest)


def _label_place(params, poly):
    """Where a bar's label goes: (point, angle deg) on a flat stretch of its top face."""
    (ax, _), (bx, by) = params["arms"]
    c = params.get("crank")
    if c is not None and c["arm"] == 0:
        flat0 = ax - c["a2"]  # arm 0 from the hinge to its ramp
        if flat0 < np.hypot(bx, by):
            return (bx / 2, by / 2, 0.0), float(np.degrees(np.arctan2(by, bx)))
        return (flat0 / 2, 0.0, 0.0), 0.0
    if poly is None:
        return (ax / 2, 0.0, 0.0), 0.0
    q = np.asarray(poly, float)[:params["hinge_index"] + 1]  # half way along arm 0's arc
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    s_half = 0.5 * seg.sum()
    k = int(np.searchsorted(np.cumsum(seg), s_half))
    f = (s_half - np.r_[0, np.cumsum(seg)][k]) / max(seg[k], 1e-12)
    at, d = q[k] + f * (q[k + 1] - q[k]), q[k + 1] - q[k]
    return tuple(at), float(np.degrees(np.arctan2(d[1], d[0])))


def bar_solid(params, label=None, hw=None):
    """A flat angulated bar, z in [-t/2, t/2], holes where ``params['holes']`` says.

    With ``params['crank']`` one arm's end lies on ``dz`` instead (its pad), and
    a ramp joins it to the rest (:func:`linkcad.linkage.cranks.crank_run`).

    With ``params['polyline']`` (bent bars, paper 5.3) the centreline follows
    the polyline: in the plane it is offset and extruded; out of the plane it
    is lofted through sections that keep the thickness along the joint axis.
    """
    bd = _bd()
    (ax, _), (bx, by) = params["arms"]
    w, t = params["width"], params["thickness"]
    pts = [(ax, 0.0), (0.0, 0.0), (bx, by)]
    poly = params.get("polyline")
    crank = params.get("crank")
    deep = t / 2 if crank is None else abs(crank["dz"]) + t
    if poly is None:
        solid = bd.extrude(_flat_outline(bd, [pts[0], pts[1], pts[2]], w), amount=deep,
                           both=True)
    elif crank is not None or np.max(np.abs(np.asarray(poly)[:, 2])) < 1e-6:
        arm0, arm1 = _simplified_arms(poly, params["hinge_index"])
        flat = [tuple(q[:2]) for q in np.vstack([arm0, arm1[1:]])]
        solid = bd.extrude(_flat_outline(bd, flat, w), amount=deep, both=True)
    else:
        solid = _lofted(bd, poly, w, t, params["hinge_index"])
        for x, y in pts:
            solid = solid + bd.Pos(x, y, 0) * bd.Cylinder(w / 2, t)
        length = float(np.linalg.norm(np.diff(np.asarray(poly, float), axis=0), axis=1).sum())
        low, high = 0.95 * w * t * length, 1.05 * w * t * (length + 1.5 * w)
        if not low <= abs(solid.volume) <= high:  # a broken shell can pass as a solid
            raise LinkcadError(f"the bent bar's solid has {abs(solid.volume):.0f} mm^3, not "
                               f"{low:.0f}-{high:.0f}", item=label or "bar",
                               fix="report this with the linkage.json")
    if crank is not None:
        solid = _cranked(bd, solid, params)
    hole_d = hw.clearance_hole if hw is not None else params.get("hole", 3.4)
    for k, ((x, y), has) in enumerate(zip(pts, params["holes"])):
        if has:
            z = crank["dz"] if crank is not None and k == 2 * crank["arm"] else 0.0
            solid = solid - bd.Pos(x, y, z) * bd.Cylinder(hole_d / 2, t + 2)
    if label:
        solid = _bar_label(bd, solid, params, label, hw)
    return _one_solid(solid, label or "bar")


def _bar_label(bd, solid, params, label, hw):
    # on a flat stretch of the top face, between two holes
    w, t = params["width"], params["thickness"]
    poly, crank = params.get("polyline"), params.get("crank")
    at, ang = _label_place(params, poly)
    if crank is not None and crank["dz"] < 0:  # it lies turned over: label underneath
        place = bd.Location((at[0], at[1], at[2] - t / 2), (180, 0, -ang))
    else:
        place = bd.Location((at[0], at[1], at[2] + t / 2), (0, 0, ang))
    size = min(hw.label_size if hw else 3.0, 0.6 * w)
    return _engrave(bd, solid, label, size, hw.label_depth if hw else 0.4, place,
                    above=0.01 if poly is None else 0.5)


def _pin_rotation(pin):
    """Euler angles (deg) turning +z onto ``pin``."""
    x, y, z = pin / np.linalg.norm(pin)
    tilt = np.degrees(np.arccos(np.clip(z, -1, 1)))
    spin = np.degrees(np.arctan2(y, x))
    return spin, tilt


def hub_solid(params, label=None, hw=None):
    """Core sphere + bosses along each pin, pilot holes from the boss faces."""
    bd = _bd()
    r = params["boss_radius"]
    solid = bd.Sphere(r)
    holes = []
    for pin, L in zip(params["pins"], params["boss_lengths"]):
        spin, tilt = _pin_rotation(np.asarray(pin))
        rot = bd.Rot(0, 0, spin) * bd.Rot(0, tilt, 0)
        solid = solid + rot * bd.Cylinder(r, L, align=(bd.Align.CENTER, bd.Align.CENTER,
                                                       bd.Align.MIN))
        depth = params["pilot_depth"]
        holes.append(rot * bd.Pos(0, 0, L - depth) * bd.Cylinder(
            params["pilot_hole"] / 2, depth + 1, align=(bd.Align.CENTER, bd.Align.CENTER,
                                                        bd.Align.MIN)))
    for h in holes:
        solid = solid - h
    if label:
        solid = _hub_label(bd, solid, params, label, hw)
    return _one_solid(solid, label or "hub")


def _hub_label(bd, solid, params, label, hw, flat=0.5, depth=0.3):
    """The hub with its label on the first flat of :func:`hub_label_places` that OCC cuts
    whole: one solid, no more removed than the flat and the text can hold (a boolean on
    a few hubs' fused bosses splits them: bosses 179.1 deg apart, on one flat of 12)."""
    r, v0, tried = params["boss_radius"], None, 0
    for (cx, cy, cz), xd, zd, length, size in hub_label_places(params, hw, flat):
        tried += 1
        v0 = solid.volume if v0 is None else v0  # (a hub with no flat needs none)
        plane = bd.Plane(origin=(cx, cy, cz), x_dir=xd, z_dir=zd)  # z: out of the flat
        cut = solid - plane * bd.Pos(0, 0, 5) * bd.Box(length, 2 * r + 2, 10)
        out = _engrave(bd, cut, label, size, depth, bd.Location(plane))
        parts = out.solids() if hasattr(out, "solids") else [out]
        if len(parts) == 1 and 0 <= v0 - out.volume <= length * (2 * r + 2) * (flat + depth):
            return out
    if not tried:  # (no room: the label sheet's bag tag carries it)
        return solid
    raise LinkcadError(f"the label's flat splits the hub on all {tried} sides tried",
                       item=label, fix="report this with the run's linkage.json")


def hub_label_place(params, hw, flat=0.5):
    """The first of :func:`hub_label_places`, or None: then the label goes on the sheet's
    bag tag instead."""
    return next(hub_label_places(params, hw, flat), None)


def hub_label_places(params, hw, flat=0.5):
    """Where a hub's label can go: flats on the side of a boss, clear of the others.

    Tries each boss and 12 sides round it; the flat (``flat`` mm deep, from the
    core to the boss end) must stay ``hw.clearance`` away from every other
    boss and leave room for the label. Yields ``(centre, x_dir, z_dir,
    length, text size)`` of each flat (x along the pin, z across the flat's
    depth), the one to use first.
    """
    r = params["boss_radius"]
    pins = [np.asarray(p, float) / np.linalg.norm(p) for p in params["pins"]]
    size = min(hw.label_size if hw else 3.0, 2 * np.sqrt(r * r - (r - flat) ** 2) - 0.6)
    need = 0.7 * size * 3 + 1.0  # three characters and a margin, mm
    margin = hw.clearance if hw else 0.5
    for k, (p, L) in enumerate(zip(pins, params["boss_lengths"])):
        if L - r < need:
            continue
        e1 = np.cross(p, [0.0, 0.0, 1.0] if abs(p[2]) < 0.9 else [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(p, e1)
        for ang in np.radians(np.arange(0, 360, 30)):
            s = np.cos(ang) * e1 + np.sin(ang) * e2
            w = np.cross(p, s)
            a, b, c = np.meshgrid(np.linspace(r, L, 7), np.linspace(r - flat, r - flat + 10, 7),
                                  np.linspace(-r - 1, r + 1, 7), indexing="ij")
            pts = (a[..., None] * p + b[..., None] * s + c[..., None] * w).reshape(-1, 3)
            clear = True
            for j, (q, Lq) in enumerate(zip(pins, params["boss_lengths"])):
                if j == k:
                    continue
                tq = np.clip(pts @ q, 0.0, Lq)
                if np.linalg.norm(pts - tq[:, None] * q, axis=1).min() < r + margin:
                    clear = False
                    break
            if clear:
                centre = (r - flat) * s + 0.5 * (r + L) * p
                yield tuple(centre), tuple(p), tuple(s), float(L - r), float(size)


def tube_solid(params, label=None, hw=None):
    """A spacer: tube on z = 0 .. length."""
    bd = _bd()
    L = params["length"]
    a = (bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN)
    solid = bd.Cylinder(params["outer"] / 2, L, align=a) - \
        bd.Pos(0, 0, -1) * bd.Cylinder(params["inner"] / 2, L + 2, align=a)
    return _one_solid(solid, label or "spacer")


def washer_solid(params, label=None, hw=None):
    bd = _bd()
    a = (bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN)
    t = params["thickness"]
    solid = bd.Cylinder(params["outer"] / 2, t, align=a) - \
        bd.Pos(0, 0, -1) * bd.Cylinder(params["inner"] / 2, t + 2, align=a)
    return _one_solid(solid, label or "washer")


def nut_solid(params, label=None, hw=None):
    """Hex nut on z = 0 .. height (the thread is not modelled: bore = nominal)."""
    bd = _bd()
    h = params["height"]
    with bd.BuildPart() as p:
        with bd.BuildSketch():
            bd.RegularPolygon(params["width"] / 2, 6, major_radius=False)
            bd.Circle(params["hole"] / 2, mode=bd.Mode.SUBTRACT)
        bd.extrude(amount=h)
    return _one_solid(p.part, label or "nut")


def screw_solid(params, label=None, hw=None):
    """Socket head screw: head on z = 0 .. head_height, shank to z = -length."""
    bd = _bd()
    from bd_warehouse.fastener import SocketHeadCapScrew

    sizes = SocketHeadCapScrew.sizes("iso4762")
    if params["thread"] in sizes:
        s = SocketHeadCapScrew(params["thread"], params["length"], "iso4762", simple=True)
        return _one_solid(s, label or "screw")
    if params["thread"] not in _WARNED:
        _WARNED.add(params["thread"])
        warn(f"bd_warehouse has no ISO 4762 screw {params['thread']!r} (it has e.g. "
             f"{', '.join(sorted(sizes)[:4])}); the assembly shows plain cylinders of the "
             "preset's head and shank sizes", source=label or "screw")
    a = (bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN)
    solid = bd.Cylinder(params["head_diameter"] / 2, params["head_height"], align=a) + \
        bd.Pos(0, 0, -params["length"]) * bd.Cylinder(params["diameter"] / 2,
                                                       params["length"], align=a)
    return _one_solid(solid, label or "screw")


def rod_solid(params, label=None, hw=None):
    """Threaded rod (nominal diameter), z = -length .. 0."""
    bd = _bd()
    a = (bd.Align.CENTER, bd.Align.CENTER, bd.Align.MAX)
    return _one_solid(bd.Cylinder(params["diameter"] / 2, params["length"], align=a),
                      label or "rod")


BUILDERS = {"bar": bar_solid, "hub": hub_solid, "spacer": tube_solid, "washer": washer_solid,
            "nut": nut_solid, "screw": screw_solid, "bolt": screw_solid, "rod": rod_solid}


def _one_solid(shape, name):
    bd = _bd()
    solids = shape.solids() if hasattr(shape, "solids") else [shape]
    if len(solids) != 1:
        raise LinkcadError(f"part geometry has {len(solids)} solids, expected 1", item=name,
                           fix="report this with the run's linkage.json")
    solid = solids[0]
    if not solid.is_valid or solid.volume <= 0:
        raise LinkcadError("part geometry is not a valid solid", item=name,
                           fix="report this with the linkage.json")
    solid.label = name
    return bd.Solid(solid.wrapped) if not isinstance(solid, bd.Solid) else solid


def part_solid(part, hw, engraved=True):
    """The build123d Solid of a :class:`linkcad.kit.parts.Part` in its own frame."""
    label = part.label if (engraved and part.printed and _labelable(part)) else None
    solid = BUILDERS[part.kind](part.params, label=label, hw=hw)
    solid.label = part.label
    return solid


def engrave(part, solid, hw):
    """``solid`` (the part's :func:`part_solid` unengraved) with the part's label cut in:
    equal to ``part_solid(part, hw)``, without building the part twice."""
    if not (part.printed and _labelable(part)):
        return solid
    out = _one_solid(_LABELS[part.kind](_bd(), solid, part.params, part.label, hw), part.label)
    out.label = part.label
    return out


_LABELS = {"bar": _bar_label, "hub": _hub_label}


def _labelable(part):
    # spacers are 7 mm tubes: too small to engrave; the label sheet has bag tags
    return part.kind in ("bar", "hub")


def engraved(part, hw):
    """Whether the part carries its label (else the label sheet's bag tag does)."""
    if part.kind == "hub":
        return hub_label_place(part.params, hw) is not None
    return part.printed and _labelable(part)
