"""The Python API: the pipeline in a few calls, for notebooks and scripts.

>>> import linkcad
>>> d = linkcad.design("cube", hardware="m3")          # mesh + graph -> tracks -> linkage
>>> round(d.contraction_ratio, 4) < 1
True

``folding_size`` finds the smallest size at which a kit folds;
``reposition`` (paper 5.2), ``bend`` (paper 5.3) and ``build_kit`` take a
:class:`Design` and return a new one (or a kit); ``save`` and ``load_design``
read and write the stage files (``graph.json``, ``linkage.json``) that the
command line uses, so a notebook and ``linkcad`` can hand runs to each other.
The command line is a thin layer over these functions.
"""

import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.optimize.graphs import (FOLD_SLACK, NODE_COUNTS, automatic_candidates,  # noqa: F401
                                     builtin_or_automatic, coarsest_needed, graph_for)


@dataclass
class Design:
    """A linkage on its surface, with what it was made from.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        The prepared surface, mm (centred, longest side ``size``).
    graph : linkcad.graph.model.LinkageGraph
    linkage : linkcad.linkage.model.Linkage
        Scored: ``linkage.extra`` holds ``collision`` and ``contraction_ratio``.
    hardware : linkcad.presets.Hardware or None
        None: ideal joints (geometry only).
    meta : dict
        ``shape`` or ``mesh`` (path) and ``size``, as ``graph.json`` records them.
    """
    mesh: object
    graph: object
    linkage: object
    hardware: object = None
    meta: dict = field(default_factory=dict)

    @property
    def collision(self):
        """The earliest collision: ``{"alpha", "bars", "kind", "arms"}`` (alpha None: none)."""
        return self.linkage.extra.get("collision")

    @property
    def contraction_ratio(self):
        """V(alpha*) / V(alpha_max), bounding boxes of all joints."""
        return self.linkage.extra.get("contraction_ratio")

    def save(self, folder, force=False):
        """Write ``graph.json`` and ``linkage.json`` into a run folder, together.

        The folder must be new, empty or a run (``run.json``; ``force``: any
        folder, adding only the run's files). What later stages wrote there
        (optimised design, bend, kit) is moved to ``previous/``; the names moved
        are returned with the folder.

        Returns
        -------
        folder : Path
        retired : list of str
        """
        from linkcad import rundir

        folder = rundir.claim(folder, force)
        retired = rundir.commit(folder, "design", stage_files(self.graph, self.linkage,
                                                               self.meta, folder, self.mesh),
                                retire=rundir.later_outputs(folder, "design"))
        return folder, retired


def hardware_preset(name):
    """A hardware preset by name or .toml path; None for ``"none"`` or None (ideal joints)."""
    from linkcad.presets import Hardware, load_hardware

    if name is None or isinstance(name, Hardware):
        return name
    return None if name == "none" else load_hardware(name)


def surface(shape_or_mesh, size=200.0, thicken=None):
    """(mesh, built-in graph or None, meta) for a built-in shape name or a mesh path.

    The mesh is centred and scaled so its longest bounding-box side is ``size`` mm;
    ``thicken`` (mm) offsets a mesh outwards by that much at that size
    (:func:`linkcad.surface.thicken.thickened`; ``meta["thicken"]``).
    """
    from linkcad.graph.shapes import SHAPES, builtin_shape
    from linkcad.surface.mesh import load_mesh, prepare_mesh

    spec = str(shape_or_mesh)
    if spec in SHAPES:
        if thicken:
            raise LinkcadError("a built-in shape is not thickened", item="--thicken",
                               fix="leave --thicken out, or give a mesh file")
        mesh, graph = builtin_shape(spec, size=size)
        return mesh, graph, {"shape": spec, "size": float(size)}
    if not Path(spec).exists() and os.sep not in spec and "." not in spec:
        raise LinkcadError(f"{spec!r} is neither a built-in shape nor a file", item="SHAPE_OR_MESH",
                           fix=f"use one of {sorted(SHAPES)} or a mesh path")
    mesh = prepare_mesh(load_mesh(spec), size=size, source=spec)
    meta = {"mesh": str(Path(spec).resolve()), "size": float(size)}
    if thicken:
        from linkcad.surface.thicken import thickened

        mesh, meta["thicken"] = thickened(mesh, float(thicken), source=spec), float(thicken)
    return mesh, None, meta


def surface_and_graph(shape_or_mesh, size, hw, graph=None, nodes=None, max_valence=4,
                      thicken="auto"):
    """(mesh, meta, graph, source): :func:`surface` and :func:`graph_for`.

    ``thicken``: mm, 0 for none, or "auto": a mesh's automatic graph with hardware,
    when none is near folding at the size, goes on the mesh thickened by the least
    offset that brings one near (:func:`linkcad.optimize.graphs.thickened_graph`).
    """
    from linkcad.optimize.graphs import thickened_graph

    auto = thicken == "auto"
    mesh, builtin, meta = surface(shape_or_mesh, size, None if auto else thicken)
    if auto and builtin is None and hw is not None and graph is None and nodes is None:
        mesh, g, r = thickened_graph(mesh, hw, max_valence, source=str(shape_or_mesh))
        if r is not None:
            meta["thicken"] = r
        return mesh, meta, g, "automatic graph"
    g, source = graph_for(mesh, builtin, graph, nodes, max_valence, hw)
    return mesh, meta, g, source


def design(shape_or_mesh, graph=None, size=200.0, hardware="m3", nodes=None, max_valence=4,
           surface_tol=None, allow_components=False, thicken="auto"):
    """Paper 3-4: a graph on the surface -> tracks -> a scored 3D linkage.

    Parameters
    ----------
    shape_or_mesh : str or Path
        A built-in shape (``linkcad.shapes()``) or a mesh file (OBJ/STL/PLY/OFF/GLB).
    graph : LinkageGraph, str, Path or None
        A graph or its ``graph.json``; default the shape's own or an automatic one.
    size : float, mm
        Longest bounding-box side of the model.
    hardware : str, Hardware or None
        Preset name or path; ``"none"`` or None for ideal joints.
    nodes : int or None
        Node count of an automatic graph.
    thicken : float, mm, or "auto"
        Offset a mesh outwards first (:func:`surface_and_graph`; 0: never).

    Returns
    -------
    Design
        With hardware, the thick parts on their layers end the motion too
        (as ``reposition`` scores it).
    """
    t0 = time.perf_counter()
    hw = hardware_preset(hardware)
    mesh, meta, graph, source = surface_and_graph(shape_or_mesh, size, hw, graph, nodes,
                                                  max_valence, thicken)
    return design_on(mesh, graph, hw, meta, source=source,
                     max_valence=max_valence, surface_tol=surface_tol,
                     allow_components=allow_components, started=t0)


def design_on(mesh, graph, hw, meta, source="graph", max_valence=4, surface_tol=None,
              allow_components=False, started=None):
    """:func:`design` on a prepared mesh and a graph (hardware already loaded).

    ``started`` (``time.perf_counter()``) is when the design stage began, for
    ``timings_s.design``; default now.
    """
    from linkcad.collision.thick_parts import JointModel
    from linkcad.linkage.design import design_linkage
    from linkcad.optimize.objective import evaluate, folded

    t0 = time.perf_counter() if started is None else started
    linkage, graph = design_linkage(mesh, graph, hw, max_valence=max_valence,
                                    surface_tol=surface_tol, allow_components=allow_components,
                                    source=source)
    evaluate(linkage, joints=None if hw is None else JointModel.following(linkage, hw))
    if hw is not None:  # straight bars where they fold further than cranked ones
        straight = replace(linkage, extra={**linkage.extra, "cranks": False})
        evaluate(straight, joints=JointModel.following(straight, hw))
        if folded(straight) < folded(linkage) - 1e-9:
            linkage = straight
    linkage.extra["timings_s"] = {"design": round(time.perf_counter() - t0, 3)}
    check_folds(linkage, hw, meta.get("size"))
    return Design(mesh, graph, linkage, hw, dict(meta))


def check_folds(linkage, hw, size=None):
    """Refuse an ideal-joint linkage whose box grows as it folds; warn, with the size that
    folds, about one that barely contracts. With hardware a growing box is a warning: the
    annealer can shorten its tracks (a flat star's normals thicken its box by up to 2 L:
    1.008 -> 0.767 in 60 s), and ``build`` optimises it before the kit stage judges it."""
    from linkcad.errors import warn
    from linkcad.optimize.objective import FOLDS_BELOW, folded, folding_scale

    ratio = linkage.extra["contraction_ratio"]
    if not ratio <= 1 + 1e-9:
        what = f"the linkage's bounding box grows as it folds (contraction ratio {ratio:.4f})"
        if hw is None:
            raise LinkcadError(what, item="graph",
                               fix="give the model more volume or shorter tracks (L)")
        warn(f"{what} (fix: 'linkcad optimize' shortens the tracks; 'linkcad build' "
             "optimises it first)")
        return
    ratio = folded(linkage)
    if ratio < FOLDS_BELOW or hw is None:
        return
    col = linkage.extra["collision"]
    what = ("its parts already meet expanded" if col.get("alpha") is not None and
            col["alpha"] >= linkage.alpha_range[1] - 1e-9 else "it barely folds")
    k = folding_scale(linkage, hw)
    fix = (f"design at --size {np.ceil(size * k):.0f} or larger" if k and size else
           f"scale the model up {k:.2f}x" if k else
           "use smaller hardware, another graph, or 'linkcad optimize'")
    warn(f"the kit's parts would contract to {ratio:.3f} of their volume with {hw.name} "
         f"hardware: {what} ({fix})")


def stage_files(graph, linkage, meta, folder, mesh=None):
    """The design stage's files: {"graph.json": text, "linkage.json": text}, and the
    thickened surface (``thickened.npz``: :func:`linkcad.surface.thicken.write_kept`)
    when ``meta`` has ``thicken`` and the surface ``mesh`` is given.

    ``graph.json`` carries ``meta``, a mesh path relative to ``folder``.
    """
    from linkcad.files import json_text

    gdict = graph.to_dict()
    gdict.update({k: v for k, v in meta.items() if k not in gdict})
    files = {}
    if meta.get("thicken") and meta.get("mesh") and mesh is not None:
        from linkcad.surface.thicken import KEPT_FILE, surface_key, write_kept

        key = surface_key(meta["mesh"], meta["size"], meta["thicken"])
        files[KEPT_FILE] = lambda path: write_kept(path, mesh, key)
    if "mesh" in gdict and Path(gdict["mesh"]).is_absolute():
        gdict["mesh"] = os.path.relpath(gdict["mesh"], Path(folder).resolve())
    return {"graph.json": json_text(gdict), "linkage.json": json_text(linkage.to_dict()),
            **files}


def load_design(folder):
    """The :class:`Design` of a run folder (its current ``graph.json`` and ``linkage.json``)."""
    from linkcad.files import read_json
    from linkcad.graph.model import read_graph
    from linkcad.linkage.model import read_linkage
    from linkcad.presets import recorded_hardware
    from linkcad.runs import load_surface, resolve

    run = resolve(folder)
    raw = read_json(run / "graph.json")
    graph, linkage = read_graph(run / "graph.json"), read_linkage(run / "linkage.json")
    meta = {k: raw[k] for k in ("shape", "mesh", "size", "thicken") if k in raw}
    if "mesh" in meta and not Path(meta["mesh"]).is_absolute():
        meta["mesh"] = str((run / meta["mesh"]).resolve())
    return Design(load_surface(run / "graph.json"), graph, linkage,
                  recorded_hardware(linkage.extra, str(run / "linkage.json")), meta)


def folding_size(shape_or_mesh, hardware="m3", graph=None, base=200.0, nodes=None,
                 max_valence=4, upper=8.0):
    """The smallest size (mm, from ``base``) at which the kit's parts fold below 0.9 of
    their volume with ``hardware``, by the model the kit's claim comes from.

    Raises
    ------
    LinkcadError
        When no size up to ``upper x base`` does.
    """
    return fitted_size(shape_or_mesh, hardware, graph, base, nodes, max_valence, upper)[1]


def fitted_size(shape_or_mesh, hardware="m3", graph=None, base=200.0, nodes=None,
                max_valence=4, upper=8.0, well=None, reach=None):
    """``(size, folding)``, mm: ``folding`` is :func:`folding_size`'s; ``size`` the smallest
    up to ``reach`` (default :data:`linkcad.optimize.objective.WELL_REACH`) times it at
    which the kit's parts fold below ``well`` (a kit that folds well is worth a little
    more size than one that barely folds), else ``folding``."""
    from linkcad.linkage.design import design_linkage
    from linkcad.optimize.objective import FOLDS_BELOW, WELL_REACH, folding_scale

    hw = hardware_preset(hardware)
    if hw is None:
        raise LinkcadError("a kit's size needs real hardware", item="hardware",
                           fix="give a preset, e.g. hardware='m3'")
    mesh, builtin, _ = surface(shape_or_mesh, base)
    if graph is None and nodes is None and builtin is None:
        # a mesh's automatic graph is chosen at the size it is built at, so every candidate
        # counts: a coarser one (longer arms) may fold at a smaller size
        links = [link for _, link in automatic_candidates(mesh, hw, max_valence)]
    else:
        g, source = graph_for(mesh, builtin, graph, nodes, max_valence, hw, fallback=False)
        links = [design_linkage(mesh, g, None, max_valence=max_valence, source=source)[0]]
    ks = [k for k in (folding_scale(link, hw, upper=upper) for link in links) if k is not None]
    if not ks:
        raise LinkcadError(f"no size up to {base * upper:.0f} mm lets the kit's parts fold "
                           f"below {FOLDS_BELOW:g} of their volume with {hw.name} hardware",
                           item="--size", fix="use smaller hardware, or a graph with fewer "
                                              "nodes (longer arms) or wider angles at its nodes")
    k = min(ks)
    good = [] if well is None else \
        [folding_scale(link, hw, upper=k * (reach or WELL_REACH), start=k, below=well)
         for link in links]
    good = [g for g in good if g is not None]
    return float(np.ceil(base * min(good, default=k))), float(np.ceil(base * k))


def reposition(d, samples=None, time_budget=None, seed=0, chains=None, objective="ratio",
               min_dihedral=15.0, joint_contacts=True, progress=None, workers=1):
    """Paper 5.2: move nodes and track lengths by simulated annealing; a new :class:`Design`.

    Parameters
    ----------
    d : Design
    samples : int or None
        Length samples per chain (reproducible bit for bit with ``seed``);
        None: as many as fit ``time_budget`` (default 60 s).
    time_budget : float or None, s
    chains : int or None
        Independent chains; the best counts. None: one with ``samples``, else as many
        as the budget fits (:func:`linkcad.optimize.runner.budget_chains`).
    objective : {"ratio", "volume", "angle"}
        What the chains minimise (default the contraction ratio; "volume", the
        paper's, may shrink the expanded shape). The written result is
        chosen by the kit's measure either way and never worse than the start.
    min_dihedral : float, deg
        Smallest angle between the units at a node.
    joint_contacts : bool
        With hardware, score the thick parts on their layers (default).
    progress : callable(state) or None
        Called after every segment with the run state.
    workers : int
        Processes the chains run in (1: one after the other in this one); the
        result does not depend on it.
    """
    from linkcad.graph.model import LinkageGraph
    from linkcad.optimize import runner
    from linkcad.optimize.anneal import Schedule
    from linkcad.optimize.problem import Limits, Problem
    from linkcad.optimize.result import repositioned

    if samples is not None and (int(samples) != samples or samples < 1):
        raise LinkcadError("must be a whole number >= 1", item="samples",
                           fix="give a sample count such as 20000, or None for a time budget")
    problem = Problem(d.mesh, d.graph, d.linkage, d.hardware,
                      Limits(min_dihedral_deg=min_dihedral, joint_contacts=joint_contacts))
    schedule = Schedule(objective=objective)
    budget = None if samples else float(time_budget or 60.0)
    if int(workers) != workers or workers < 1:
        raise LinkcadError("must be a whole number >= 1", item="workers", fix="give 1 or more")
    chains, schedule.samples, workers = runner.plan(problem, schedule, samples, budget, chains,
                                                    int(workers))
    state = runner.new_run(problem, schedule, seed, chains, calibrated=not samples)
    runner.run_local(problem, state, workers, time_budget=budget, on_segment=progress)
    raw = dict(d.graph.to_dict(), **d.meta)
    link, _, gdict = repositioned(problem, state, d.linkage, d.graph, raw)
    return Design(d.mesh, LinkageGraph.from_dict(gdict, source="reposition"), link,
                  d.hardware, dict(d.meta))


def screen_graphs(mesh, meta, graphs, hw, seconds, seed=0, workers=1, max_valence=4,
                  min_dihedral=30.0):
    """Anneal each graph's design briefly and say how far its kit folds (paper 5.2).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The prepared surface the graphs are on.
    graphs : list of LinkageGraph
    seconds : float, s
        Each graph's budget: one chain, as :func:`reposition`.
    workers : int
        Processes the graphs are annealed in at once (1: here, one after the other).

    Returns
    -------
    list of (float, dict) or (None, None)
        Per graph, the kit's parts' ratio its annealed design folds to (the measure
        the written result is chosen by) and that state, ``{"P": (n, 3) mm, "L": (n,)
        mm, "n": (n, 3)}`` (:func:`linkcad.optimize.anneal.best_to_beat` keeps it);
        (None, None) where it cannot be designed or folds not at all.
    """
    from linkcad.machine import map_in_children

    # the mesh travels as arrays: its rtree cache does not survive pickling
    arrays = (np.asarray(mesh.vertices), np.asarray(mesh.faces))
    tasks = [(arrays, g, hw, meta, seconds, seed, max_valence, min_dihedral) for g in graphs]
    if workers > 1 and len(tasks) > 1:
        return map_in_children(_screened, tasks, workers)
    return [_screened(t) for t in tasks]


def _screened(task):
    import warnings

    from linkcad.optimize.objective import folded

    import trimesh

    (v, f), g, hw, meta, seconds, seed, max_valence, min_dihedral = task
    mesh = trimesh.Trimesh(v, f, process=False)
    try:
        with warnings.catch_warnings():  # (a design that barely folds says so; the ratio does)
            warnings.simplefilter("ignore")
            d = design_on(mesh, g, hw, meta, source="automatic graph", max_valence=max_valence)
            r = reposition(d, time_budget=seconds, seed=seed, min_dihedral=min_dihedral)
    except LinkcadError:
        return None, None
    ratio = folded(r.linkage)
    if ratio is None or ratio >= 1.0:
        return None, None
    N = len(r.graph.nodes)
    return float(ratio), {"P": np.asarray(r.graph.nodes, float).tolist(),
                          "L": np.asarray(r.linkage.L[:N], float).tolist(),
                          "n": np.asarray(r.linkage.n[:N], float).tolist()}


def bend(d, steps=90, time_budget=None, progress=None):
    """Paper 5.3: bend the bars (on the kit's layers) so the linkage contracts further.

    Returns a new :class:`Design` whose linkage holds the polylines and
    ``deformed_contraction_ratio``; ``progress(step, steps, alpha)``.
    """
    from linkcad.deform.model import layers_or_planes
    from linkcad.deform.solve import bent_linkage, deform
    from linkcad.errors import warn

    if d.hardware is None:
        raise LinkcadError("bending needs the bars' section and joints", item="hardware",
                           fix="design with a hardware preset, e.g. hardware='m3'")
    if int(steps) != steps or steps < 2:
        raise LinkcadError("must be a whole number >= 2", item="steps", fix="give 90, say")
    linkage = replace(d.linkage, polylines={}, extra=dict(d.linkage.extra))
    offset, chirality, why = layers_or_planes(linkage, d.hardware)
    if why:
        warn(f"no kit layers ({why}); bending the bars on their unit planes")
    t0 = time.perf_counter()
    ch, res = deform(linkage, d.hardware, steps=int(steps), progress=progress,
                     time_budget=time_budget, bar_offset=offset)
    out = bent_linkage(linkage, d.hardware, ch, res, int(steps), offset, chirality,
                       time_budget, time.perf_counter() - t0)
    return Design(d.mesh, d.graph, out, d.hardware, dict(d.meta))


def build_kit(d, samples=32, workers=None, progress=None):
    """The kit of a design: parts, B-rep solids and the clearance proof (not yet written).

    Returns
    -------
    linkcad.kit.build.Kit
        ``claim`` (the alpha range it claims), ``ratio_solids``, ``report``
        (the manifold3d check at ``samples`` alphas), ``flagged``.

    Raises
    ------
    LinkcadError
        Without hardware, or when a part cannot be printed.
    """
    from linkcad.kit.build import build_kit as build

    if d.hardware is None:
        raise LinkcadError("a kit needs real hardware", item="hardware",
                           fix="design with a hardware preset, e.g. hardware='m3'")
    if int(samples) != samples or samples < 2:
        raise LinkcadError("need at least 2 alphas", item="samples", fix="give 32, say")
    if workers is None:
        from linkcad.machine import cores

        workers = cores()
    return build(d.linkage, d.hardware, samples=int(samples), workers=workers, progress=progress)


def write_kit(kit, d, folder, linkage_path=None, workers=None):
    """Write the kit's folder (STEP/STL, assemblies, plates, BOM, labels, parts.json); its
    path. ``workers``: processes writing the parts' files (default: the cores)."""
    from linkcad.kit.export import write_kit as write
    from linkcad.machine import cores

    return write(kit, d.linkage, d.hardware, folder, linkage_path,
                 workers=cores() if workers is None else workers)


def shapes():
    """The built-in shapes: {name: one-line description}."""
    from linkcad.graph.shapes import DESCRIPTIONS, shape_names

    return {n: DESCRIPTIONS[n] for n in shape_names()}
