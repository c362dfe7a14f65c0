"""Build plates: every printed part laid flat, turned to fit the plate, and shelf-packed.

A part longer than the plate's side still prints when it fits turned on the
plate (a 237 mm bar on a 220 x 220 mm plate lies along its diagonal), so
whether a part prints is decided on its laid-flat footprint over every
turn, not on its bounding box. :func:`require_printable` raises for the parts
that fit no turn; :func:`pack_plates` places the rest.
"""

import numpy as np

from linkcad.errors import LinkcadError

PLATE_GAP = 5.0  # mm between parts on a build plate
TURN_STEP = 0.25  # deg: the turns tried for a part that fits neither way round


def lay_flat(mesh, kind):
    """A copy lying on z = 0 on its largest flat face (bars: their body's face, a crank
    rising from it), x, y >= 0."""
    import trimesh

    m = mesh.copy()
    if kind == "bar" and -m.bounds[0][2] > m.bounds[1][2] + 1e-6:  # crank below the body
        m.apply_transform(trimesh.transformations.rotation_matrix(np.pi, [1.0, 0.0, 0.0]))
    elif kind != "bar":
        # stable pose with the biggest footprint: trimesh's first stable pose
        poses, _ = trimesh.poses.compute_stable_poses(m, n_samples=1, sigma=0)
        if len(poses):
            m.apply_transform(poses[0])
    m.apply_translation(-m.bounds[0])
    return m


def plate_turn(points, W, H, step=TURN_STEP):
    """The turn (rad) about z that fits a footprint on a W x H plate, or None.

    Parameters
    ----------
    points : (n, 2) float, mm
        The part's laid-flat footprint (any points whose hull is the footprint).
    W, H : float, mm

    Returns
    -------
    float or None
        0 or pi/2 when the part fits square to the plate's edges (its long side along
        the plate's long side), else the turn of smallest bounding area that fits.
    """
    from scipy.spatial import ConvexHull

    p = np.asarray(points, float)[:, :2]
    try:
        p = p[ConvexHull(p).vertices]
    except Exception:  # degenerate footprint (a line): its points are its hull
        pass
    th = np.radians(np.arange(0.0, 180.0, step))
    th = np.concatenate([[0.0, np.pi / 2], th])
    c, s = np.cos(th), np.sin(th)
    x = p[:, 0, None] * c - p[:, 1, None] * s
    y = p[:, 0, None] * s + p[:, 1, None] * c
    w, h = np.ptp(x, axis=0), np.ptp(y, axis=0)
    fits = (w <= W + 1e-9) & (h <= H + 1e-9)
    if not fits.any():
        return None
    if fits[0] and fits[1]:  # both square turns fit: long side along the plate's
        return 0.0 if (w[0] >= h[0]) == (W >= H) else float(np.pi / 2)
    if fits[0] or fits[1]:
        return float(th[0] if fits[0] else th[1])
    k = np.flatnonzero(fits)
    return float(th[k[np.argmin((w * h)[k])]])


def on_plate(mesh, kind, W, H):
    """The part laid flat and turned to fit a W x H plate (x along W), or None."""
    m = lay_flat(mesh, kind)
    turn = plate_turn(np.asarray(m.vertices)[:, :2], W, H)
    if turn is None:
        return None
    R = np.eye(4)
    R[:2, :2] = [[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]]
    m.apply_transform(R)
    m.apply_translation(-m.bounds[0])
    return m


def laid_out(kit, label, hw):
    """:func:`on_plate` of a kit's part, computed once per kit (``kit.laid``)."""
    laid = getattr(kit, "laid", None)
    if laid is None or label not in laid:
        m = on_plate(kit.meshes[label], kit.model.parts[label].kind, *hw.plate)
        if laid is None:
            return m
        laid[label] = m
    return laid[label]


def require_printable(kit, hw):
    """Raise when a printed part fits the build plate at no turn (``kit``: a
    :class:`linkcad.kit.build.Kit`, or anything with its ``model``, ``meshes`` and
    ``laid``: the kit stage asks before its clearance proof)."""
    W, H = hw.plate
    for label, mesh in kit.meshes.items():
        part = kit.model.parts[label]
        if part.printed and laid_out(kit, label, hw) is None:
            m = lay_flat(mesh, part.kind)
            ext = np.sort(m.extents[:2])[::-1]
            raise LinkcadError(f"part is {ext[0]:.0f} x {ext[1]:.0f} mm laid flat and fits the "
                               f"{W:g} x {H:g} mm build plate at no turn", item=label,
                               fix="use a larger [print] plate or a smaller --size")


def pack_plates(kit, hw):
    """Shelf-pack every printed instance onto plates.

    Returns
    -------
    flat : dict label -> trimesh.Trimesh
        Each printed part laid flat and turned to fit, at x, y >= 0.
    plates : list of list of (label, x, y)
        Per plate, where each instance's part goes, mm.
    """
    W, H = hw.plate
    items = [ins.label for ins in kit.model.instances if kit.model.parts[ins.label].printed]
    flat = {}
    for label in sorted(set(items)):
        m = laid_out(kit, label, hw)
        if m is None:
            raise LinkcadError("part fits the build plate at no turn", item=label,
                               fix="use a larger [print] plate or a smaller --size")
        flat[label] = m
    items.sort(key=lambda lab: (-flat[lab].extents[1], -flat[lab].extents[0], lab))
    plates, cur = [], []
    x = y = shelf = 0.0
    for lab in items:
        w, h = flat[lab].extents[:2]
        if x + w > W + 1e-9:
            x, y, shelf = 0.0, y + shelf + PLATE_GAP, 0.0
        if y + h > H + 1e-9:
            if cur:
                plates.append(cur)
            cur, x, y, shelf = [], 0.0, 0.0, 0.0
        cur.append((lab, x, y))
        x += w + PLATE_GAP
        shelf = max(shelf, h)
    if cur:
        plates.append(cur)
    return flat, plates
