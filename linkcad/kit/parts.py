"""The kit's parts model: unique parts, placed instances and how they move.

Everything later (solids, clearance check, STEP/STL, BOM, labels, assembly
steps) reads this one model, so counts cannot disagree. Pure numpy.

Frames (mm, right-handed):

- bar: origin at the hinge on the bar's mid-plane, x along the longer arm,
  the other arm at y >= 0, thickness along z (the joint axis);
- hub: origin at the joint; x along one pin, the canonical choice being the
  one that makes identical hubs (up to rotation) share a label;
- spacer, screw, bolt, rod, nut, washer: axis z; screws and bolts have the
  underside of the head at z = 0 and the shank along -z; spacers, nuts and
  washers sit on z = 0 and extend to +z.
"""

from dataclasses import dataclass, field
from itertools import permutations

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.linkage.hubs import TOUCH
from linkcad.linkage.motion import bar_motion

PRINTED = ("bar", "hub", "spacer")


@dataclass
class Part:
    """One unique part.

    Attributes
    ----------
    label : str
    kind : {"bar", "hub", "spacer", "screw", "bolt", "rod", "nut", "washer"}
    params : dict
        What the solid is built from (mm), in the part's frame.
    quantity : int
    """

    label: str
    kind: str
    params: dict
    quantity: int = 0

    @property
    def printed(self):
        return self.kind in PRINTED


@dataclass
class Instance:
    """One physical piece: its part, placement at alpha_max and what it moves with."""

    label: str
    placement: np.ndarray  # (4, 4) part frame -> assembly at alpha_max
    moves_with: dict
    joint: int  # index into KitModel.joints (-1: none)
    pin: int = -1  # hub hardware: the bar whose pin it forms


@dataclass
class KitModel:
    parts: dict  # label -> Part
    instances: list
    joints: list  # linkcad.linkage.layers.Joint
    stacking: object  # linkcad.linkage.layers.Stacking
    alpha_max: float
    notes: list = field(default_factory=list)

    def instance_labels(self):
        return [i.label for i in self.instances]


def _frame(origin, x, z):
    x = x / np.linalg.norm(x)
    z = z - (z @ x) * x
    z = z / np.linalg.norm(z)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, np.cross(z, x), z, origin
    return m


def _key(values, nd=2):
    return tuple(float(round(v, nd)) + 0.0 for v in np.ravel(values))


class _Catalogue:
    """Deduplicates parts by signature and hands out labels per kind."""

    PREFIX = {"bar": "B", "hub": "H", "spacer": "S"}

    def __init__(self):
        self.parts, self.by_sig, self.count = {}, {}, {}

    def get(self, kind, sig, params, label=None):
        if (kind, sig) in self.by_sig:
            part = self.by_sig[(kind, sig)]
        else:
            if label is None:
                n = self.count[kind] = self.count.get(kind, 0) + 1
                label = f"{self.PREFIX[kind]}{n:03d}" if kind == "bar" else \
                    f"{self.PREFIX[kind]}{n:02d}"
            part = Part(label, kind, params)
            self.parts[label] = self.by_sig[(kind, sig)] = part
        part.quantity += 1
        return part.label


def _bar_part(pts, holes, w, t, polyline=None, crank=None):
    """Canonical bar frame and shape for [end0, hinge, end1] and hole flags.

    ``polyline`` (k, 3), world, bent bars: stored in the part frame as
    ``params["polyline"]`` (end - hinge - end in the frame's arm order).
    ``crank`` ``(end, dz, a1, a2)``: the end (0, 1 of ``pts``) that cranks to the
    layer ``dz`` along ``z_world`` (the unit normal; pad to ``a1``, ramp to ``a2``
    from the end, :func:`linkcad.linkage.cranks.crank_run`); stored as
    ``params["crank"] = {"arm", "dz", "a1", "a2"}`` in the frame's arm order.
    """
    h = pts[1]
    a = [pts[0] - h, pts[2] - h]
    la = [np.linalg.norm(a[0]), np.linalg.norm(a[1])]
    order = (0, 1) if (round(la[0], 3), holes[0]) >= (round(la[1], 3), holes[2]) else (1, 0)
    x = a[order[0]]
    other = a[order[1]]
    z = np.cross(x, other)
    if np.linalg.norm(z) < 1e-9 * la[0] * la[1]:
        raise LinkcadError("a bar's two arms are collinear; its unit plane is undefined",
                           source="linkage.json",
                           fix="move the bar's hinge off the line of its ends (linkcad "
                               "edit), or redesign with 'linkcad design'")
    frame = _frame(h, x, z)
    R = frame[:3, :3]
    o = R.T @ other
    shape = {"arms": [[float(la[order[0]]), 0.0], [float(o[0]), float(o[1])]],
             "holes": [bool(holes[0 if order[0] == 0 else 2]), bool(holes[1]),
                       bool(holes[2 if order[0] == 0 else 0])],
             "width": w, "thickness": t}
    sig = _key(shape["arms"]) + tuple(shape["holes"])
    if crank is not None:
        end, dz, a1, a2, z_world = crank
        shape["crank"] = {"arm": 0 if end == order[0] else 1,
                          "dz": float(dz * np.sign(z_world @ frame[:3, 2])),
                          "a1": float(a1), "a2": float(a2)}
        sig = sig + ("crank",) + _key([shape["crank"][k] for k in ("arm", "dz", "a1", "a2")])
    if polyline is not None:
        local = (np.asarray(polyline) - h) @ R
        if order[0] == 1:
            local = local[::-1]
        shape["polyline"] = local.tolist()
        shape["hinge_index"] = int(np.argmin(np.linalg.norm(local, axis=1)))
        sig = sig + _key(local)
    return frame, shape, sig


def pin_screw(hw):
    """(length, engagement) of the screws that pin bars to hubs, mm.

    The shortest stock screw that engages the boss by at least
    ``pin_engagement - 1.5`` mm.
    """
    above = hw.washer_thickness + TOUCH + 2 * hw.axial_gap + hw.bar_thickness
    L = choose_length(above + hw.pin_engagement - 1.5, hw)
    if L is None:
        raise LinkcadError("no stock screw is long enough for a hub pin",
                           source=f"hardware preset {hw.name}", item="[bolt] lengths",
                           fix=f"add a screw of {above + hw.pin_engagement:.0f} mm or more "
                               "to [bolt] lengths")
    return L, L - above


def _hub_part(pins, offsets, hw, around=None):
    """Canonical hub frame: the pin pair whose frame gives the smallest signature.

    A symmetric hub has several such frames; ``around`` (per pin: the label and
    rotation (3, 3) of the bar on it) picks the one in which the bars look smallest,
    so that congruent places of a symmetric linkage get congruent hub frames (the
    clearance check then proves one of each, :func:`linkcad.kit.clearance.pair_key`).
    """
    boss = [float(D - hw.bar_thickness / 2 - hw.axial_gap) for D in offsets]
    best = None
    for i, j in permutations(range(len(pins)), 2):
        z = np.cross(pins[i], pins[j])
        if np.linalg.norm(z) < 1e-6:
            continue
        f = _frame(np.zeros(3), pins[i], z)
        local = pins @ f[:3, :3]
        rows = sorted(_key(r, 3) + (round(b, 2),) for r, b in zip(local, boss))
        sig = tuple(rows)
        if around is not None:
            rest = tuple(sorted(_key(r, 3) + (lab,) + _key(f[:3, :3].T @ R[:, [0, 2]], 3)
                                for r, (lab, R) in zip(local, around)))
        else:
            rest = ()
        if best is None or (sig, rest) < best[0]:
            best = ((sig, rest), f)
    (sig, _), f = best
    params = {"pins": [list(r[:3]) for r in sig], "boss_lengths": [r[3] for r in sig],
              "boss_radius": hw.joint_radius, "pilot_hole": hw.pilot_hole,
              "pilot_depth": pin_screw(hw)[1] + 0.5}
    return f, params, sig


def choose_length(need, hw):
    """Shortest stock length >= need, or None when longer than all stock."""
    for L in hw.bolt_lengths:
        if L >= need - 1e-9:
            return float(L)
    return None


def build_model(linkage, stacking, hw):
    """The kit's parts and instances at alpha_max (see module docstring)."""
    a_max = float(linkage.alpha_range[1])
    pts = linkage.bar_points(a_max)
    cat = _Catalogue()
    insts = []
    joints = stacking.joints
    N = linkage.plane_normal[linkage.bar_unit]
    jpos = {}
    e = linkage.endpoints(a_max)
    hpos = linkage.hinges(a_max)
    bar_joint = {}
    for ji, j in enumerate(joints):
        if j.at[0] == "endpoint":
            jpos[ji] = e[j.at[1], (j.at[2] + 1) // 2]
            for b in j.bars:
                bar_joint[(b, (j.at[1], j.at[2]))] = j.kind
        else:
            jpos[ji] = hpos[j.at[1]]

    def moves(j):
        return {"endpoint": [int(j.at[1]), int(j.at[2])]} if j.at[0] == "endpoint" \
            else {"hinge": int(j.at[1])}

    # bars
    w, t = hw.bar_width, hw.bar_thickness
    from linkcad.linkage.cranks import bar_cranks, in_plane

    crank = bar_cranks(linkage, stacking, hw)
    for b in range(linkage.n_bars):
        ends = [tuple(int(x) for x in linkage.bar_ends[b, k]) for k in range(2)]
        holes = [bar_joint.get((b, ends[0])) != "free", True,
                 bar_joint.get((b, ends[1])) != "free"]
        off = stacking.bar_z[b] * N[b]
        poly = linkage.polylines.get(b)
        if poly is not None and b in crank:
            # a cranked bar is cut from a plate: its bend stays in the plane (the exact
            # check verifies what this leaves out, at most the bend's out-of-plane limit)
            poly = in_plane(poly, N[b])
        c = crank.get(b)
        frame, shape, sig = _bar_part(pts[b] + off, holes, w, t,
                                      None if poly is None else np.asarray(poly) + off,
                                      None if c is None else c + (N[b],))
        label = cat.get("bar", sig, shape)
        insts.append(Instance(label, frame, {"bar": b}, -1))

    g, wt = hw.axial_gap, hw.washer_thickness
    for ji, j in enumerate(joints):
        c = jpos[ji]
        if j.kind == "hub":
            around = [(insts[b].label, insts[b].placement[:3, :3]) for b in j.bars]
            f, params, sig = _hub_part(j.pins, j.z, hw, around)
            f = f.copy()
            f[:3, 3] = c
            insts.append(Instance(cat.get("hub", sig, params), f, moves(j), ji))
            L = pin_screw(hw)[0]
            for b, pin, D in zip(j.bars, j.pins, j.z):
                top = D + t / 2 + g  # washer seat
                _hardware(cat, insts, "screw", L, hw, c + pin * (top + wt + TOUCH), pin, moves(j),
                          ji, washer_at=c + pin * top, ref=f)
                insts[-1].pin = insts[-2].pin = int(b)
        elif j.kind == "stack":
            low = j.bars[int(np.argmin(j.z))]  # (the lowest bar: one per stack)
            _stack(cat, insts, j, ji, c, hw, moves(j), insts[low].placement)
    return KitModel(cat.parts, insts, joints, stacking, a_max)


def _zframe(origin, axis, ref=None):
    """A frame with z along ``axis``; x turned as ``ref`` (a frame (4, 4) of the joint's
    hub or lowest bar) turns, so that congruent joints get congruent hardware frames
    (else from the world axes)."""
    axis = axis / np.linalg.norm(axis)
    for x in ([] if ref is None else [ref[:3, 0], ref[:3, 1]]):
        x = x - (x @ axis) * axis
        if np.linalg.norm(x) > 1e-3:
            return _frame(origin, x, axis)
    x = np.cross(np.eye(3)[np.argmin(np.abs(axis))], axis)
    return _frame(origin, x, axis)


def _hardware(cat, insts, kind, L, hw, head_at, axis, moves, ji, washer_at=None, ref=None):
    """A screw/bolt (head underside at ``head_at``, shank along -axis) and its washer."""
    d = hw.bolt_diameter
    label = f"{kind.upper()}-M{d:g}x{L:g}"
    params = {"diameter": d, "length": float(L), "head_diameter": hw.head_diameter,
              "head_height": hw.head_height, "thread": hw.thread}
    if kind == "screw":  # thread-forming into a hub boss
        params["pilot_hole"] = hw.pilot_hole
    insts.append(Instance(cat.get(kind, ("L", L), params, label=label),
                          _zframe(head_at, axis, ref), moves, ji))
    if washer_at is not None:
        _washer(cat, insts, washer_at, axis, hw, moves, ji, ref)


def _washer(cat, insts, at, axis, hw, moves, ji, ref=None):
    params = {"inner": hw.clearance_hole, "outer": hw.washer_od, "thickness": hw.washer_thickness}
    label = f"WASHER-M{hw.bolt_diameter:g}"
    insts.append(Instance(cat.get("washer", (), params, label=label), _zframe(at, axis, ref), moves,
                          ji))


def _nut(cat, insts, at, axis, hw, moves, ji, ref=None):
    params = {"width": hw.nut_width, "height": hw.nut_height, "hole": hw.bolt_diameter,
              "thread": hw.thread}
    label = f"NUT-M{hw.bolt_diameter:g}"
    insts.append(Instance(cat.get("nut", (), params, label=label), _zframe(at, axis, ref), moves,
                          ji))


def _stack(cat, insts, j, ji, c, hw, moves, ref=None):
    """Bolt, washers, spacers and nut through the bars of one stack joint."""
    t, g, wt = hw.bar_thickness, hw.axial_gap, hw.washer_thickness
    a = j.axis / np.linalg.norm(j.axis)
    z = np.sort(np.asarray(j.z, float))
    if np.any(np.diff(z) < t + g - 1e-6):
        raise LinkcadError("two bars share a layer at a stack joint", source="linkage.json",
                           item=f"joint {j.at}",
                           fix="rerun 'linkcad design' or 'linkcad optimize' on it, which "
                               "restack the layers")
    for z0, z1 in zip(z[:-1], z[1:]):
        length = (z1 - z0) - t - 2 * g
        if length > 1e-6:
            params = {"inner": hw.clearance_hole, "outer": hw.washer_od, "length": float(length)}
            label = cat.get("spacer", _key([length]), params)
            insts.append(Instance(label, _zframe(c + a * (z0 + t / 2 + g), a, ref), moves,
                                  ji))
    top, bottom = z[-1] + t / 2 + g, z[0] - t / 2 - g
    _washer(cat, insts, c + a * top, a, hw, moves, ji, ref)
    _washer(cat, insts, c + a * (bottom - wt), a, hw, moves, ji, ref)
    nut_at = bottom - wt - TOUCH - hw.nut_height
    head = top + wt + TOUCH
    need = head - nut_at + 0.5 * hw.bolt_diameter  # a thread pitch or so past the nut
    L = choose_length(need, hw)
    _nut(cat, insts, c + a * nut_at, a, hw, moves, ji, ref)
    if L is not None:
        _hardware(cat, insts, "bolt", L, hw, c + a * head, a, moves, ji, ref=ref)
    else:  # longer than stock: threaded rod with a second nut on top
        L = float(np.ceil(need + hw.nut_height + TOUCH))
        params = {"diameter": hw.bolt_diameter, "length": L, "thread": hw.thread}
        label = f"ROD-M{hw.bolt_diameter:g}x{L:g}"
        insts.append(Instance(cat.get("rod", ("L", L), params, label=label),
                              _zframe(c + a * (nut_at + L - 0.5 * hw.bolt_diameter), a, ref),
                              moves, ji))
        _nut(cat, insts, c + a * head, a, hw, moves, ji, ref)


def poses(placements, moves_with, linkage, a0, alpha):
    """Part-frame -> assembly transforms at alpha, (I, 4, 4).

    ``placements`` (I, 4, 4) are at a0; ``moves_with`` per instance is
    ``{"bar": b}`` (rigid with the bar), ``{"endpoint": [track, side]}`` or
    ``{"hinge": j}`` (translate with that joint).
    """
    e0, e1 = linkage.endpoints(a0), linkage.endpoints(alpha)
    h0, h1 = linkage.hinges(a0), linkage.hinges(alpha)
    bars = bar_motion(linkage, a0, alpha)
    out = np.empty((len(placements), 4, 4))
    for i, (P, mw) in enumerate(zip(placements, moves_with)):
        if "bar" in mw:
            out[i] = bars[mw["bar"]] @ P
            continue
        M = np.eye(4)
        if "endpoint" in mw:
            k, s = mw["endpoint"]
            M[:3, 3] = e1[k, (s + 1) // 2] - e0[k, (s + 1) // 2]
        else:
            M[:3, 3] = h1[mw["hinge"]] - h0[mw["hinge"]]
        out[i] = M @ P
    return out


def instance_poses(model, linkage, alpha):
    """(I, 4, 4) transforms from each instance's part frame to assembly at alpha."""
    return poses([i.placement for i in model.instances], [i.moves_with for i in model.instances],
                 linkage, model.alpha_max, alpha)
