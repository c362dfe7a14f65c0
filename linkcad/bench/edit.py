"""``linkcad bench edit``: time from an edit to the updated linkage (the editor's loop).

Rows: the built-in sphere and the shared meshes with automatic graphs of the
paper's sizes (bob 58, octopus 71, beanbag 59 nodes), M3 hardware at the
smallest size it fits x1.5 (room to move nodes). Each row times, through
:class:`linkcad.editor.model.GraphEditor`, node moves (a random node moved by
1% of the size over the surface), edge deletions and edge additions, each
from the call to the evaluated linkage (tracks, range, CCD, ratio).
"""

import time
from pathlib import Path

import numpy as np

EDIT_SUITE = (("sphere", None), ("bob", 58), ("octopus", 71), ("beanbag", 59))
HEADER = (f"{'shape':10} {'nodes':>5} {'units':>5} {'move med':>9} {'move max':>9} "
          f"{'del med':>8} {'add med':>8} {'all max':>8}  (ms)")


def _editor(name, nodes, meshes):
    from linkcad.bench.suite import fitted_surface
    from linkcad.editor.model import GraphEditor
    from linkcad.graph.shapes import SHAPES
    from linkcad.presets import load_hardware

    hw = load_hardware("m3")
    spec = name if name in SHAPES else (name, nodes)
    mesh, graph = fitted_surface(spec, hw, margin=1.5, meshes=meshes)
    return GraphEditor(mesh, graph, hw)


def _timed(fn, ed):
    t = time.perf_counter()
    fn()
    prev = ed.preview()
    return 1000 * (time.perf_counter() - t), prev


def bench_edit(shapes=None, meshes="../shared/meshes", moves=60, seed=0):
    from linkcad.editor.rules import EditRefused
    from linkcad.graph.shapes import SHAPES

    rows = []
    rng = np.random.default_rng(seed)
    for name, nodes in EDIT_SUITE:
        if shapes and name not in shapes:
            continue
        if name not in SHAPES and not (Path(meshes) / f"{name}.obj").is_file():
            print(f"{name:10} skipped: {Path(meshes) / (name + '.obj')} is absent", flush=True)
            continue
        ed = _editor(name, nodes, meshes)
        ed.preview()  # compile and warm the caches once
        t_move, t_del, t_add, failed = [], [], [], []
        for _ in range(moves):
            i = int(rng.integers(len(ed.nodes)))
            target = ed.nodes[i] + rng.normal(0, 0.01 * ed.size, 3)
            try:
                ms, prev = _timed(lambda: ed.move_node(i, target), ed)
            except EditRefused:
                continue
            (t_move if prev.linkage is not None else failed).append(ms)
        for _ in range(10):
            k = int(rng.integers(len(ed.edges)))
            a, b = (int(x) for x in ed.edges[k])
            ms, _ = _timed(lambda: ed.delete_edge(a, b), ed)
            t_del.append(ms)
            ms, _ = _timed(lambda: ed.add_edge(a, b), ed)
            t_add.append(ms)
        every = t_move + t_del + t_add
        link = ed.preview().linkage
        row = {"shape": name, "size_mm": round(ed.size, 1), "nodes": int(len(ed.nodes)),
               "scissor_units": int(link.n_units) if link is not None else None,
               "moves": len(t_move), "move_median_ms": float(np.median(t_move)),
               "move_max_ms": float(np.max(t_move)), "delete_median_ms": float(np.median(t_del)),
               "add_median_ms": float(np.median(t_add)), "max_ms": float(np.max(every)),
               "previews_without_linkage": len(failed),
               "without_linkage_median_ms": float(np.median(failed)) if failed else None}
        rows.append(row)
        print(f"{name:10} {row['nodes']:5d} {row['scissor_units'] or 0:5d} "
              f"{row['move_median_ms']:9.1f} {row['move_max_ms']:9.1f} "
              f"{row['delete_median_ms']:8.1f} {row['add_median_ms']:8.1f} {row['max_ms']:8.1f}",
              flush=True)
    return rows
