"""``linkcad shapes``, ``graph``, ``design``, ``demo`` and ``report``."""

import os
from pathlib import Path

from linkcad.cli.common import (
    add_design_options,
    add_size_options,
    default_out,
    run_design,
    surface_for,
    update_report,
)
from linkcad.cli.options import count
from linkcad.errors import LinkcadError


def summary_text(linkage):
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
            if "kit_contraction_ratio" in linkage.extra:
                lines.append(f"the kit: its parts' bounding box contracts to "
                             f"{linkage.extra['kit_contraction_ratio']:.4f} (what 'linkcad kit' "
                             "claims and its solids are checked to)")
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
    from linkcad.api import shapes

    for name, text in shapes().items():
        print(f"{name:10} {text}")
    return 0


def cmd_graph(args):
    from linkcad import rundir
    from linkcad.files import write_json
    from linkcad.graph.autograph import propose_graph
    from linkcad.graph.model import validate_graph

    out = Path(args.output or default_out(args.shape_or_mesh) / "graph.json")
    if out.exists() and not args.force and not rundir.tool_file(out, "linkcad.graph/1"):
        raise LinkcadError("exists and is not a graph.json linkcad wrote", source=str(out),
                           item="-o", fix="give another -o, or --force to replace it")
    mesh, builtin, meta = surface_for(args.shape_or_mesh, args.size)
    graph = propose_graph(mesh, nodes=args.nodes, max_valence=args.max_valence)
    graph = validate_graph(graph, mesh, max_valence=args.max_valence, source="automatic graph")
    data = graph.to_dict()
    data.update(meta)
    if "mesh" in data:
        data["mesh"] = os.path.relpath(data["mesh"], out.resolve().parent)
    write_json(out, data)
    print(f"wrote {out}: {len(graph.nodes)} nodes, {len(graph.edges)} edges, "
          f"max valence {int(graph.valence.max())}")
    return 0


def cmd_design(args):
    out, linkage = run_design(args)
    print(f"wrote {out}/graph.json, {out}/linkage.json")
    print(summary_text(linkage))
    if not getattr(args, "no_report", False):
        update_report(out)
    return 0


def cmd_report(args):
    from linkcad.runs import resolve

    return 0 if update_report(resolve(args.run)) else 2


def add_parsers(sub):
    p = sub.add_parser("shapes", help="list the built-in shapes")
    p.set_defaults(func=cmd_shapes)
    p = sub.add_parser("graph", help="propose a linkage graph for a mesh (graph.json)")
    p.add_argument("shape_or_mesh", metavar="SHAPE_OR_MESH")
    p.add_argument("--nodes", type=count(4), default=None, help="node count (default 30)")
    p.add_argument("-o", "--output", help="graph.json path (default out/NAME/graph.json)")
    p.add_argument("--force", action="store_true", help="replace a file linkcad did not write")
    add_size_options(p)
    p.set_defaults(func=cmd_graph)
    p = sub.add_parser("design", help="graph -> tracks -> linkage (graph.json, linkage.json)")
    add_design_options(p)
    p.set_defaults(func=cmd_design)


def add_report_parser(sub):
    p = sub.add_parser("report", help="regenerate RUN/report.html (pictures, Table 1, kit)")
    p.add_argument("run", help="run directory")
    p.set_defaults(func=cmd_report)
