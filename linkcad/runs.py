"""Run directories: load a stage's inputs back, write the optimiser's outputs.

A run directory holds ``graph.json`` and ``linkage.json`` (and what later
stages add). The optimiser keeps the design it started from in
``design/`` and writes the optimised pair in place, plus ``history.csv``,
``history.png`` and its checkpoint ``anneal.checkpoint.json``.
"""

import csv
import io
import os
import shutil
from pathlib import Path

import numpy as np

from linkcad.errors import LinkcadError
from linkcad.files import read_json, write_json
from linkcad.graph.model import read_graph
from linkcad.linkage.model import read_linkage

CHECKPOINT = "anneal.checkpoint.json"


def resolve(target):
    """A run directory from a directory or a linkage.json path."""
    p = Path(target)
    if p.is_file() and p.name.endswith(".json"):
        p = p.parent
    if not (p / "linkage.json").is_file():
        raise LinkcadError("no linkage.json here", source=str(target),
                           fix="give a run directory written by 'linkcad design'")
    return p


def design_files(run):
    """(graph.json, linkage.json) of the design the optimiser starts from; saved once."""
    keep = run / "design"
    if not (keep / "linkage.json").is_file():
        keep.mkdir(exist_ok=True)
        for name in ("graph.json", "linkage.json"):
            shutil.copy2(run / name, keep / f".{name}.tmp")
            os.replace(keep / f".{name}.tmp", keep / name)
    return keep / "graph.json", keep / "linkage.json"


def load_surface(gpath, base=None):
    """The prepared mesh a graph.json names (built-in ``shape`` or ``mesh`` path), offset
    by its ``thicken`` (mm) where it has one (the one the run kept beside graph.json,
    :data:`linkcad.surface.thicken.KEPT_FILE`, when it is that surface).

    A relative mesh path is resolved against ``base`` (default: the folder of
    graph.json), then as given.
    """
    from linkcad.graph.shapes import SHAPES, builtin_shape
    from linkcad.surface.mesh import load_mesh, prepare_mesh

    gpath = Path(gpath)
    raw = read_json(gpath)
    size = float(raw.get("size", 200.0))
    if raw.get("shape") in SHAPES:
        return builtin_shape(raw["shape"], size)[0]
    if raw.get("mesh"):
        path = Path(raw["mesh"])
        if not path.is_absolute():
            path = Path(base or gpath.parent) / raw["mesh"]
        if not path.is_file():
            path = Path(raw["mesh"])
        r = float(raw.get("thicken") or 0.0)
        if r:  # the surface the design stage kept, else offset again
            from linkcad.surface.thicken import read_kept, surface_key

            kept = read_kept(gpath.parent, surface_key(path, size, r))
            if kept is not None:
                return kept
        mesh = prepare_mesh(load_mesh(str(path)), size=size, source=str(path))
        if r:
            from linkcad.surface.thicken import thickened

            mesh = thickened(mesh, r, source=str(path))
        return mesh
    raise LinkcadError("names neither 'shape' nor 'mesh'", source=str(gpath), item="mesh",
                       fix="add the mesh path (relative to graph.json) or rerun design")


def load_design(run):
    """(mesh, graph, linkage, hardware) of a run's design, the mesh re-prepared."""
    from linkcad.presets import recorded_hardware

    if not (run / "design" / "linkage.json").is_file():  # check before keeping it
        matching(read_graph(run / "graph.json"), read_linkage(run / "linkage.json"),
                 run / "graph.json", run / "linkage.json")
    gpath, lpath = design_files(run)
    raw = read_json(gpath)
    graph, linkage = read_graph(gpath), read_linkage(lpath)
    matching(graph, linkage, gpath, lpath)
    mesh = load_surface(gpath, base=gpath.parent.parent)
    return mesh, graph, linkage, recorded_hardware(linkage.extra, str(lpath)), raw


def matching(graph, linkage, gpath="graph.json", lpath="linkage.json"):
    """Refuse a graph.json that is invalid or not the graph of the linkage.json beside it."""
    from linkcad.graph.model import validate_graph

    validate_graph(graph, None, max_valence=len(graph.nodes), allow_components=True,
                   source=str(gpath))
    nodes = int((linkage.track_node >= 0).sum())
    if nodes != len(graph.nodes) or 2 * len(graph.edges) != linkage.n_units:
        raise LinkcadError(f"the graph ({len(graph.nodes)} nodes, {len(graph.edges)} edges) is "
                           f"not the linkage's ({nodes} node tracks, {linkage.n_units} units "
                           f"in {lpath})", source=str(gpath),
                           fix="rerun 'linkcad design' on this folder")


def history_csv(rows):
    """history.csv's text: chain, sample, temperature, current, best, acceptance rate."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["chain", "sample", "temperature", "current", "best", "acceptance"])
    w.writerows(rows)
    return buf.getvalue()


def plot_history(path, rows, objective):
    """history.png at ``path``: best and current objective and temperature per sample."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = np.array(rows, float).reshape(-1, 6)
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    tx = ax.twinx()
    for k in np.unique(a[:, 0]).astype(int):
        r = a[a[:, 0] == k]
        ax.plot(r[:, 1], r[:, 3], lw=0.6, alpha=0.5, label=f"chain {k} current")
        ax.plot(r[:, 1], r[:, 4], lw=1.6, label=f"chain {k} best")
        tx.plot(r[:, 1], r[:, 2], lw=0.8, ls=":", color="grey")
    ax.set_xlabel("length samples")
    ax.set_ylabel(f"objective ({objective})")
    tx.set_ylabel("temperature (dotted)")
    tx.set_yscale("log")
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, format="png")
    plt.close(fig)


def write_checkpoint(run, state):
    write_json(run / CHECKPOINT, state)


def read_checkpoint(run):
    path = run / CHECKPOINT
    if not path.is_file():
        raise LinkcadError("no checkpoint to resume from", source=str(path),
                           fix="run 'linkcad optimize' without --resume first")
    state = read_json(path)
    if state.get("format") != "linkcad.anneal/1":
        raise LinkcadError(f"unknown format {state.get('format')!r}", source=str(path),
                           item="format", fix="delete it and start again")
    return state
