"""The gallery: every examples/ script runs end to end (design -> kit), as manifold3d's
and build123d's examples do; a kit folds below 0.9 or the error says why."""

import runpy
from pathlib import Path

import pytest

import linkcad
from linkcad.kit.export import read_parts

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run_example(name, out, **kw):
    mod = runpy.run_path(str(EXAMPLES / f"{name}.py"))
    return mod["main"](out, **kw)


def check_kit(folder, d, kit):
    doc = read_parts(folder / "kit" / "parts.json")
    assert not kit.flagged and kit.ratio_solids < 0.9
    assert doc["contraction_ratio"]["solids"] == pytest.approx(kit.ratio_solids)
    assert kit.ratio_solids == pytest.approx(d.linkage.extra["kit_contraction_ratio"], rel=0.10)


def test_every_builtin_has_an_example():
    assert {p.stem for p in EXAMPLES.glob("*.py")} >= set(linkcad.shapes())


def test_cube_example(tmp_path):
    d, kit = run_example("cube", tmp_path / "cube", samples=8, workers=1)
    check_kit(tmp_path / "cube", d, kit)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sphere", "ellipsoid", "torus"])
def test_slow_examples(name, tmp_path):
    kw = {"samples": 8, "workers": 1}  # (the suite already runs on every core)
    if name == "ellipsoid":
        kw = {"samples": 60, "kit_samples": 8, "workers": 1}
    try:
        d, kit = run_example(name, tmp_path / name, **kw)
    except linkcad.LinkcadError as exc:  # a part larger than the build plate, said so
        assert "build plate" in str(exc), exc
        return
    check_kit(tmp_path / name, d, kit)
