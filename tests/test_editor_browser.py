"""The editor in a real browser: Debian Chromium driven by Playwright.

The editor runs in this process on a free loopback port; the test clicks
its panel, drags a node in the 3D view and moves the fold slider, saves,
and checks the saved graph.json and a screenshot of the canvas.
"""

import json
import shutil
import socket
import time

import numpy as np
import pytest

pytest.importorskip("viser", reason="the editor needs viser: pip install 'linkcad[editor]'")
sync_api = pytest.importorskip("playwright.sync_api",
                               reason="browser tests need playwright: pip install '.[test]'")
CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian chromium is not installed "
                                "(apt-get install -y chromium; .ci/run does this)")

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run"]


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait(cond, timeout=30.0, what="condition"):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def screen_point(cam, x, width, height):
    """Pixel of world point x for a viser camera (pinhole, vertical fov)."""
    f = np.asarray(cam.look_at) - np.asarray(cam.position)
    f /= np.linalg.norm(f)
    r = np.cross(f, cam.up_direction)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.asarray(x) - np.asarray(cam.position)
    fy = (height / 2) / np.tan(cam.fov / 2)
    return width / 2 + fy * (d @ r) / (d @ f), height / 2 - fy * (d @ u) / (d @ f)


@pytest.fixture
def app(tmp_path):
    from linkcad.editor.app import EditorApp
    from linkcad.editor.model import GraphEditor
    from linkcad.graph.shapes import builtin_shape
    from linkcad.presets import load_hardware

    mesh, graph = builtin_shape("cube")
    editor = GraphEditor(mesh, graph, load_hardware("m3"), meta={"shape": "cube", "size": 200.0})
    a = EditorApp(editor, tmp_path / "graph.json", port=free_port())
    yield a
    a.server.stop()


def field(page, label):
    row = page.locator("div.mantine-Flex-root", has=page.locator("label", has_text=label))
    return row.locator("input").first


def test_edit_in_browser(app, tmp_path):
    model = app.model
    start_nodes = model.nodes.copy()
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(f"http://127.0.0.1:{app.port}/")
        page.get_by_text("8 nodes, 12 edges").wait_for(timeout=60000)
        # add an edge: a diagonal of the face x = -100
        field(page, "Selected nodes").fill("0 3")
        wait(lambda: app.picked == [0, 3], what="selection")
        page.get_by_role("button", name="Add edge").click()
        wait(lambda: len(model.edges) == 13, what="the new edge")
        page.get_by_text("13 edges").wait_for(timeout=30000)
        # a refused edit shows its reason: 1-6 would cut through the cube
        field(page, "Selected nodes").fill("1 6")
        wait(lambda: app.picked == [1, 6], what="selection")
        page.get_by_role("button", name="Add edge").click()
        page.get_by_text("would leave the surface").wait_for(timeout=30000)
        assert len(model.edges) == 13
        # delete an edge
        field(page, "Selected nodes").fill("0 1")
        wait(lambda: app.picked == [0, 1], what="selection")
        page.get_by_role("button", name="Delete edge").click()
        wait(lambda: len(model.edges) == 12, what="the deletion")
        # drag node 5 over the face y = -100 in the 3D view
        wait(lambda: app.server.get_clients(), what="the client")
        cam = next(iter(app.server.get_clients().values())).camera
        box = page.locator("canvas").first.bounding_box()
        sx, sy = screen_point(cam, model.nodes[5] * app.S, box["width"], box["height"])
        undo_before = model.mark()
        page.mouse.move(box["x"] + sx, box["y"] + sy)
        page.mouse.down()
        for k in range(1, 13):
            page.mouse.move(box["x"] + sx - 8 * k, box["y"] + sy + 3 * k)
            time.sleep(0.05)
        page.mouse.up()
        wait(lambda: np.linalg.norm(model.nodes[5] - start_nodes[5]) > 10, what="the drag")
        wait(lambda: model.mark() == undo_before + 1, what="one undo step for the drag")
        assert abs(model.nodes[5, 1] + 100) < 1e-6  # stayed on its face
        # add a node by clicking the middle of the face y = -100, then take a suggestion
        page.get_by_text("Click surface adds a node").click()
        wait(lambda: app.add_mode.value, what="add mode")
        sx, sy = screen_point(cam, np.array([0.0, -100.0, 0.0]) * app.S, box["width"],
                              box["height"])
        page.mouse.click(box["x"] + sx, box["y"] + sy)
        wait(lambda: len(model.nodes) == 9, what="the new node")
        assert np.allclose(model.nodes[8], [0, -100, 0], atol=3.0)
        wait(lambda: app.picked[-1:] == [8], what="the new node selected")
        page.get_by_role("button", name="Suggest edges").click()
        wait(lambda: app.suggested, what="suggestions")
        n_edges = len(model.edges)
        page.get_by_role("button", name="Apply suggestion").click()
        wait(lambda: len(model.edges) > n_edges, what="the suggestion applied")
        assert all(8 in e for e in model.edges[n_edges:].tolist())
        # fold: the slider's thumb, by keyboard
        hi = float(app.fold.value)
        page.get_by_role("slider").first.focus()
        page.keyboard.press("Home")  # (to its lowest alpha: one redraw, not one a step)
        wait(lambda: float(app.fold.value) < hi - 1e-3, what="the fold slider")
        # save
        page.get_by_role("button", name="Save").click()
        wait(lambda: (tmp_path / "graph.json").is_file(), what="graph.json")
        page.get_by_text("Saved").wait_for(timeout=30000)
        shot = page.locator("canvas").first.screenshot()
        browser.close()
    saved = json.loads((tmp_path / "graph.json").read_text())
    edges = {tuple(sorted(e)) for e in saved["edges"]}
    assert (0, 3) in edges and (0, 1) not in edges and len(edges) == len(model.edges)
    assert len(saved["nodes"]) == 9
    assert saved["shape"] == "cube"
    assert np.allclose(saved["nodes"], model.nodes)
    assert np.linalg.norm(np.array(saved["nodes"][5]) - start_nodes[5]) > 10
    from io import BytesIO

    from PIL import Image

    img = np.asarray(Image.open(BytesIO(shot)).convert("RGB")).astype(float)
    assert img.std() > 10  # not blank
    # the linkage's blue bars are drawn
    blue = (img[..., 2] > 150) & (img[..., 0] < 150)
    assert blue.mean() > 0.002


def test_optimise_hand_off(app):
    """"Optimise" runs design + optimize on the edited graph; the result loads back."""
    app.budget.value = 5
    app._guarded(app._optimise)
    wait(lambda: app.load_opt.visible, timeout=240, what="the optimiser to finish")
    assert (app.run_dir / "run" / "history.csv").is_file()
    from linkcad.cli.common import run_hardware

    assert run_hardware(app.run_dir / "run") == app.model.hardware  # handed over as a file
    before, mark = app.model.nodes.copy(), app.model.mark()
    app._guarded(app._load_optimised)
    assert app.model.mark() == mark + 1  # one undo step
    from linkcad.graph.model import read_graph

    g = read_graph(app.run_dir / "run" / "graph.json")
    assert np.allclose(app.model.nodes, g.nodes, atol=1e-6)
    assert app.model.undo() and np.allclose(app.model.nodes, before)


def test_load_detect_symmetry_and_collision_marker(app, tmp_path):
    """Load replaces the graph (one undo step); 'detect' finds the cube's plane; a
    linkage that collides gets its marker."""
    from linkcad.files import write_json

    other = app.model.to_dict()
    other["edges"] = other["edges"] + [[0, 3]]
    write_json(tmp_path / "other.json", other)
    app.file.value = str(tmp_path / "other.json")
    app._guarded(app._load)
    assert len(app.model.edges) == 13 and "Loaded" in app.reason.content
    assert app.model.undo() and len(app.model.edges) == 12
    app.symmetry.value = "detect"
    app._guarded(app._set_symmetry)
    assert app.model.plane is not None and app.symmetry.value == "x = 0"
    app.model.hardware = None  # ideal joints: the cube's bars collide at alpha 0.359
    app.model._preview = None
    app.redraw()
    prev = app.model.preview()
    assert prev.alpha is not None and app.hit_label.visible
    assert f"{prev.alpha:.4f}" in app.status.content
    # the marker sits where the two arms meet
    from linkcad.collision.distance import segment_distance

    link = prev.linkage
    x = np.asarray(app.hit_label.position) / app.S
    pts = link.bar_points(prev.alpha)
    for a in link.extra["collision"]["arms"]:
        s = pts[a // 2][[0, 1]] if a % 2 == 0 else pts[a // 2][[2, 1]]
        assert segment_distance(x, x, s[0], s[1]) < 0.5
