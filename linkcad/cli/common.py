"""What the commands share: surfaces and hardware by name, the design stage, reports, options."""

import re
import sys
import time
from pathlib import Path

from linkcad import api
from linkcad.api import hardware_preset
from linkcad.api import surface as surface_for
from linkcad.cli.options import count, number
from linkcad.errors import LinkcadError
from linkcad.surface.mesh import MAX_SIZE


def graph_for(args, mesh, builtin, hw=None):
    """(graph, source) from ``--graph``, the built-in shape's, or an automatic one (which
    keeps the angles the hardware ``hw`` needs at its nodes)."""
    return api.graph_for(mesh, builtin, args.graph, getattr(args, "nodes", None),
                         args.max_valence, hw)


def run_hardware(run, asked=None):
    """The hardware a stage uses on a run: ``--hardware`` or the run's own (its
    recorded ``hardware_spec``, else its preset's name), a
    :class:`~linkcad.presets.Hardware`.

    Raises
    ------
    LinkcadError
        When the run was designed with ideal joints and no preset is asked for
        (the tool does not guess one).
    """
    from linkcad.files import read_json
    from linkcad.presets import load_hardware, recorded_hardware

    if asked not in (None, "none"):
        return load_hardware(asked)
    raw = read_json(Path(run) / "linkage.json")
    if raw.get("hardware") is None or asked == "none":
        raise LinkcadError("the run was designed with ideal joints (--hardware none); parts "
                           "need real hardware", source=str(run), item="--hardware",
                           fix="redesign with a preset (linkcad design ... --hardware m3), or "
                               "give --hardware NAME to build this geometry with it")
    return recorded_hardware(raw, str(Path(run) / "linkage.json"))


def default_out(spec):
    return Path("out") / Path(spec).stem


def run_design(args):
    """Design stage shared by ``design``, ``demo`` and ``build``: returns (out_dir, linkage)."""
    from linkcad import rundir

    t0 = time.perf_counter()
    out = rundir.claim(Path(args.output or default_out(args.shape_or_mesh)),
                       getattr(args, "force", False))
    hw = hardware_preset(args.hardware)
    mesh, meta, graph, source = api.surface_and_graph(
        args.shape_or_mesh, args.size, hw, args.graph, getattr(args, "nodes", None),
        args.max_valence, getattr(args, "thicken", "auto"))
    screen = None
    if getattr(args, "screen_budget", None) and source == "automatic graph" and hw is not None:
        graph, screen = screened_graph(mesh, meta, graph, hw, args)
    d = api.design_on(mesh, graph, hw, meta, source=source,
                      max_valence=args.max_valence, surface_tol=args.surface_tol,
                      allow_components=args.allow_components, started=t0)
    if screen:
        d.linkage.extra["graph_screen"] = screen
    _, retired = d.save(out, force=getattr(args, "force", False))
    if retired:
        print(f"moved what later stages wrote ({', '.join(retired)}) to {out / 'previous'}/",
              file=sys.stderr)
    return out, d.linkage


def screened_graph(mesh, meta, graph, hw, args):
    """(graph, record): with an annealing budget (``args.screen_budget``, s), the automatic
    graph or a coarser one (:func:`linkcad.optimize.graphs.coarser_graphs`), whichever a
    share of the budget anneals furthest (:func:`linkcad.api.screen_graphs`); record
    None when there is nothing to choose. Said on stderr; ``args.screen_spent`` is the
    time it took."""
    import math

    from linkcad.machine import cores
    from linkcad.optimize.graphs import SCREEN_SHARE, coarser_graphs

    t0 = time.perf_counter()
    graphs = [graph] + [g for g in coarser_graphs(mesh, hw, graph, args.max_valence)
                        if designs(mesh, g, hw, meta, args.max_valence)]
    if len(graphs) == 1:
        return graph, None
    workers = min(cores(), len(graphs))
    seconds = max(10.0, SCREEN_SHARE * args.screen_budget / math.ceil(len(graphs) / workers))
    counts = [len(g.nodes) for g in graphs]
    print(f"graph: annealing the automatic graphs of {', '.join(map(str, counts))} nodes "
          f"for {seconds:.0f} s each, to optimise the one that folds furthest "
          "(--nodes N takes one)", file=sys.stderr)
    screened = api.screen_graphs(mesh, meta, graphs, hw, seconds, args.seed, workers,
                                 args.max_valence)
    ratios = [r for r, _ in screened]
    found = [(r, k) for k, r in enumerate(ratios) if r is not None]
    pick = min(found)[1] if found else 0  # (ties: the finer)
    said = ", ".join(f"{n} nodes {'-' if r is None else f'{r:.3f}'}" for n, r in zip(counts, ratios))
    print(f"graph: {said}: optimising the {counts[pick]}-node graph", file=sys.stderr)
    args.screen_spent = time.perf_counter() - t0
    return graphs[pick], {"seconds_each": round(seconds, 1), "seed": int(args.seed),
                          "graphs": [{"nodes": n, "annealed_ratio": r}
                                     for n, r in zip(counts, ratios)], "chosen": counts[pick],
                          "start": screened[pick][1]}  # the optimiser's best to beat


def designs(mesh, graph, hw, meta, max_valence=4):
    """Whether ``graph`` can be designed with ``hw`` (a candidate that cannot is not
    worth a share of the budget; a few seconds)."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            api.design_on(mesh, graph, hw, meta, source="automatic graph",
                          max_valence=max_valence)
    except LinkcadError:
        return False
    return True


def update_report(run, quiet=False):
    """Regenerate RUN/report.html after a stage; a failure warns, never loses the stage."""
    from linkcad.report.page import write_report

    try:
        path, secs = write_report(run)
    except Exception as exc:  # the stage's files are written already
        print(f"linkcad: warning: report not updated ({type(exc).__name__}: {exc}); "
              f"retry with 'linkcad report {run}'", file=sys.stderr)
        return None
    if not quiet:
        print(f"report: {path} ({secs:.1f} s)")
    return path


def add_design_options(p):
    p.add_argument("shape_or_mesh", metavar="SHAPE_OR_MESH",
                   help="built-in shape (see 'linkcad shapes') or mesh file (OBJ/STL/PLY/OFF/GLB)")
    p.add_argument("--graph", help="graph.json (linkcad.graph/1); default: built-in or automatic")
    p.add_argument("-o", "--output", help="run directory (default out/NAME)")
    p.add_argument("--nodes", type=count(4), help="node count of the automatic graph")
    add_size_options(p)
    p.add_argument("--hardware", default="m3",
                   help="hardware preset name or .toml path; 'none' for ideal joints (default m3)")
    p.add_argument("--surface-tol", type=number(unit=" mm"), default=None,
                   help="largest node distance from the surface that is projected, mm "
                        "(default 2%% of --size)")
    p.add_argument("--thicken", type=thicken_option, default="auto",
                   help="offset a mesh outwards by this many mm before designing (its limbs "
                        "grow twice that; the size stays); default auto: only when no "
                        "automatic graph's kit would fold at the size; 0: never")
    p.add_argument("--allow-components", action="store_true",
                   help="accept a disconnected graph (each component folds on its own)")
    p.add_argument("--no-report", action="store_true", help="do not write report.html")
    p.add_argument("--force", action="store_true",
                   help="write into a folder that holds other files (only the run's own "
                        "files are written; none of the folder's is changed)")


def thicken_option(text):
    """``--thicken``: "auto" or a length in mm (0: never)."""
    if str(text).strip() == "auto":
        return "auto"
    return number(low=0.0, low_open=False, unit=" mm")(text)


def add_size_options(p):
    p.add_argument("--size", type=number(high=MAX_SIZE, unit=" mm"), default=200.0,
                   help="longest bounding-box side of the model, mm (default 200)")
    p.add_argument("--max-valence", type=count(2), default=4,
                   help="largest node valence (default 4)")


def parse_duration(text):
    """'90', '90s', '5m', '1h' (or seconds already) -> seconds."""
    if isinstance(text, (int, float)):
        return float(text)
    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([smh]?)\s*", str(text))
    if not m:
        raise LinkcadError(f"not a duration: {text!r}", item="--time-budget",
                           fix="write it like 90s, 5m or 1h")
    return float(m.group(1)) * {"": 1, "s": 1, "m": 60, "h": 3600}[m.group(2)]
