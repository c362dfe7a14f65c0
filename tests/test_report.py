"""report.html: pictures exist, are non-blank PNGs of the stated size; Table 1 = linkage.json."""

import json
import re

import numpy as np
import pytest


@pytest.fixture(scope="module")
def cube_run(tmp_path_factory):
    from linkcad.cli.main import main

    run = tmp_path_factory.mktemp("rep") / "cube"
    assert main(["design", "cube", "-o", str(run)]) == 0
    return run


def test_report_images_exist_and_are_not_blank(cube_run):
    from PIL import Image

    from linkcad.report.page import GIF_SIZE, VIEW_SIZE

    html = (cube_run / "report.html").read_text()
    refs = re.findall(r'(?:src|href)="([^"#:]+)"', html)
    assert any(r.endswith(".png") for r in refs) and any(r.endswith(".gif") for r in refs)
    for ref in refs:
        path = cube_run / ref
        assert path.is_file(), ref
        if ref.endswith(".png") and "expanded" in ref or ref.endswith("contracted.png"):
            im = Image.open(path)
            assert im.size == VIEW_SIZE
            px = np.asarray(im.convert("L"), float)
            assert px.std() > 5.0, f"{ref} looks blank"
        if ref.endswith(".gif"):
            im = Image.open(path)
            assert im.size == GIF_SIZE and im.n_frames >= 16
    assert (cube_run / "report" / "linkage.glb").stat().st_size > 1000


def test_report_table_equals_linkage_json(cube_run):
    html = (cube_run / "report.html").read_text()
    lk = json.loads((cube_run / "linkage.json").read_text())
    cell = {k: re.search(rf'<td class="{k}">([^<]*)</td>', html).group(1).strip()
            for k in ("nodes", "edges", "scissor_units", "joints", "original")}
    s = lk["summary"]
    assert [int(cell[k]) for k in ("nodes", "edges", "scissor_units", "joints")] == \
        [s["nodes"], s["edges"], s["scissor_units"], s["joints"]]
    assert float(cell["original"]) == pytest.approx(lk["contraction_ratio"], abs=5e-5)


def test_report_after_kit_shows_the_kit(cube_build):
    """linkcad build updates the report with the kit's BOM and label sheet."""
    run, code, _ = cube_build
    assert code == 0
    html = (run / "report.html").read_text()
    assert "Fabrication kit" in html and "kit/labels.svg" in html and "B001" in html
    from PIL import Image

    for name in ("kit_expanded.png", "kit_contracted.png"):
        px = np.asarray(Image.open(run / "report" / name).convert("L"), float)
        assert px.std() > 5.0
    kit = json.loads((run / "kit" / "parts.json").read_text())
    cell = re.search(r'<td class="kit">([^<]*)</td>', html).group(1)
    assert float(cell) == pytest.approx(kit["contraction_ratio"]["solids"], abs=5e-5)


def test_report_explains_its_numbers_and_marks_a_stale_kit(cube_build, tmp_path):
    """Each ratio is defined, the BOM is a table, and a kit built from another linkage
    is marked out of date."""
    import shutil

    from linkcad.report.page import write_report

    html = (cube_build[0] / "report.html").read_text()
    assert '<dl id="ratios">' in html and "kit (solids)" in html and "claimed range" in html
    assert '<table id="bom">' in html and "<pre>" not in html
    assert "Out of date" not in html
    run = tmp_path / "cube"
    shutil.copytree(cube_build[0], run)
    lk = json.loads((run / "linkage.json").read_text())
    lk["tracks"][0]["L"] *= 1.01
    lk["graph_screen"] = {"seconds_each": 105.0, "seed": 1, "chosen": 8,
                          "graphs": [{"nodes": 10, "annealed_ratio": 0.519},
                                     {"nodes": 8, "annealed_ratio": 0.469},
                                     {"nodes": 6, "annealed_ratio": None}]}
    (run / "linkage.json").write_text(json.dumps(lk))
    write_report(run)
    html = (run / "report.html").read_text()
    assert "Out of date" in html
    said = re.sub(r"\s+", " ", html[html.index('<p id="graph-screen">'):].split("</p>")[0])
    assert "10 nodes (0.519), 8 nodes (0.469), 6 nodes (no kit)" in said
    assert "annealed for 105 s; the 8-node graph" in said
    assert 'id="graph-screen"' not in (cube_build[0] / "report.html").read_text()
