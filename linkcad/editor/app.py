"""The graph editor in the browser (paper 4.3), drawn with viser.

The page shows the mesh (semi-transparent), the graph's nodes and edges, and
the linkage built from the graph, rebuilt on every edit. Nodes are picked by
clicking them (or typing their numbers) and dragged over the surface; the
panel adds and deletes edges and nodes, samples topology suggestions, folds
the linkage, marks its earliest collision, undoes, saves and hands the graph
to the optimiser. All rules live in :class:`linkcad.editor.model.GraphEditor`;
this module only draws it and forwards the user's actions.

The scene is drawn in model units / ``size`` x 2 (about 2 units across), the
scale viser's camera and grid are made for.
"""

import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from linkcad.editor.rules import EditRefused
from linkcad.errors import LinkcadError

NODE = (40, 40, 40)
PICKED = (255, 150, 0)
EDGE = (30, 30, 30)
BAR = (40, 110, 220)
HIT = (230, 30, 30)
PREVIEW = (20, 170, 90)
NARROW = (220, 0, 60)  # a node narrower than the hubs build


def _viser():
    try:
        import viser
    except ImportError:
        raise LinkcadError("the editor needs viser", item="linkcad edit",
                           fix="pip install 'linkcad[editor]'") from None
    return viser


class EditorApp:
    """A viser server showing one :class:`GraphEditor`.

    Parameters
    ----------
    editor : linkcad.editor.model.GraphEditor
    save_path : path
        Where "Save" writes graph.json (atomically).
    host, port : str, int
        Loopback by default; port 0 picks a free one (see ``self.port``).
    run_dir : path
        Where "Optimise" writes its run (design + optimised graph).
    """

    def __init__(self, editor, save_path, host="127.0.0.1", port=8080, run_dir=None):
        viser = _viser()
        self.model, self.save_path = editor, Path(save_path)
        self.run_dir = Path(run_dir or self.save_path.parent / "edit-run")
        self.lock = threading.RLock()
        self.S = 2.0 / editor.size
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.port = self.server.get_port()
        self.picked = []
        self.suggested = []
        self.node_handles = []
        self.job = None
        self._drag_mark = None  # undo mark where the current drag began
        self._build_gui()
        cam = self.server.initial_camera
        cam.position, cam.look_at, cam.up = (2.2, -2.6, 1.8), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)
        m = editor.mesh
        self.mesh_handle = self.server.scene.add_mesh_simple(
            "/mesh", m.vertices * self.S, m.faces, color=(200, 200, 210), opacity=0.45,
            side="double")
        self.mesh_handle.on_click(self._on_mesh_click)
        self.redraw()

    # -- panel -----------------------------------------------------------
    def _build_gui(self):
        gui = self.server.gui
        self.status = gui.add_markdown("")
        self.reason = gui.add_markdown("")
        self.picked_text = gui.add_text("Selected nodes", "", hint="node numbers, e.g. '3 7'; "
                                        "or click nodes in the view")
        self.picked_text.on_update(lambda _: self._typed_pick())
        with gui.add_folder("Edit"):
            self.add_mode = gui.add_checkbox("Click surface adds a node", False)
            for label, fn in (("Add edge", self._add_edge), ("Delete edge", self._delete_edge),
                              ("Delete node", self._delete_node), ("Undo", self._undo),
                              ("Redo", self._redo)):
                gui.add_button(label).on_click(lambda _, fn=fn: self._guarded(fn))
            self.move_to = gui.add_vector3("Move node to (mm)", (0.0, 0.0, 0.0))
            gui.add_button("Move node").on_click(lambda _: self._guarded(self._move_typed))
            planes = ["off", "detect", "x = 0", "y = 0", "z = 0"]
            self.symmetry = gui.add_dropdown("Symmetry", planes, initial_value=self._sym_label())
            self.symmetry.on_update(lambda _: self._guarded(self._set_symmetry))
        with gui.add_folder("Suggestions"):
            gui.add_button("Suggest edges").on_click(lambda _: self._guarded(self._suggest))
            self.suggest_pick = gui.add_dropdown("Suggestion", ["(none)"])
            self.suggest_pick.on_update(lambda _: self.redraw())
            gui.add_button("Apply suggestion").on_click(lambda _: self._guarded(self._apply))
        with gui.add_folder("Fold"):
            self.fold = gui.add_slider("Fold (alpha)", 0.0, 1.0, 0.001, 1.0)
            self.fold.on_update(lambda _: self._draw_linkage())
        with gui.add_folder("File"):
            self.file = gui.add_text("Graph file", str(self.save_path))
            gui.add_button("Save").on_click(lambda _: self._guarded(self._save))
            gui.add_button("Load").on_click(lambda _: self._guarded(self._load))
            self.budget = gui.add_number("Optimise budget (s)", 60, min=5, step=5)
            gui.add_button("Optimise").on_click(lambda _: self._guarded(self._optimise))
            self.progress = gui.add_progress_bar(0.0, visible=False)
            self.load_opt = gui.add_button("Load optimised graph", visible=False)
            self.load_opt.on_click(lambda _: self._guarded(self._load_optimised))

    def _sym_label(self):
        if self.model.plane is None:
            return "off"
        axis = int(np.abs(self.model.plane[1]).argmax())
        return ["x = 0", "y = 0", "z = 0"][axis]

    def _guarded(self, fn):
        """Run a user action; a refused edit shows its reason instead of failing."""
        with self.lock:
            self.reason.content = ""
            try:
                fn()
            except LinkcadError as exc:
                self.reason.content = f"**Refused:** {exc.message}" + (
                    f" ({exc.fix})" if exc.fix else "")
            self.redraw()

    # -- actions -----------------------------------------------------------
    def _typed_pick(self):
        nums = [int(x) for x in re.findall(r"\d+", self.picked_text.value)]
        with self.lock:
            self.picked = [k for k in nums if k < len(self.model.nodes)][-2:]
            self._draw_nodes(self.model.preview().narrow)

    def _pick(self, k):
        with self.lock:
            self.picked = (self.picked + [k])[-2:] if k not in self.picked else \
                [x for x in self.picked if x != k]
            self.picked_text.value = " ".join(map(str, self.picked))
            if self.picked:
                self.move_to.value = tuple(float(x) for x in self.model.nodes[self.picked[-1]])
            self._draw_nodes(self.model.preview().narrow)

    def _two(self):
        if len(self.picked) != 2:
            raise EditRefused("select two nodes first (click them, or type 'i j')",
                              item="selection")
        return self.picked

    def _one(self):
        if not self.picked:
            raise EditRefused("select a node first", item="selection")
        return self.picked[-1]

    def _add_edge(self):
        self.model.add_edge(*self._two())

    def _delete_edge(self):
        self.model.delete_edge(*self._two())

    def _delete_node(self):
        self.model.delete_node(self._one())
        self.picked = []
        self.picked_text.value = ""

    def _undo(self):
        if not self.model.undo():
            raise EditRefused("nothing to undo", item="undo")
        self.picked = [k for k in self.picked if k < len(self.model.nodes)]

    def _redo(self):
        if not self.model.redo():
            raise EditRefused("nothing to redo", item="redo")

    def _move_typed(self):
        k = self._one()
        p = self.model.move_node(k, np.asarray(self.move_to.value, float))
        self.move_to.value = tuple(float(x) for x in p)

    def _set_symmetry(self):
        label = self.symmetry.value
        if label == "off":
            self.model.set_symmetry(None)
            return
        if label == "detect":
            from linkcad.graph.symmetry import detect_symmetry

            plane = detect_symmetry(self.model.mesh, self.model.nodes)
            if plane is None:
                self.symmetry.value = self._sym_label()
                raise EditRefused("no plane x, y or z = 0 fits both the mesh and the graph",
                                  item="symmetry", fix="pick a plane and make the graph fit it")
            self.model.set_symmetry(plane)
            self.symmetry.value = self._sym_label()
            return
        nrm = np.eye(3)["xyz".index(label[0])]
        try:
            self.model.set_symmetry({"point": [0.0, 0.0, 0.0], "normal": nrm.tolist()})
        except EditRefused:
            self.symmetry.value = self._sym_label()
            raise

    def _suggest(self):
        k = self._one()
        self.suggested = self.model.suggestions(k)
        if not self.suggested:
            self.suggest_pick.options = ["(none)"]
            raise EditRefused(f"no edges can be added at node {k} under the rules",
                              item="suggestions")
        self.suggest_pick.options = [
            f"{n + 1}: " + ", ".join(f"{a}-{b}" for a, b in s.edges) +
            f" (ratio {s.preview.ratio:.3f})" for n, s in enumerate(self.suggested)]
        self.suggest_pick.value = self.suggest_pick.options[0]

    def _chosen_suggestion(self):
        m = re.match(r"(\d+):", self.suggest_pick.value or "")
        return self.suggested[int(m.group(1)) - 1] if m and self.suggested else None

    def _apply(self):
        s = self._chosen_suggestion()
        if s is None:
            raise EditRefused("ask for suggestions first", item="suggestions")
        self.model.apply(s)
        self.suggested = []
        self.suggest_pick.options = ["(none)"]

    def _save(self):
        from linkcad.files import write_json

        path = Path(self.file.value or self.save_path)
        data = self.model.to_dict()
        if data.get("mesh") and Path(data["mesh"]).is_absolute():
            import os

            data["mesh"] = os.path.relpath(data["mesh"], path.resolve().parent)
        write_json(path, data)
        self.reason.content = f"Saved {path}"

    def _load(self):
        """Replace the graph by a graph.json's (one undo step; the mesh stays)."""
        from linkcad.graph.model import read_graph

        path = Path(self.file.value or self.save_path)
        self.model.replace_graph(read_graph(path))
        self.picked = []
        self.picked_text.value = ""
        self.reason.content = f"Loaded {path}"

    def _on_mesh_click(self, event):
        if not self.add_mode.value:
            return
        hit = self._first_hit(np.asarray(event.ray_origin, float) / self.S,
                              np.asarray(event.ray_direction, float))
        if hit is not None:
            self._guarded(lambda: self._pick(self.model.add_node(hit)))

    def _first_hit(self, origin, direction):
        """Nearest point where a ray (model units) meets the mesh, or None."""
        hits, _, _ = self.model.mesh.ray.intersects_location([origin], [direction],
                                                            multiple_hits=True)
        if not len(hits):
            return None
        return hits[np.argmin(np.linalg.norm(hits - origin, axis=1))]

    def _on_node_drag(self, k, event):
        if event.phase == "start":
            with self.lock:
                self._drag_mark = self.model.mark()
            return
        if event.phase == "end":
            with self.lock:
                if self._drag_mark is not None:
                    self.model.squash(self._drag_mark)
                self._drag_mark = None
            return
        p = np.asarray(event.end_position, float) / self.S
        cam = np.asarray(event.client.camera.position, float) / self.S
        hit = self._first_hit(cam, (p - cam) / np.linalg.norm(p - cam))
        target = p if hit is None else hit
        self._guarded(lambda: self.model.move_node(k, target))

    # -- optimiser hand-off ------------------------------------------------
    def _optimise(self):
        if self.job is not None and self.job.poll() is None:
            raise EditRefused("the optimiser is already running", item="optimise")
        from linkcad.files import write_json, write_text

        run = self.run_dir
        run.mkdir(parents=True, exist_ok=True)
        gpath = run / "edited-graph.json"
        data = self.model.to_dict()
        write_json(gpath, data)
        spec = data.get("shape") or data.get("mesh")
        if not spec:
            raise EditRefused("the graph names no mesh or shape to optimise on", item="optimise")
        hw = "none"
        if self.model.hardware is not None:  # as a file: a preset from a file has no name to find
            from linkcad.presets import to_toml

            hw = str(run / "hardware.toml")
            write_text(hw, to_toml(self.model.hardware))
        design = [sys.executable, "-m", "linkcad", "design", str(spec), "--graph", str(gpath),
                  "-o", str(run / "run"), "--size", str(self.model.size), "--hardware", hw,
                  "--no-report", "--allow-components"]
        opt = [sys.executable, "-m", "linkcad", "optimize", str(run / "run"), "--time-budget",
               f"{float(self.budget.value):g}s", "--no-report"]
        self.progress.visible, self.progress.value = True, 0.0
        self.load_opt.visible = False
        threading.Thread(target=self._run_optimiser, args=(design, opt), daemon=True).start()

    def _run_optimiser(self, design, opt):
        done = subprocess.run(design, capture_output=True, text=True)
        if done.returncode != 0:
            self.reason.content = f"**Optimise failed:** {done.stderr.strip()[-400:]}"
            self.progress.visible = False
            return
        self.job = subprocess.Popen(opt, stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                                    text=True)
        buf = ""
        while True:
            ch = self.job.stderr.read(1)
            if not ch:
                break
            buf += ch
            if ch in "\r\n":
                m = re.search(r"([\d.]+)% best ratio ([\d.]+)", buf)
                if m:
                    self.progress.value = float(m.group(1))
                    self.reason.content = f"Optimising: best ratio {m.group(2)}"
                buf = ""
        self.job.wait()
        ok = self.job.returncode == 0
        self.progress.value = 100.0 if ok else self.progress.value
        self.reason.content = (self.job.stdout.read().strip() if ok
                               else f"**Optimise stopped** (exit {self.job.returncode})")
        self.load_opt.visible = ok

    def _load_optimised(self):
        from linkcad.graph.model import read_graph

        g = read_graph(self.run_dir / "run" / "graph.json")
        self.model.replace_graph(g)

    # -- drawing ------------------------------------------------------------
    def redraw(self):
        with self.lock:
            prev = self.model.preview()
            self._draw_nodes(prev.narrow)
            self._draw_edges()
            if prev.linkage is not None:
                lo, hi = (float(a) for a in prev.linkage.alpha_range)
                if (self.fold.min, self.fold.max) != (lo, hi):
                    self.fold.min, self.fold.max = lo, hi
                    self.fold.step = max((hi - lo) / 500, 1e-6)
                    self.fold.value = hi
            self._draw_linkage()
            self._draw_status(prev)

    def _draw_nodes(self, narrow=()):
        def colour(k):
            return PICKED if k in self.picked else NARROW if k in narrow else NODE

        if len(self.node_handles) == len(self.model.nodes):  # move, don't recreate (drags)
            for k, (h, p) in enumerate(zip(self.node_handles, self.model.nodes)):
                h.position = tuple(p * self.S)
                h.color = colour(k)
            return
        for h in self.node_handles:
            h.remove()
        self.node_handles = []
        r = 0.035
        for k, p in enumerate(self.model.nodes):
            h = self.server.scene.add_icosphere(
                f"/graph/node{k}", radius=r, color=colour(k),
                position=tuple(p * self.S), subdivisions=2)
            h.on_click(lambda _, k=k: self._pick(k))
            h.on_drag(lambda e, k=k: self._on_node_drag(k, e))
            self.node_handles.append(h)

    def _draw_edges(self):
        e = self.model.edges
        if len(e):
            seg = self.model.nodes[e] * self.S
            self.server.scene.add_line_segments("/graph/edges", seg, EDGE, thickness=2.5,
                                                thickness_units="screen")
        else:
            self.server.scene.add_line_segments("/graph/edges", np.zeros((0, 2, 3)), EDGE)

    def _draw_linkage(self):
        with self.lock:
            prev = self.model.preview()
            s = self._chosen_suggestion()
            if s is not None:
                self._bars("/suggestion", s.preview, s.preview.linkage.alpha_range[1], PREVIEW)
            else:
                self.server.scene.add_line_segments("/suggestion", np.zeros((0, 2, 3)), PREVIEW)
            if prev.linkage is None:
                self.server.scene.add_line_segments("/linkage", np.zeros((0, 2, 3)), BAR)
                return
            self._bars("/linkage", prev, float(self.fold.value), BAR)
            self._mark_collision(prev)

    def _mark_collision(self, prev):
        """A label where the earliest collision happens (its two bars are red)."""
        if prev.alpha is None:
            if getattr(self, "hit_label", None) is not None:
                self.hit_label.visible = False
            return
        link = prev.linkage
        arms = link.extra["collision"]["arms"]
        pts = link.bar_points(prev.alpha)  # (B, 3, 3): end0, hinge, end1
        t = np.linspace(0, 1, 41)[:, None]

        def along(b, ends):  # points along one arm, or both arms of bar b
            return np.vstack([pts[b][k] + t * (pts[b][1] - pts[b][k]) for k in ends])
        if arms is not None:  # two zero-thickness arms: arm 2b + k is end k of bar b
            p, q = (along(a // 2, [0 if a % 2 == 0 else 2]) for a in arms)
        else:  # thick parts: the two bars (their joints or layers)
            p, q = (along(b, [0, 2]) for b in prev.bars)
        d = np.linalg.norm(p[:, None] - q[None], axis=-1)
        i, j = np.unravel_index(d.argmin(), d.shape)
        where = 0.5 * (p[i] + q[j]) * self.S
        self.hit_label = self.server.scene.add_label(
            "/collision", f"collision at alpha {prev.alpha:.4f}", position=tuple(where))

    def _bars(self, name, prev, alpha, color):
        link = prev.linkage
        a = float(np.clip(alpha, *link.alpha_range))
        pts = link.bar_points(a) * self.S  # (B, 3, 3)
        seg = np.concatenate([pts[:, [0, 1]], pts[:, [1, 2]]])
        cols = np.tile(np.array(color, np.uint8), (len(seg), 2, 1))
        if prev.bars is not None and name == "/linkage":
            for b in prev.bars:
                cols[[b, link.n_bars + b]] = HIT
        self.server.scene.add_line_segments(name, seg, cols, thickness=3.0,
                                            thickness_units="screen")

    def _draw_status(self, prev):
        m = self.model
        val = np.bincount(m.edges.ravel(), minlength=len(m.nodes)) if len(m.nodes) else []
        lines = [f"**{len(m.nodes)} nodes, {len(m.edges)} edges**, max valence "
                 f"{int(max(val, default=0))} (limit {m.max_valence})"]
        if prev.linkage is None:
            lines.append(f"No linkage: {prev.error}")
        else:
            lo, hi = prev.linkage.alpha_range
            what = {"joints": "the joints of", "joint-bar": "a joint of one on the other of",
                    "bar-bar": "on their layers,"}.get(prev.kind, "")
            col = ("no collision down to alpha_min" if prev.alpha is None else
                   f"earliest collision at alpha {prev.alpha:.4f}: {what} bars "
                   f"{prev.bars[0]} and {prev.bars[1]} (red)".replace(":  ", ": "))
            lines += [f"{prev.linkage.n_units} scissor units, alpha range [{lo:.3f}, {hi:.3f}]",
                      f"{col}; contraction ratio **{prev.ratio:.4f}**",
                      f"linkage rebuilt in {1000 * prev.seconds:.0f} ms"]
        lines += prev.notes
        self.status.content = "  \n".join(lines)

    def serve_forever(self):
        """Block until Ctrl-C."""
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        finally:
            if self.job is not None and self.job.poll() is None:
                self.job.send_signal(2)  # the optimiser saves its best on SIGINT
            self.server.stop()
