"""Command line: composes the stages and does all file I/O and printing."""

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

from .errors import LinkcadError, LinkcadWarning


def _hardware(name):
    from .presets import load_hardware

    return None if name == "none" else load_hardware(name)


def _surface(spec, size):
    """(mesh, builtin graph or None, meta) for a built-in name or a mesh path."""
    from .mesh import load_mesh, prepare_mesh
    from .shapes import SHAPES, builtin_shape

    if spec in SHAPES:
        mesh, graph = builtin_shape(spec, size=size)
        return mesh, graph, {"shape": spec, "size": float(size)}
    if not Path(spec).exists() and os.sep not in spec and "." not in spec:
        raise LinkcadError(f"{spec!r} is neither a built-in shape nor a file", item="SHAPE_OR_MESH",
                           fix=f"use one of {sorted(SHAPES)} or a mesh path")
    mesh = prepare_mesh(load_mesh(spec), size=size, source=spec)
    return mesh, None, {"mesh": str(Path(spec).resolve()), "size": float(size)}


def _graph_for(args, mesh, builtin):
    from .autograph import propose_graph
    from .files import read_graph

    if args.graph:
        return read_graph(args.graph), args.graph
    if builtin is not None:
        return builtin, "built-in graph"
    return propose_graph(mesh, nodes=getattr(args, "nodes", None),
                         max_valence=args.max_valence), "automatic graph"


def _default_out(spec):
    return Path("out") / Path(spec).stem


def _write_stage_files(out, graph, linkage, meta):
    from .files import write_json

    gdict = graph.to_dict()
    gdict.update({k: v for k, v in meta.items() if k not in gdict})
    if "mesh" in gdict and Path(gdict["mesh"]).is_absolute():
        # relative to graph.json (out is a temporary twin beside the run directory)
        gdict["mesh"] = os.path.relpath(gdict["mesh"], Path(out).resolve())
    write_json(Path(out) / "graph.json", gdict)
    write_json(Path(out) / "linkage.json", linkage.to_dict())


def _summary_text(linkage):
    s = linkage.extra["summary"]
    a0, a1 = s["alpha_range"]
    lines = [f"nodes {s['nodes']}, edges {s['edges']}, scissor units {s['scissor_units']}, "
             f"bars {s['bars']}, joints {s['joints']} ({s['hinges']} hinges)",
             f"alpha range [{a0:.4f}, {a1:.4f}], coplanarity residual "
             f"{linkage.extra['coplanarity_residual']:.2e} mm, max angle to surface normal "
             f"{linkage.extra['max_normal_angle_deg']:.2f} deg"]
    col = linkage.extra.get("collision")
    if col and "contraction_ratio" in linkage.extra:
        thick = {"joints": "the joints of bars {} and {} overlap",
                 "joint-bar": "a joint of bar {} meets bar {}",
                 "bar-bar": "bars {} and {} meet on their layers"}
        if col.get("alpha") is not None:
            is_thick = col.get("kind") in thick
            what = thick[col["kind"]].format(*col["bars"]) if is_thick else f"bars {col['bars']}"
            lines.append(f"earliest collision at alpha {col['alpha']:.6f} ({what}), "
                         f"contraction ratio {linkage.extra['contraction_ratio']:.4f}")
            if col["alpha"] >= a1 - 1e-9:
                lines.append("they overlap already expanded (layers offset to clear the hubs "
                             "meet); 'linkcad optimize' moves them apart, or design at a larger "
                             "--size" if is_thick else
                             "these bars meet as soon as it folds (their units lie in one plane "
                             "at a node); 'linkcad optimize' or moving a neighbour of the node "
                             "separates them")
        elif linkage.extra.get("contraction_ratio") is not None:
            lines.append(f"no collision down to alpha_min, contraction ratio "
                         f"{linkage.extra['contraction_ratio']:.4f}")
    return "\n".join(lines)


def cmd_shapes(args):
    from .shapes import SHAPES, shape_names

    for name in shape_names():
        doc = SHAPES[name].__doc__ or ""
        print(name + (f"  {doc.strip()}" if doc else ""))
    return 0


def cmd_graph(args):
    from .files import write_json

    mesh, builtin, meta = _surface(args.shape_or_mesh, args.size)
    from .autograph import propose_graph
    from .graph import validate_graph

    graph = propose_graph(mesh, nodes=args.nodes, max_valence=args.max_valence)
    graph = validate_graph(graph, mesh, max_valence=args.max_valence, source="automatic graph")
    out = Path(args.output or _default_out(args.shape_or_mesh) / "graph.json")
    data = graph.to_dict()
    data.update(meta)
    if "mesh" in data:
        data["mesh"] = os.path.relpath(data["mesh"], out.resolve().parent)
    write_json(out, data)
    print(f"wrote {out}: {len(graph.nodes)} nodes, {len(graph.edges)} edges, "
          f"max valence {int(graph.valence.max())}")
    return 0


def run_design(args):
    """Design stage shared by ``design`` and ``demo``: returns (out_dir, linkage)."""
    from .design import design_linkage
    from .files import atomic_dir

    t0 = time.perf_counter()
    mesh, builtin, meta = _surface(args.shape_or_mesh, args.size)
    graph, source = _graph_for(args, mesh, builtin)
    hw = _hardware(args.hardware)
    linkage, graph = design_linkage(mesh, graph, hw, max_valence=args.max_valence,
                                    surface_tol=args.surface_tol,
                                    allow_components=args.allow_components, source=source)
    from .ccd import evaluate
    from .joint_ccd import JointModel

    # with hardware, joints that overlap end the motion too (as 'optimize' scores it)
    evaluate(linkage, joints=None if hw is None else JointModel.following(linkage, hw))
    linkage.extra["timings_s"] = {"design": round(time.perf_counter() - t0, 3)}
    out = Path(args.output or _default_out(args.shape_or_mesh))
    with atomic_dir(out) as tmp:
        _write_stage_files(tmp, graph, linkage, meta)
    return out, linkage


def update_report(run, quiet=False):
    """Regenerate RUN/report.html after a stage; a failure warns, never loses the stage."""
    from .report import write_report

    try:
        path, secs = write_report(run)
    except Exception as exc:  # the stage's files are written already
        print(f"linkcad: warning: report not updated ({type(exc).__name__}: {exc}); "
              f"retry with 'linkcad report {run}'", file=sys.stderr)
        return None
    if not quiet:
        print(f"report: {path} ({secs:.1f} s)")
    return path


def cmd_design(args):
    out, linkage = run_design(args)
    print(f"wrote {out}/graph.json, {out}/linkage.json")
    print(_summary_text(linkage))
    if not getattr(args, "no_report", False):
        update_report(out)
    return 0


def cmd_report(args):
    from .runs import resolve

    return 0 if update_report(resolve(args.run)) else 2


def cmd_bench(args):
    from . import bench

    from .cli_optimize import parse_duration

    return bench.run(args.what, out=Path(args.output), repeat=args.repeat,
                     peer=not args.no_peer, time_budget=parse_duration(args.time_budget),
                     shapes=args.shapes, repositioned=args.repositioned, workers=args.workers,
                     seed=args.seed,
                     optimize=parse_duration(args.optimize) if args.optimize else None,
                     objective=args.objective)


def _add_design_options(p):
    p.add_argument("shape_or_mesh", metavar="SHAPE_OR_MESH",
                   help="built-in shape (see 'linkcad shapes') or mesh file (OBJ/STL/PLY/OFF/GLB)")
    p.add_argument("--graph", help="graph.json (linkcad.graph/1); default: built-in or automatic")
    p.add_argument("-o", "--output", help="run directory (default out/NAME)")
    p.add_argument("--nodes", type=int, help="node count of the automatic graph")
    _common(p)
    p.add_argument("--hardware", default="m3",
                   help="hardware preset name or .toml path; 'none' for ideal joints (default m3)")
    p.add_argument("--surface-tol", type=float, default=None,
                   help="largest node distance from the surface that is projected, mm "
                        "(default 2%% of --size)")
    p.add_argument("--allow-components", action="store_true",
                   help="accept a disconnected graph (each component folds on its own)")
    p.add_argument("--no-report", action="store_true", help="do not write report.html")


def _common(p):
    p.add_argument("--size", type=float, default=200.0,
                   help="longest bounding-box side of the model, mm (default 200)")
    p.add_argument("--max-valence", type=int, default=4, help="largest node valence (default 4)")


def build_parser():
    parser = argparse.ArgumentParser(
        prog="linkcad", description="Deployable 3D scissor linkages from any shape.")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"linkcad {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("shapes", help="list the built-in shapes")
    p.set_defaults(func=cmd_shapes)
    p = sub.add_parser("graph", help="propose a linkage graph for a mesh (graph.json)")
    p.add_argument("shape_or_mesh", metavar="SHAPE_OR_MESH")
    p.add_argument("--nodes", type=int, default=None, help="node count (default 30)")
    p.add_argument("-o", "--output", help="graph.json path (default out/NAME/graph.json)")
    _common(p)
    p.set_defaults(func=cmd_graph)
    p = sub.add_parser("design", help="graph -> tracks -> linkage (graph.json, linkage.json)")
    _add_design_options(p)
    p.set_defaults(func=cmd_design)
    p = sub.add_parser("demo", help="the whole pipeline that exists on a built-in shape")
    _add_design_options(p)
    p.set_defaults(func=cmd_design)
    from .cli_optimize import add_parser as add_optimize

    add_optimize(sub)
    from .cli_kit import add_parsers as add_kit

    add_kit(sub, _add_design_options)
    from .cli_deform import add_parser as add_deform

    add_deform(sub)
    from .cli_edit import add_parser as add_edit

    add_edit(sub, _common)
    p = sub.add_parser("report", help="regenerate RUN/report.html (pictures, Table 1, kit)")
    p.add_argument("run", help="run directory")
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("bench", help="benchmarks that print figures and ratios")
    p.add_argument("what", choices=["ccd", "optimize", "kit", "deform", "edit"])
    p.add_argument("-o", "--output", default="out/bench", help="folder for the JSON results")
    p.add_argument("--repeat", type=int, default=20, help="timed repetitions (median)")
    p.add_argument("--time-budget", default="5m", help="optimize: budget per shape")
    p.add_argument("--shapes", nargs="*", help="optimize: only these suite shapes")
    p.add_argument("--workers", type=int, default=1,
                   help="optimize: one chain per local worker process (default 1)")
    p.add_argument("--seed", type=int, default=0,
                   help="optimize: the annealing chains' seed (default 0)")
    p.add_argument("--repositioned", metavar="DIR", default=None,
                   help="deform: bend the linkages 'bench optimize' saved in DIR "
                        "(e.g. out/bench/optimize) instead of fresh designs")
    p.add_argument("--objective", choices=["volume", "ratio", "angle"], default="volume",
                   help="optimize: the annealing objective (default volume, the paper's; "
                        "ratio is what the table reports)")
    p.add_argument("--optimize", metavar="DURATION", default=None,
                   help="deform: design with M3 at the bench sizes, reposition with that "
                        "hardware for DURATION (e.g. 2m, --workers chains), then bend")
    p.add_argument("--no-peer", action="store_true",
                   help="skip the ipctk peer (needs pip install 'linkcad[bench]')")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv=None):
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["demo"] and len(argv) == 1:
        argv = ["demo", "cube"]
    args = parser.parse_args(argv)

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, LinkcadWarning):
            print(f"linkcad: warning: {message}", file=sys.stderr)
        else:
            print(f"linkcad: warning: {category.__name__}: {message}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.showwarning = show
        try:
            return args.func(args)
        except LinkcadError as exc:
            print(f"linkcad: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("linkcad: interrupted; nothing was written", file=sys.stderr)
            return 130


if __name__ == "__main__":
    sys.exit(main())
