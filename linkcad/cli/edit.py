"""``linkcad edit``: open the graph editor on a mesh, a built-in shape or a run."""

from pathlib import Path

from .errors import LinkcadError


def add_parser(sub, common):
    p = sub.add_parser("edit", help="edit a linkage graph in the browser (paper 4.3)")
    p.add_argument("target", metavar="MESH_OR_RUN_DIR",
                   help="run directory, built-in shape or mesh file")
    p.add_argument("--graph", help="graph.json to start from (default: the run's, the built-in "
                   "shape's, or an automatic one)")
    p.add_argument("--nodes", type=int, default=None, help="node count of an automatic graph")
    p.add_argument("-o", "--output", help="where Save writes graph.json (default: the run's "
                   "graph.json, else out/NAME/graph.json)")
    p.add_argument("--host", default="127.0.0.1", help="bind address (default loopback only)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 = any free)")
    p.add_argument("--hardware", default="m3", help="hardware preset, or 'none' (default m3)")
    common(p)
    p.set_defaults(func=cmd_edit)


def open_editor(args):
    """(GraphEditor, save path) for the command's target."""
    from .cli import _default_out, _graph_for, _hardware, _surface
    from .editor_model import GraphEditor
    from .files import read_graph, read_json
    from .runs import load_surface

    target = Path(args.target)
    hw = _hardware(args.hardware)
    if target.is_dir():
        gpath = Path(args.graph or target / "graph.json")
        if not gpath.is_file():
            raise LinkcadError("no graph.json here", source=str(target),
                               fix="give a run directory, a mesh or a built-in shape")
        raw = read_json(gpath)
        mesh = load_surface(gpath)
        graph = read_graph(gpath)
        meta = {k: raw[k] for k in ("shape", "size") if k in raw}
        if raw.get("mesh"):
            mp = Path(raw["mesh"])
            meta["mesh"] = str((gpath.parent / mp).resolve() if not mp.is_absolute() else mp)
        graph.meta.pop("mesh", None)
        save = Path(args.output or target / "graph.json")
    else:
        mesh, builtin, meta = _surface(args.target, args.size)
        graph, _ = _graph_for(args, mesh, builtin)
        save = Path(args.output or _default_out(args.target) / "graph.json")
    return GraphEditor(mesh, graph, hw, max_valence=args.max_valence, meta=meta), save


def cmd_edit(args):
    from .editor import EditorApp

    editor, save = open_editor(args)
    app = EditorApp(editor, save, host=args.host, port=args.port,
                    run_dir=save.parent / "edit-run")
    print(f"linkcad edit: http://{args.host}:{app.port}/  (saves to {save}; Ctrl-C to stop)",
          flush=True)
    app.serve_forever()
    return 0
