"""Bent bars (paper 5.3): the particle-chain model of the bars in their rigid frames.

Each bar arm is a chain of particles from its endpoint joint to its hinge;
the two ends are fixed, the inner particles move in the bar's own frame
(world coordinates at alpha_max; a bar moves rigidly, so a particle at alpha
is ``R_b(alpha) x + t_b(alpha)``, see :func:`linkcad.linkage.motion.bar_motion`).

The residuals are in :mod:`linkcad.deform.energies`, the steps and their
solve in :mod:`linkcad.deform.solve`.

Particle radii: inner particles the half thickness of the bar section (the
profile is width x thickness from the hardware preset); end particles the
joint radius. Pairs that never count are those of the CCD (same bar, same
unit, the two units of one edge, arms sharing an endpoint joint).

Layers (paper Fig. 11): each chain sits on its bar's layer, offset along its
unit's plane normal by the kit's stacking rule (:mod:`linkcad.linkage.layers`), so
the straight thick bars do not meet where the kit keeps them apart. A bar's
motion turns about that normal, so the offset is carried rigidly.

Bars and joints of one unit (paper Fig. 10b): a unit's two bars lie on
adjacent layers and never meet, but an endpoint joint spans its stack and
can block the other bar. Those pairs (an endpoint particle of one bar, an
inner particle of the other) count with the in-plane distance and the
mechanical rule's reach ``r + width / 2 + clearance``
(:mod:`linkcad.linkage.mechanics`): straight bars stop where the mechanical range
ends, and a bent bar can pass around the joint, down to where the unit's
two endpoint joints meet (:func:`linkcad.linkage.mechanics.joint_limit`).
"""

import functools
from dataclasses import dataclass

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.linkage.motion import bar_motion


@dataclass
class Limits:
    """When a bend is no longer printable (mm, 1/mm)."""

    max_deviation: float = 3.0  # from the straight arm
    max_curvature: float = 1.0 / 30.0  # 1 / smallest bend radius
    #: off its layer along the unit's normal; None: half the hardware's axial gap, so
    #: that two bars on adjacent layers (a unit's pair, a stack) cannot bend into each
    #: other, which the particles (spheres of the half thickness) do not see
    max_out_of_plane: float = None


@dataclass
class Chains:
    """Particle chains of a linkage.

    Attributes
    ----------
    X0 : (C, m + 1, 3) float, mm
        Rest (straight) particles, world at alpha_max; chain 2b + k runs from
        bar b's end k to its hinge.
    radius : (C, m + 1) float, mm
    arm : (C, 4) int
        (track, side, bar, unit) of each chain.
    """

    X0: np.ndarray
    radius: np.ndarray
    arm: np.ndarray
    edge: np.ndarray
    alpha_max: float
    offset: np.ndarray = None  # (C, m + 1, 3) mm: the particles' layer offsets (in X0)
    normal: np.ndarray = None  # (C, 3): its unit's plane normal (world, fixed)
    unit_reach: float = 0.0  # mm: joint-to-other-bar reach in a unit (0: not counted)
    unit_pairs: np.ndarray = None  # (n, 2) flat particle ids of those pairs
    layer_room: float = None  # mm a bar may leave its layer (None: not penalised)

    @property
    def n_free(self):
        return self.X0.shape[0] * (self.X0.shape[1] - 2)

    @functools.cached_property
    def rest_length(self):
        """(C, m) float, mm: the rest segments' lengths."""
        return np.linalg.norm(np.diff(self.X0, axis=1), axis=2)

    @functools.cached_property
    def rest_bend(self):
        """(C, m - 1, 3) float, 1/mm: the rest chains' curvature binormals
        (:func:`bend_vectors`; zero on a straight arm, a cranked arm's ramp is bent)."""
        return bend_vectors(self.X0, self.rest_length)


def bend_vectors(X, l0):
    """Discrete curvature binormals ``2 e0 x e1 / (l0_prev l0_next + e0 . e1)`` at the inner
    particles of chains X (C, P, 3) with rest segment lengths l0 (C, P - 1), (C, P - 2, 3)."""
    e = np.diff(X, axis=1)
    a, b = e[:, :-1], e[:, 1:]
    return 2 * np.cross(a, b) / (l0[:, :-1] * l0[:, 1:] + np.sum(a * b, axis=2))[..., None]


@dataclass
class CrankedLayers:
    """The kit's layers (:meth:`linkcad.linkage.layers.Stacking.z_rows`) and cranks
    (:func:`linkcad.linkage.cranks.bar_cranks` form: {bar: (end, dz, a1, a2)})."""

    z: np.ndarray  # (B, 3) mm
    cranks: dict
    normal: np.ndarray  # (B, 3)

    def particles(self, X0, starts, bars):
        """(C, m + 1, 3) offsets of chain particles X0 (chain 2b + k from bar b's end k)."""
        from linkcad.linkage.cranks import crank_lift

        d = np.linalg.norm(X0 - starts[:, None], axis=2)  # from the chain's end
        z = np.repeat(self.z[bars, 2][:, None], X0.shape[1], axis=1)
        for c, b in enumerate(bars):
            cr = self.cranks.get(int(b))
            if cr is None or cr[0] != c % 2:
                continue
            end, dz, a1, a2 = cr
            z[c] = z[c] + dz * crank_lift(d[c], a1, a2)
        return z[..., None] * self.normal[bars][:, None]


def make_chains(linkage, hw, segments=None, bar_offset=None):
    """Straight chains, ``segments`` per arm (default: particles no further apart than
    their radius along the longest arm, so each chain is a closed tube).

    Parameters
    ----------
    bar_offset : (B, 3) float, mm, :class:`CrankedLayers` or None
        Each bar's layer offset (along its unit's plane normal), or the kit's
        layers with their cranks (:func:`layer_offsets`); None: all on their unit
        planes.
    """
    a = float(linkage.alpha_range[1])
    pts = linkage.bar_points(a)
    if segments is None:
        longest = max(np.linalg.norm(pts[:, 0] - pts[:, 1], axis=1).max(),
                      np.linalg.norm(pts[:, 2] - pts[:, 1], axis=1).max())
        segments = max(4, int(np.ceil(longest / (hw.bar_thickness / 2))))
    s = np.linspace(0.0, 1.0, segments + 1)[None, :, None]
    starts = np.stack([pts[:, 0], pts[:, 2]], axis=1).reshape(-1, 3)
    hinge = np.repeat(pts[:, 1], 2, axis=0)
    X0 = starts[:, None] + s * (hinge - starts)[:, None]
    radius = np.full(X0.shape[:2], hw.bar_thickness / 2)
    radius[:, [0, -1]] = hw.joint_radius
    b = np.repeat(np.arange(linkage.n_bars), 2)
    ends = linkage.bar_ends.reshape(-1, 2)
    arm = np.column_stack([ends, b, linkage.bar_unit[b]])
    if isinstance(bar_offset, CrankedLayers):
        off = bar_offset.particles(X0, starts, b)
    else:
        off = np.zeros((len(b), 3)) if bar_offset is None else np.asarray(bar_offset, float)[b]
        off = np.repeat(off[:, None], X0.shape[1], axis=1)
    ch = Chains(X0 + off, radius, arm, arm[:, 3] // 2, a, offset=off,
                normal=linkage.plane_normal[arm[:, 3]],
                unit_reach=hw.joint_radius + hw.bar_width / 2 + hw.clearance)
    ch.unit_pairs = _unit_pairs(ch)
    return ch


def _unit_pairs(ch):
    """Endpoint particle of each chain against the inner particles of the other bar of
    its unit, (n, 2) flat ids (chains 2b, 2b + 1 are bar b; bars of a unit differ)."""
    C, P = ch.X0.shape[:2]
    out = []
    inner = np.arange(1, P - 1)
    for c in range(C):
        others = np.flatnonzero((ch.arm[:, 3] == ch.arm[c, 3]) & (ch.arm[:, 2] != ch.arm[c, 2]))
        for o in others:
            out.append(np.column_stack([np.full(len(inner), c * P), o * P + inner]))
    return np.concatenate(out) if out else np.zeros((0, 2), int)


def pair_reach(ch, i, j):
    """Uninflated contact distance of particle pairs (flat ids), and which are
    joint-to-bar pairs inside one unit (measured in the unit's plane)."""
    P = ch.X0.shape[1]
    rad = ch.radius.ravel()
    same = ch.arm[i // P, 3] == ch.arm[j // P, 3]
    return np.where(same, ch.unit_reach, rad[i] + rad[j]), same


def pair_diff(ch, flat, i, j, same):
    """Particle differences, in-plane for the pairs inside one unit."""
    diff = flat[i] - flat[j]
    if same.any():
        n = ch.normal[i[same] // ch.X0.shape[1]]
        diff[same] -= np.sum(diff[same] * n, axis=1)[:, None] * n
    return diff


def never_count(ch, ci, cj):
    """Chain pairs (arrays) that never count: same bar/unit/edge or a shared endpoint."""
    A, B = ch.arm[ci], ch.arm[cj]
    return (A[:, 2] == B[:, 2]) | (A[:, 3] == B[:, 3]) | (ch.edge[ci] == ch.edge[cj]) | \
        ((A[:, 0] == B[:, 0]) & (A[:, 1] == B[:, 1]))


def unpack(ch, z, active=None, base=None):
    """Particles (C, P, 3) from the free variables ``z`` of the ``active`` chains
    (default all); the other chains as in ``base`` (default straight)."""
    X = (ch.X0 if base is None else base).copy()
    rows = slice(None) if active is None else active
    X[rows, 1:-1] = z.reshape(len(X) if active is None else len(active), -1, 3)
    return X


def free_index(ch, active=None):
    """Variable index of (chain, particle) or -1 for fixed ends and chains not in
    ``active`` (default all), (C, m + 1)."""
    C, P = ch.X0.shape[:2]
    active = np.arange(C) if active is None else np.asarray(active)
    idx = -np.ones((C, P), int)
    idx[active, 1:-1] = np.arange(len(active) * (P - 2)).reshape(len(active), P - 2)
    return idx


def n_vars(ch, active):
    C, P = ch.X0.shape[:2]
    return 3 * (P - 2) * (C if active is None else len(active))


def active_chains(ch, X, terms):
    """Chains the solve must move: those in a collision term, and those bent.

    Chains interact only through collision terms, so any other chain's
    optimum is its rest shape, where it stays (the solve then costs what the
    contacts cost, not what the linkage's size does).
    """
    P = ch.X0.shape[1]
    ids = [np.asarray(p).ravel() // P for p, _ in terms]
    bent = np.flatnonzero(np.any(X != ch.X0, axis=(1, 2)))
    return np.unique(np.concatenate(ids + [bent]).astype(int))


def layer_offsets(linkage, hw):
    """The bars' layers and cranks from the kit's stacking rule.

    Returns
    -------
    offset : CrankedLayers
    chirality : (T,) float
        The node chirality used (:func:`linkcad.linkage.layers.first_stacking`: the
        recorded layers, counter-clockwise everywhere, else max-cut).

    Raises
    ------
    LinkcadError
        When the stacking rule cannot clear a node's hubs with either choice
        (the kit could not be built either).
    """
    from linkcad.linkage.cranks import bar_cranks
    from linkcad.linkage.layers import first_stacking

    st, chi = first_stacking(linkage, hw)
    return CrankedLayers(st.z_rows, bar_cranks(linkage, st, hw),
                         linkage.plane_normal[linkage.bar_unit]), chi


def layers_or_planes(linkage, hw):
    """:func:`layer_offsets`, or (None, None) and the reason when the kit cannot
    stack the linkage (the bars are then bent on their unit planes)."""
    try:
        return (*layer_offsets(linkage, hw), None)
    except LinkcadError as e:
        return None, None, str(e)


# -- collision residuals --------------------------------------------------------
def posed(ch, X, motion):
    """Particles at a pose: motion (B, 4, 4) of the bars, X (C, P, 3) -> (C, P, 3)."""
    M = motion[ch.arm[:, 2]]
    return np.einsum("cij,cpj->cpi", M[:, :3, :3], X) + M[:, None, :3, 3]


def joint_pairs(ch, pairs):
    """Which particle pairs are fixed particles (endpoint joints, hinges) on both sides."""
    k = np.asarray(pairs) % ch.X0.shape[1]
    fixed = (k == 0) | (k == ch.X0.shape[1] - 1)
    return fixed[:, 0] & fixed[:, 1]


def bbox_volume(ch, linkage, X, alpha):
    """Bounding-box volume of all particles (with their radii) at alpha, mm^3."""
    Xa = posed(ch, X, bar_motion(linkage, ch.alpha_max, alpha)).reshape(-1, 3)
    r = ch.radius.ravel()[:, None]
    return float(np.prod((Xa + r).max(0) - (Xa - r).min(0)))


def polylines(ch, X):
    """Per bar: end0 ... hinge ... end1 (world at alpha_max), {b: (2m + 1, 3)}."""
    out = {}
    if ch.offset is not None:
        X = X - ch.offset  # centrelines: the kit adds its own layer offsets
    for b in range(ch.X0.shape[0] // 2):
        out[b] = np.vstack([X[2 * b], X[2 * b + 1][::-1][1:]])
    return out
