"""``linkcad edit``: open the graph editor on a mesh, a built-in shape or a run."""

from pathlib import Path

from linkcad.cli.common import add_size_options
from linkcad.cli.options import count
from linkcad.errors import LinkcadError


def add_parsers(sub):
    p = sub.add_parser("edit", help="edit a linkage graph in the browser (paper 4.3)")
    p.add_argument("target", metavar="MESH_OR_RUN_DIR",
                   help="run directory, built-in shape or mesh file")
    p.add_argument("--graph", help="graph.json to start from (default: the run's, the built-in "
                   "shape's, or an automatic one)")
    p.add_argument("--nodes", type=count(4), default=None, help="node count of an automatic graph")
    p.add_argument("-o", "--output", help="where Save writes graph.json (default: the run's "
                   "graph.json, else out/NAME/graph.json)")
    p.add_argument("--host", default="127.0.0.1", help="bind address (default loopback only)")
    p.add_argument("--port", type=count(0, 65535), default=8080,
                   help="port (default 8080; 0 = any free)")
    p.add_argument("--hardware", default="m3", help="hardware preset, or 'none' (default m3)")
    add_size_options(p)
    p.set_defaults(func=cmd_edit)


def open_editor(args):
    """(GraphEditor, save path) for the command's target."""
    from linkcad.cli.common import default_out, graph_for, hardware_preset, surface_for
    from linkcad.editor.model import GraphEditor
    from linkcad.files import read_json
    from linkcad.graph.model import read_graph
    from linkcad.runs import load_surface

    target = Path(args.target)
    hw = hardware_preset(args.hardware)
    if target.is_dir():
        gpath = Path(args.graph or target / "graph.json")
        if not gpath.is_file():
            raise LinkcadError("no graph.json here", source=str(target),
                               fix="give a run directory, a mesh or a built-in shape")
        raw = read_json(gpath)
        mesh = load_surface(gpath)
        graph = read_graph(gpath)
        meta = {k: raw[k] for k in ("shape", "size", "thicken") if k in raw}
        if raw.get("mesh"):
            mp = Path(raw["mesh"])
            meta["mesh"] = str((gpath.parent / mp).resolve() if not mp.is_absolute() else mp)
        graph.meta.pop("mesh", None)
        save = Path(args.output or target / "graph.json")
    else:
        mesh, builtin, meta = surface_for(args.target, args.size)
        graph, _ = graph_for(args, mesh, builtin, hw)
        save = Path(args.output or default_out(args.target) / "graph.json")
    return GraphEditor(mesh, graph, hw, max_valence=args.max_valence, meta=meta), save


def cmd_edit(args):
    from linkcad.editor.app import EditorApp

    editor, save = open_editor(args)
    app = EditorApp(editor, save, host=args.host, port=args.port,
                    run_dir=save.parent / "edit-run")
    print(f"linkcad edit: http://{args.host}:{app.port}/  (saves to {save}; Ctrl-C to stop)",
          flush=True)
    app.serve_forever()
    return 0
