"""The objective (paper 5.2): the contraction ratio at the earliest collision.

``contraction_ratio`` = V(alpha*) / V(alpha_max), the bounding-box volumes of
all joints; alpha* is the earliest collision of the bars
(:mod:`linkcad.collision.detector`) or, with hardware, of the thick parts on
their layers (:mod:`linkcad.collision.joint_ccd`), whichever comes first.
"""

import numpy as np

from linkcad.collision.detector import CollisionDetector, bars_of


def contraction(linkage, alpha):
    """Objective: bounding-box volume of all joints at alpha (alpha_min if None), ratio.

    Returns
    -------
    volume : float, mm^3
    ratio : float
        V(alpha) / V(alpha_max).
    """
    lo, hi = linkage.alpha_range
    a = lo if alpha is None else alpha
    v = float(linkage.bbox_volume(a))
    return v, v / float(linkage.bbox_volume(hi))


def evaluate(linkage, detector=None, joints=None):
    """Earliest collision and contraction ratio, written into ``linkage.extra``.

    ``joints`` (a :class:`linkcad.collision.joint_ccd.JointModel`): thick parts that
    meet on their layers end the motion too, where that comes first
    (``kind`` "joints", "joint-bar" or "bar-bar"; ``bars`` are then the two
    bars, ``arms`` None).
    """
    det = detector or CollisionDetector(linkage)
    alpha, pair = det.earliest()
    bars = bars_of(linkage, pair)
    kind = None if alpha is None else "bars"
    if joints is not None:
        from linkcad.collision.joint_ccd import earliest_joint_contact
        from linkcad.collision.thick_parts import parts_ratio

        a_j, jb, what = earliest_joint_contact(linkage, joints, floor=alpha)
        if a_j is not None and (alpha is None or a_j > alpha):
            alpha, bars, pair, kind = a_j, list(jb), None, what
    vol, ratio = contraction(linkage, alpha)
    if joints is not None and joints.bar_z(linkage) is not None:
        a = linkage.alpha_range[0] if alpha is None else alpha
        linkage.extra["kit_contraction_ratio"] = parts_ratio(linkage, joints, a)
    linkage.extra["collision"] = {"alpha": alpha, "bars": bars, "kind": kind,
                                  "arms": None if pair is None else list(pair)}
    linkage.extra["contraction_ratio"] = ratio
    linkage.extra["bbox_volume"] = {"expanded": float(linkage.bbox_volume(linkage.alpha_range[1])),
                                    "contracted": vol}
    return alpha, bars, ratio


#: A design whose contraction ratio is above this does not fold in any useful sense.
FOLDS_BELOW = 0.9


#: ``build --optimize auto``: a design whose kit is predicted to fold to more than this
#: ratio of its volume (less than 30%) is annealed before its kit
RESCUE_ABOVE = 0.7
#: how much more size ``build`` spends on a kit that folds below RESCUE_ABOVE as designed
#: rather than one that barely folds and needs optimising (:func:`linkcad.api.fitted_size`)
WELL_REACH = 1.25
#: annealing samples per chain it gets (a fixed count, so that the kit repeats with the
#: seed): this many up to RESCUE_UNITS scissor units, fewer in proportion above, about a
#: minute here (2 cores) whatever the size
RESCUE_SAMPLES = 20000
RESCUE_UNITS = 40
#: independent chains it gets, the best kept (a fixed count, so that the kit repeats on any
#: machine; one per core here, so in the same time as one)
RESCUE_CHAINS = 2


def rescue_samples(linkage):
    """Annealing samples ``build`` gives a design by default: 0 for one that folds well
    (its kit's predicted ratio at most :data:`RESCUE_ABOVE`), else
    :data:`RESCUE_SAMPLES` (scaled down above :data:`RESCUE_UNITS` units).

    On the meshes makers bring, coarse automatic graphs often fold only 10-25%; the
    annealer, scoring the same thick parts, takes the bunny at 400 mm with M3 from
    0.81 to about 0.46 in a minute, and never writes a worse linkage than its start.
    """
    r = folded(linkage)
    if r is not None and r <= RESCUE_ABOVE:
        return 0
    return int(RESCUE_SAMPLES * min(1.0, RESCUE_UNITS / max(int(linkage.n_units), 1)))


def folded(linkage):
    """How far a scored linkage folds, as its kit will: the parts' box ratio with hardware
    (``kit_contraction_ratio``), else the joints' (``contraction_ratio``)."""
    return linkage.extra.get("kit_contraction_ratio", linkage.extra["contraction_ratio"])


def scored(linkage, hardware):
    """:func:`evaluate` with the thick parts when there is hardware; (alpha, bars, ratio)."""
    from linkcad.collision.thick_parts import JointModel

    joints = None if hardware is None else JointModel.following(linkage, hardware)
    return evaluate(linkage, joints=joints)


def folded_at(linkage, hardware, k=1.0):
    """How far the linkage scaled by ``k`` folds as its kit will (:func:`folded`), with
    cranked bars or straight ones, whichever folds further (as design picks); None when
    its joints block a unit or no layer offset clears a hub."""
    from linkcad.errors import LinkcadError
    from linkcad.linkage.mechanics import alpha_range

    from linkcad.collision.thick_parts import JointModel

    big = linkage.scaled(k)
    try:
        big.alpha_range = np.array(alpha_range(big, hardware, suggest=False))
    except LinkcadError:  # joints block it at this scale
        return None
    best = None
    for cranks in (True, False):
        big.extra["cranks"] = cranks
        joints = JointModel.following(big, hardware)
        if joints.chirality is None:  # no layer offset clears a hub: no kit at any size
            return None
        evaluate(big, joints=joints)
        best = folded(big) if best is None else min(best, folded(big))
        if best < FOLDS_BELOW / 2:
            break
    return best


def folding_scale(linkage, hardware, upper=8.0, step=1.25, start=1.0, refine=6,
                  below=FOLDS_BELOW):
    """Smallest scale (>= ``start``, up to ``upper``) at which the linkage, scored with its
    hardware's thick parts, folds below ``below`` (default :data:`FOLDS_BELOW`) as its kit
    will; None if no scale up to ``upper`` does.

    Scales grow by ``step`` until one folds, then the last step is bisected
    ``refine`` times (geometrically). The hardware keeps its size while the
    linkage grows, so layers and joints take less of the motion.
    """
    def folds(k):
        r = folded_at(linkage, hardware, k)
        return r is not None and r < below

    k, prev = float(start), None
    while k <= upper * (1 + 1e-9):
        if folds(k):
            break
        prev, k = k, k * step
    else:
        return None
    if prev is not None:
        for _ in range(refine):
            mid = (prev * k) ** 0.5
            prev, k = (prev, mid) if folds(mid) else (mid, k)
    return k
