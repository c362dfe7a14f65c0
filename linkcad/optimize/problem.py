"""The annealing problem (paper 5.2): what a sample is, how it is checked and scored.

Objective E (lower is better), normalised by the original expanded
bounding-box volume V_0 so that temperatures do not depend on units:
``volume`` (the paper's): V(alpha*) / V_0; ``ratio``:
V(alpha*) / V(alpha_max) of the sample itself (with hardware, of its parts' box:
the kit's measure, :func:`linkcad.collision.thick_parts.parts_ratio`); ``angle``: alpha* (a larger
deployment angle theta* = 2 acos alpha* at the first collision is better).
alpha* is alpha_min when nothing collides. With hardware, alpha* is also
where thick parts first meet (:mod:`linkcad.collision.joint_ccd`: joints,
joints on bars and bars, as the bend models them, on layers whose offsets
follow the hub gaps), unless ``Limits.joint_contacts`` is off: bending
cannot undo those, so a zero-thickness optimum they block is lost in the
kit. Where they already overlap at alpha_max, E is multiplied by 1 + their
summed overlap depth over the joint diameter, which shows the chain the way
out; a sample overlapping deeper than the start is rejected (from a free
start, any).

Constraints (:class:`Limits`, each rejecting a sample): node within its move
radius of the user-given position, the radius shrinking with the node's
saliency (:mod:`linkcad.surface.saliency`); hinges and mid-track endpoints
(at alpha_max) within a distance of the surface; graph nodes apart by a
minimum; L within bounds; dihedral angles between the units at a track
above a minimum; a mechanical range that exists with the hardware; with
joint contacts, hubs the kit's layers can clear
(:func:`linkcad.linkage.hubs.hub_offset_table`); the symmetry plane kept
(mirror moves, :mod:`linkcad.graph.symmetry`).
"""

from dataclasses import dataclass, field

import numpy as np

from linkcad.collision.detector import CollisionDetector
from linkcad.collision.joint_ccd import earliest_joint_contact, overlap_depth
from linkcad.collision.thick_parts import JointModel, parts_ratio
from linkcad.errors import LinkcadError
from linkcad.graph.symmetry import plane_of, require_mirror_map
from linkcad.linkage.mechanics import unit_frames, unit_theta_ranges
from linkcad.linkage.model import build_linkage, dihedral_angles, node_unit_pairs, rebuild_linkage

# angle samples and bisection steps of the per-unit range while optimising
# (1 deg, then 2^-40 rad); the written result is rescored at design precision
RANGE_SAMPLING = (180, 40)


REJECTIONS = ("move_radius", "node_distance", "tracks", "length_bounds", "build",
              "mechanics", "surface_distance", "dihedral", "hubs", "joints")


@dataclass
class Limits:
    """Constraint thresholds, relative to the graph's own lengths."""
    move_radius: float = 0.35      # x mean incident edge length, for saliency 0
    saliency_weight: float = 0.7   # radius x (1 - weight x saliency)
    surface_distance: float = 0.25  # x mean edge length
    min_node_distance: float = 0.5  # x shortest original edge
    length_bounds: tuple = (0.12, 0.45)  # x shortest incident edge
    min_dihedral_deg: float = 15.0
    joint_contacts: bool = True  # with hardware: thick parts that meet end the motion


class Problem:
    """What stays fixed during the optimisation: surface, topology, limits.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    graph : linkcad.graph.LinkageGraph
        The user-given graph (positions and L are the starting point).
    linkage : linkcad.linkage.Linkage
        Built from ``graph`` (its directions start the solve).
    hardware : linkcad.presets.Hardware or None
    limits : Limits
    """

    def __init__(self, mesh, graph, linkage, hardware, limits=None):
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import shortest_path

        from linkcad.surface.proximity import SurfaceIndex
        from linkcad.surface.saliency import point_saliency

        self.mesh, self.hardware = mesh, hardware
        self.limits = limits or Limits()
        self.P0 = np.array(graph.nodes, float)
        self.E = np.asarray(graph.edges, np.int64)
        self.L0 = np.array(linkage.L[:len(self.P0)], float)
        self.n0 = np.array(linkage.n[:len(self.P0)], float)
        self.center = np.array(linkage.center, float)
        N = len(self.P0)
        length = np.linalg.norm(self.P0[self.E[:, 0]] - self.P0[self.E[:, 1]], axis=1)
        mean_inc = np.bincount(self.E.ravel(), np.repeat(length, 2), N) / np.maximum(
            np.bincount(self.E.ravel(), minlength=N), 1)
        lim = self.limits
        self.saliency = point_saliency(mesh, self.P0)
        self.radius = lim.move_radius * mean_inc * (1 - lim.saliency_weight * self.saliency)
        self.min_distance = lim.min_node_distance * length.min()
        self.surface_limit = lim.surface_distance * length.mean()
        adj = coo_matrix((np.ones(len(self.E)), (self.E[:, 0], self.E[:, 1])), shape=(N, N)).tocsr()
        self.hops = shortest_path(adj, unweighted=True, directed=False)
        self.plane = plane_of(graph.symmetry)
        self.mirror = require_mirror_map(self.P0, self.plane, float(mesh.extents.max()))
        self._surface = SurfaceIndex(mesh)  # exact closest points, ~40 us a call
        self.unit_pairs = node_unit_pairs(self.E, N)[0]  # the dihedral check
        self.V0 = float(linkage.bbox_volume(linkage.alpha_range[1]))
        # a check the given design already fails is relaxed to where it stands,
        # so that samples may not get worse on it (and the start is feasible)
        a_hi = linkage.alpha_range[1] if hardware is None else sampled_alpha_range(
            unit_frames(linkage), hardware)[2][1]  # the alpha_max the samples are checked at
        pts = np.vstack([linkage.hinges(a_hi), linkage.endpoints(a_hi)[N:].reshape(-1, 3)])
        self.surface_limit = max(self.surface_limit, float(self.surface_distance(pts).max()))
        self.min_dihedral = lim.min_dihedral_deg
        if len(self.unit_pairs):
            self.min_dihedral = min(self.min_dihedral, dihedral_min(linkage, self.unit_pairs))
        # the kit's stacking takes seconds, so samples get each node's offset from
        # its hubs' gaps (final_linkage restacks from those)
        self.joints = JointModel.following(linkage, hardware) if hardware is not None and \
            lim.joint_contacts else None
        # parts overlapping expanded: no sample may overlap deeper than the start
        # (so none at all from a start that is free)
        self.stuck_limit = 0.0 if self.joints is None else \
            overlap_depth(linkage, self.joints, a_hi) / (2 * self.joints.radius) * (1 + 1e-9)

    # the mesh travels as arrays: its caches (rtree) do not survive pickling
    # to worker processes or a Dask cluster
    def __getstate__(self):
        state = dict(self.__dict__)
        m = state.pop("mesh")
        state["_mesh_arrays"] = (np.asarray(m.vertices), np.asarray(m.faces))
        return state

    def __setstate__(self, state):
        import trimesh

        v, f = state.pop("_mesh_arrays")
        self.__dict__.update(state)
        self.mesh = trimesh.Trimesh(v, f, process=False)

    # -- geometry helpers --------------------------------------------------
    def project(self, points):
        return self._surface.closest(points)[0]

    def surface_distance(self, points):
        """Surface distances, mm: exact where above the limit, else upper bounds."""
        return self._surface.distance_bound(points, self.surface_limit)

    def tangent_step(self, i, rng, scale):
        """Gaussian step in the tangent plane at node i, mm."""
        n = self.n0[i]
        g = rng.normal(size=3) * scale
        return g - (g @ n) * n


@dataclass
class Sample:
    """One evaluated configuration."""
    P: np.ndarray
    L: np.ndarray
    n: np.ndarray
    energy: float
    alpha: float | None
    ratio: float
    linkage: object = field(repr=False, default=None)
    detector: object = field(repr=False, default=None)
    theta: tuple = field(repr=False, default=None)   # per-unit (lo, hi) rad
    frames: np.ndarray = field(repr=False, default=None)
    surface: tuple = field(repr=False, default=None)  # (points, distances) checked
    contact: object = field(repr=False, default=None)  # the thick parts' ContactSearch


def evaluate(problem, P, L, n, objective, base=None):
    """Build, check and score a configuration; (Sample, None) or (None, reason).

    ``base`` (a Sample of the same topology) lets the range and the CCD be
    updated incrementally: only units and arms that changed are recomputed.
    """
    try:
        if base is not None and base.linkage is not None:
            link = rebuild_linkage(base.linkage, P, n, L)  # only the changed edges
        else:
            link = build_linkage(P, problem.E, n, L, center=problem.center)
    except LinkcadError:
        return None, "build"
    frames = None if problem.hardware is None else unit_frames(link)  # only ranges use them
    if problem.hardware is None:
        lo_t, hi_t = np.zeros(link.n_units), np.full(link.n_units, np.pi)
        link.alpha_range = np.array([np.cos(hi_t.min() / 2), np.cos(lo_t.max() / 2)])
    else:
        base_t = None if base is None else (base.theta, base.frames)
        lo_t, hi_t, rng = sampled_alpha_range(frames, problem.hardware, base_t)
        if rng is None:
            return None, "mechanics"
        link.alpha_range = rng
    a_hi = link.alpha_range[1]
    mids = link.endpoints(a_hi)[len(P):].reshape(-1, 3)
    check = np.vstack([link.hinges(a_hi), mids])
    if base is not None and base.surface is not None and base.surface[0].shape == check.shape:
        dist, ask = carried_distances(problem, check, *base.surface)
        if len(ask):
            dist[ask] = problem.surface_distance(check[ask])
    else:
        dist = problem.surface_distance(check)
    if dist.max() > problem.surface_limit:
        return None, "surface_distance"
    if len(problem.unit_pairs) and dihedral_min(link, problem.unit_pairs) < problem.min_dihedral:
        return None, "dihedral"
    z = None if problem.joints is None else problem.joints.layer_rows(link)
    if problem.joints is not None and z is None:
        return None, "hubs"  # no layer offset clears a hub's units
    if base is not None and base.detector is not None:
        det = base.detector.copy()
        det.update(link)
    else:
        det = CollisionDetector(link)
    alpha, _ = det.earliest()
    stuck, contact = 0.0, None  # overlap at alpha_max (x a joint's size); the thick search
    if problem.joints is not None:
        a_j, _, _, contact = earliest_joint_contact(
            link, problem.joints, floor=alpha, bar_z=z, state=True,
            base=None if base is None else base.contact)
        if a_j is not None and (alpha is None or a_j > alpha):
            alpha = a_j
            if a_j >= a_hi:
                if overlap_at_start(problem, contact) > problem.stuck_limit:
                    return None, "joints"  # (a lower bound of stuck: no need of the whole sum)
                stuck = overlap_depth(link, problem.joints, a_hi, st=contact.rows) / (
                    2 * problem.joints.radius)
                if stuck > problem.stuck_limit:
                    return None, "joints"
    a = link.alpha_range[0] if alpha is None else alpha
    vol = float(link.bbox_volume(a))
    # with hardware, the kit's measure: its parts' box, as the user reads it
    ratio = vol / float(link.bbox_volume(a_hi)) if contact is None else \
        parts_ratio(link, problem.joints, a, st=contact.rows)
    energy = {"volume": vol / problem.V0, "ratio": ratio, "angle": float(a)}[objective]
    energy *= 1.0 + stuck  # so that the chain can work its way out
    return Sample(P, L, n, energy, alpha, ratio, link, det, (lo_t, hi_t), frames,
                  (check, dist), contact), None


def overlap_at_start(problem, contact):
    """The overlap at alpha_max of the pairs a thick-part search found in contact there,
    over the joint diameter: a lower bound of the ``stuck`` measure (:func:`overlap_depth`
    sums every pair), which rejects most stuck samples without that sum's full sweep.

    Parameters
    ----------
    contact : linkcad.collision.joint_ccd.ContactSearch
        The sample's search; its hits at its ``p0`` (alpha_max) are the pairs.
    """
    from linkcad.collision.joint_kernels import pairs_depth

    h = contact.hits
    at = h[h[:, 0] <= contact.p0]
    if not len(at):
        return 0.0
    st, j = contact.rows, problem.joints
    pairs = np.unique(at[:, 1:].astype(np.int64), axis=0)
    d = pairs_depth(*st[:9], j.radius, j.bar_pairs, j.stack is not None, pairs, contact.p0)
    return d / (2 * j.radius)


def carried_distances(problem, points, old_points, old_bounds):
    """Surface-distance bounds of ``points`` carried from a base's, and the points to ask.

    The distance to a surface moves no faster than the point: a moved point's bound is
    its base's plus its step, mm, and only a point whose carried bound exceeds the limit
    is asked again (:meth:`Problem.surface_distance`: exact above the limit), so the
    bounds keep its contract and ``max > limit`` decides as the query would. On the
    sphere's samples the alpha_max hinges all move when the limiting unit does.

    Returns
    -------
    bounds : (n,) float, mm
    ask : (m,) int
        The points whose bound must be queried.
    """
    step = np.sqrt(((points - old_points) ** 2).sum(axis=1))
    # (a hair over the step, so that the sum's rounding cannot bring it under the distance)
    hair = step * (1 + 1e-12) + 1e-12 * problem.surface_limit
    bounds = old_bounds + np.where(step > 0, hair, 0.0)
    return bounds, np.flatnonzero(bounds > problem.surface_limit)


def sampled_alpha_range(frames, hardware, base=None):
    """Per-unit theta ranges at the optimiser's sampling and the linkage's alpha range.

    Parameters
    ----------
    frames : (U, 2, 2) float, mm
        :func:`linkcad.linkage.mechanics.unit_frames` of the linkage.
    base : ((lo, hi), frames) or None
        A previous sample's ranges and frames: only units whose frames
        changed are recomputed.

    Returns
    -------
    lo_t, hi_t : (U,) float, rad
    alpha_range : (2,) float, or None when no common range exists
    """
    if base is None:
        lo_t, hi_t = unit_theta_ranges(frames, hardware, *RANGE_SAMPLING)
    else:
        lo_t, hi_t, old = base[0][0].copy(), base[0][1].copy(), base[1]
        ch = np.flatnonzero(np.any(frames != old, axis=(1, 2)))
        if len(ch):
            lo_t[ch], hi_t[ch] = unit_theta_ranges(frames[ch], hardware, *RANGE_SAMPLING)
    if np.isnan(lo_t).any() or not lo_t.max() < hi_t.min():
        return lo_t, hi_t, None
    return lo_t, hi_t, np.array([np.cos(hi_t.min() / 2), np.cos(lo_t.max() / 2)])


def dihedral_min(linkage, unit_pairs):
    """Smallest dihedral angle at a node (:func:`dihedral_angles`), deg."""
    return float(dihedral_angles(linkage, unit_pairs).min())


def initial_sample(problem, objective, P=None, L=None, n=None):
    s, why = evaluate(problem, problem.P0 if P is None else P, problem.L0 if L is None else L,
                      problem.n0 if n is None else n, objective)
    if s is None:
        raise LinkcadError(f"the starting linkage fails the {why} check", item="linkage.json",
                           fix="relax the limits or redesign the graph")
    return s


def length_bounds(problem, P):
    length = np.linalg.norm(P[problem.E[:, 0]] - P[problem.E[:, 1]], axis=1)
    short = np.full(len(P), np.inf)
    np.minimum.at(short, problem.E[:, 0], length)
    np.minimum.at(short, problem.E[:, 1], length)
    lo, hi = problem.limits.length_bounds
    return lo * short, hi * short
