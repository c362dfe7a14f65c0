"""The fabrication stage: linkage -> layers and joints -> parts -> solids -> verified kit.

Pure: no files, no printing (:mod:`linkcad.cli.kit` writes the kit).
"""

from dataclasses import dataclass, field

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.kit.clearance import Clearance
from linkcad.kit.envelope import envelope_range, theta_grid
from linkcad.kit.parts import build_model, instance_poses
from linkcad.kit.make import make_parts
from linkcad.kit.plates import require_printable
from linkcad.linkage.layers import (node_chirality, recorded_layers, recorded_stagger, stacking,
                                    straight_units)


@dataclass
class Kit:
    """A verified kit.

    Attributes
    ----------
    model : linkcad.kit.parts.KitModel
    solids : dict label -> build123d.Solid
        Engraved parts, each in its own frame.
    meshes : dict label -> trimesh.Trimesh
        Unengraved check meshes (conservative), own frames.
    claim : (2,) float or None
        The interference-free alpha range the kit claims.
    report : linkcad.kit.clearance.Report or None
    true_range : (2,) float or None
        Where the exact check of the solids stays clean (down from alpha_max).
    flagged : bool
    messages : list of str
        Why the kit is flagged (parts and alpha).
    notes : list of str
        What the claim rests on when it is not the capsule model.
    """

    model: object
    solids: dict
    meshes: dict
    claim: object
    report: object
    true_range: object
    flagged: bool
    blocker: object = None
    ratio_model: float = None
    ratio_solids: float = None
    messages: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    laid: dict = field(default_factory=dict)  # label -> on the plate (kit.plates), once


def range_floor(linkage, hw=None):
    """Lowest alpha the kit may claim: alpha_min; bent bars pass around the joint that
    ends a straight bar's range, so theirs goes on to where a unit's two endpoint
    joints meet, as the bend did (:func:`linkcad.linkage.mechanics.joint_limit`)."""
    lo = float(linkage.alpha_range[0])
    if linkage.polylines and hw is not None:
        from linkcad.linkage.mechanics import joint_limit

        lo = min(lo, joint_limit(linkage, hw))
    return lo


def model_floor(linkage, hw=None):
    """Lowest alpha the zero-thickness model allows: the earliest collision or
    :func:`range_floor`."""
    from linkcad.collision.detector import earliest_collision

    a_star, _ = earliest_collision(linkage)
    return max(range_floor(linkage, hw), a_star or 0.0)


def best_stacking(linkage, hw, lo):
    """Try the recorded layers, uniform and max-cut node chirality; keep the one
    whose capsules' parts fold to the smallest ratio (at their first contact).

    Bent bars keep the layers they were bent on (``deform.chirality``); an
    optimised linkage first tries the layers it was scored on
    (:func:`linkcad.linkage.layers.recorded_layers`). Straight bars are ranked on
    the thick-part model, whose first contact is the capsules' claim
    (:mod:`linkcad.collision.thick_parts`), so the envelope runs once.
    """
    err, found = None, []
    bent = linkage.extra.get("deform", {}).get("chirality") if linkage.polylines else None
    rec = recorded_layers(linkage)
    if rec is not None:
        rec = rec + (recorded_stagger(linkage),)
    if bent is not None:
        bent = np.asarray(bent, float)
        same = rec is not None and np.array_equal(rec[0], bent)
        choices = ([rec] if same else []) + [(bent, None, None)]
    else:
        choices = ([rec] if rec is not None else []) + [(np.ones(linkage.n_tracks), None, None),
                                                         (None, None, None)]
    contact = []
    for chi, start, stagger in choices:
        if chi is None:  # max-cut, on the straight units of the stackings so far
            chi = node_chirality(linkage, straight_units(linkage, found[-1][1]) if found
                                 else None)
        try:
            found.append((chi, stacking(linkage, hw, chirality=chi, start=start,
                                        stagger=stagger)))
        except LinkcadError as e:  # (recorded offsets above a hub's feasible interval)
            err = e
            continue
        if not linkage.polylines and len(choices) > 1:
            contact.append(_thick_contact(linkage, hw, *found[-1], lo))
    if not found:
        raise err
    if contact and len(found) > 1:
        # by the ratio the user reads, not the contact's alpha: layers that fold further
        # may fill a larger box (the potato's max-cut 0.483 at alpha_min, its recorded
        # layers 0.459 at 0.655); the first of equals: the design's choice
        ratio = np.round([c[1] for c in contact], 9)
        found = [found[int(np.argmin(ratio))]]
    best = None
    for chi, st in found:
        model = build_model(linkage, st, hw)
        claim, blocker = envelope_range(model, linkage, hw, lo)
        score = -np.inf if claim is None else -claim[0]
        if best is None or score > best[0]:
            best = (score, model, claim, blocker)
        if claim is not None and np.isclose(claim[0], lo):
            break
    return best[1:]


def _thick_contact(linkage, hw, chi, st, lo):
    """(alpha, ratio): the first contact of the kit's capsules on these layers (lo when
    none above it) and their parts' ratio there
    (:func:`linkcad.collision.thick_parts.parts_ratio`)."""
    from linkcad.collision.joint_ccd import earliest_joint_contact
    from linkcad.collision.thick_parts import JointModel, parts_ratio

    model = JointModel.on(st, chi, hw)
    a = earliest_joint_contact(linkage, model, floor=lo)[0]
    a = lo if a is None else a
    return a, parts_ratio(linkage, model, a)


def solids_bbox_volume(model, hulls, linkage, alpha):
    """Bounding-box volume of all posed solids, mm^3.

    ``hulls``: label -> (k, 3) convex-hull vertices of each part (its frame).
    """
    poses = instance_poses(model, linkage, alpha)
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for ins, T in zip(model.instances, poses):
        v = hulls[ins.label] @ T[:3, :3].T + T[:3, 3]
        lo, hi = np.minimum(lo, v.min(0)), np.maximum(hi, v.max(0))
    return float(np.prod(hi - lo))


def build_kit(linkage, hw, samples=32, workers=2, progress=None, extend=8):
    """Parts, solids and the clearance proof of a linkage's kit.

    Parameters
    ----------
    samples : int
        Alphas of the exact check across the claimed range (>= 32 by default).
    extend : int
        Extra exact checks below the claim to locate the solids' true limit.
    progress : callable(stage: str, done: int, total: int) or None

    Raises
    ------
    LinkcadError
        When a printed part fits the build plate at no turn (``hw.plate``), as soon as
        the parts are made.
    """
    say = progress or (lambda *a: None)
    lo = model_floor(linkage, hw)
    say("layers", 0, 1)
    model, claim, blocker = best_stacking(linkage, hw, lo)
    solids, meshes = make_parts(model.parts, hw, workers,
                                lambda d, n: say("solids", d, n))
    # a part no plate holds fails the kit: before the proof, not after it
    kit = Kit(model, solids, meshes, None, None, None, True, blocker)
    require_printable(kit, hw)
    messages, notes = [], staggered_notes(linkage, model.stacking)
    a_max = model.alpha_max
    with Clearance(model, linkage, meshes, hw.clearance, workers) as exact:
        claim, report, true_range = _verify(exact, claim, lo, range_floor(linkage, hw),
                                            samples, extend, say, messages, notes)
    flagged = not report.ok or claim is None
    if report.interferences or report.clearance_violations:
        first = max(report.interferences + report.clearance_violations, key=lambda f: f.alpha)
        ia, ib = model.instances[first.a], model.instances[first.b]
        what = (f"{ia.label} ({_where(ia)}) and {ib.label} ({_where(ib)}) at alpha = "
                f"{first.alpha:.4f} (volume {first.volume:.3f} mm^3, gap {first.gap:.3f} mm)")
        if claim is None:  # the capsules met at alpha_max and the solids confirm it
            messages.append(f"the solids meet already expanded, as the model's parts do: "
                            f"{what}; the hub layer offsets are too large for this size: try "
                            "a larger --size (the built-in sphere kit passes at 400 mm with M3)")
        else:
            messages.append(f"solids collide where the model said they would not: {what}")
    hulls = {k: np.asarray(m.convex_hull.vertices) for k, m in meshes.items()}
    v_max = solids_bbox_volume(model, hulls, linkage, a_max)
    kit = Kit(model, solids, meshes, claim, report, true_range, flagged, blocker,
              messages=messages, notes=notes, laid=kit.laid)
    if claim is not None:
        from linkcad.optimize.objective import contraction

        kit.ratio_model = contraction(linkage, claim[0])[1]
        kit.ratio_solids = solids_bbox_volume(model, hulls, linkage, claim[0]) / v_max
    from linkcad.optimize.objective import FOLDS_BELOW

    if kit.ratio_solids is None or not kit.ratio_solids < FOLDS_BELOW:
        kit.flagged = True
        got = "does not fold" if kit.ratio_solids is None else \
            f"contracts only to {kit.ratio_solids:.3f} of its volume"
        kit.messages.append(f"the kit {got} (under {1 - FOLDS_BELOW:.0%}): its parts meet at "
                            f"alpha {claim[0] if claim is not None else model.alpha_max:.4f}; "
                            "design it larger (linkcad build without --size finds the size), "
                            "or optimise it")
    return kit


def staggered_notes(linkage, stacking):
    """One line per node whose hub is staggered (:mod:`linkcad.linkage.stagger`): the
    makers' note that its pins' bosses differ in length."""
    if stacking.stagger is None:
        return []
    from linkcad.linkage.nodes import node_track_of_units

    k = node_track_of_units(linkage)
    out = []
    for t in np.unique(k[stacking.stagger > 0]):
        D = stacking.D[t] + stacking.stagger[k == t]
        out.append(f"node {int(linkage.track_node[t])}: its units are too close round its "
                   f"track for one layer offset, so its hubs are staggered (offsets "
                   f"{D.min():.1f}-{D.max():.1f} mm: each pin's boss has its own length)")
    return out


def _verify(exact, claim, lo, floor, samples, extend, say, messages, notes):
    """(claim, report, true_range) of the exact check (a :class:`Clearance`); the walk
    below the claim goes down to ``floor`` at most."""
    if claim is None:
        claim, report, msg = _exact_claim(exact, lo, samples, say)
        (messages if claim is None else notes).append(msg)
    else:
        report = exact.check(theta_grid(claim[0], claim[1], samples),
                             progress=lambda d, n: say("clearance", d, n))
    if not (report.ok and claim is not None):
        return claim, report, None
    true_range = np.array(claim, float)
    alphas = report.alphas
    step = abs(alphas[-2] - alphas[-1]) if len(alphas) > 1 else 0.05
    true_range[0] = _walk_down(exact, claim[0], step, floor, extend)
    return claim, report, true_range


def _walk_down(exact, a, step, floor, extend, bisect=5):
    """Lowest alpha below ``a`` (in ``step``s, then bisected) where the solids stay clean."""
    for _ in range(extend):
        nxt = max(a - step, floor)
        if nxt >= a - 1e-12:
            break
        if exact.check([nxt]).ok:
            a = nxt
            continue
        bad = nxt
        for _ in range(bisect):
            mid = 0.5 * (a + bad)
            a, bad = (mid, bad) if exact.check([mid]).ok else (a, mid)
        break
    return a


def _exact_claim(exact, lo, samples, say, chunk=4):
    """When the capsules meet at alpha_max: claim the run of exact-clean samples from the top.

    Samples are checked from alpha_max down, a few at a time, stopping at the
    first that fails. Between samples nothing is proven by a conservative model
    here, so the note says so; the claim ends at the last clean sample, refined
    towards the first failure by bisection.
    """
    from linkcad.kit.clearance import Report

    a_max = exact.model.alpha_max
    alphas = theta_grid(lo, a_max, samples)
    first = exact.check(alphas[:1])
    if not first.ok:
        return None, first, ("parts meet at alpha_max in the conservative capsule model and "
                             "the exact check of the solids confirms it")
    clean, bad = [alphas[0]], None
    pairs, same, swept, secs = (first.pairs_checked, first.pairs_congruent, first.pairs_swept,
                                first.seconds)
    for s in range(1, len(alphas), chunk):
        part = alphas[s:s + chunk]
        rep = exact.check(part)
        pairs, same, swept = (pairs + rep.pairs_checked, same + rep.pairs_congruent,
                              swept + rep.pairs_swept)
        secs += rep.seconds
        say("clearance", min(s + chunk, len(alphas)), len(alphas))
        failed = {f.alpha for f in rep.interferences + rep.clearance_violations}
        for a in part:
            if a in failed:
                bad = a
                break
            clean.append(a)
        if bad is not None:
            break
    a = clean[-1]
    if bad is not None:
        a = _walk_down(exact, a, a - bad, lo, 1)
    kept = Report(np.array(clean), pairs, pairs_congruent=same, pairs_swept=swept)
    kept.seconds = secs
    msg = (f"the conservative capsule model meets at alpha_max; the claim [{a:.4f}, "
           f"{a_max:.4f}] rests on {len(clean)} exact samples of the solids only")
    return np.array([a, a_max]), kept, msg


def _where(ins):
    mw = ins.moves_with
    if "bar" in mw:
        return f"bar {mw['bar']}"
    if "endpoint" in mw:
        return f"endpoint {mw['endpoint']}"
    return f"hinge {mw['hinge']}"
