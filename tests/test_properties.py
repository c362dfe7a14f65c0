"""Property tests: any mutation of a valid graph.json, linkage.json, parts.json or hardware
preset is either accepted or refused with a LinkcadError, never another exception."""

import copy
import json
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from linkcad.errors import LinkcadError

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = settings(max_examples=150, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

ODD = [None, "", "x", -1, 0, 1, 2 ** 63, -2 ** 63, 1e308, -1e308, math.nan, math.inf, -math.inf,
       [], {}, True, False, [1], [[0, 0]], [1.0, 2.0, 3.0], {"a": 1}, 0.5, -0.0, 1e-300]


def paths(doc, prefix=()):
    """Every (path) to a value in a JSON document."""
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:6]):  # the first few items of long lists
            yield from paths(v, prefix + (i,))


def mutate(doc, data):
    """Apply 1-3 random edits: replace a value, delete a key or item, truncate a list."""
    doc = copy.deepcopy(doc)
    for _ in range(data.draw(st.integers(1, 3))):
        all_paths = list(paths(doc))[1:]
        if not all_paths:
            break
        path = data.draw(st.sampled_from(all_paths))
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        how = data.draw(st.sampled_from(["replace", "delete", "truncate", "scale"]))
        if how == "delete":
            del parent[key]
        elif how == "truncate" and isinstance(parent[key], list):
            parent[key] = parent[key][:data.draw(st.integers(0, max(len(parent[key]) - 1, 0)))]
        elif how == "scale" and isinstance(parent[key], (int, float)) and \
                not isinstance(parent[key], bool):
            parent[key] = parent[key] * data.draw(st.sampled_from([-1, 0, 1e-9, 1e9, 1.5]))
        else:
            parent[key] = data.draw(st.sampled_from(ODD))
    return doc


@pytest.fixture(scope="module")
def cube_files(tmp_path_factory):
    from linkcad.cli.main import main

    run = tmp_path_factory.mktemp("prop") / "cube"
    assert main(["design", "cube", "--no-report", "-o", str(run)]) == 0
    return run


def test_mutated_graph_json_is_accepted_or_refused(cube_files, tmp_path):
    from linkcad.graph.model import LinkageGraph, validate_graph
    from linkcad.graph.shapes import builtin_shape
    from linkcad.linkage.design import design_linkage

    mesh = builtin_shape("cube")[0]
    valid = json.loads((cube_files / "graph.json").read_text())

    @SETTINGS
    @given(st.data())
    def check(data):
        doc = mutate(valid, data)
        try:
            g = LinkageGraph.from_dict(doc, source="graph.json")
            g = validate_graph(g, mesh, source="graph.json")
            design_linkage(mesh, g, None, suggest_size=False)
        except LinkcadError:
            pass

    check()


def test_mutated_linkage_json_is_accepted_or_refused(cube_files):
    from linkcad.linkage.model import Linkage
    from linkcad.optimize.objective import evaluate

    valid = json.loads((cube_files / "linkage.json").read_text())

    @SETTINGS
    @given(st.data())
    def check(data):
        doc = mutate(valid, data)
        try:
            link = Linkage.from_dict(doc, source="linkage.json")
            evaluate(link)
        except LinkcadError:
            pass

    check()


def test_mutated_parts_json_is_accepted_or_refused(cube_build, tmp_path):
    from linkcad.kit.export import read_parts

    valid = json.loads((cube_build[0] / "kit" / "parts.json").read_text())
    path = tmp_path / "parts.json"

    @SETTINGS
    @given(st.data())
    def check(data):
        path.write_text(json.dumps(mutate(valid, data)))
        try:
            read_parts(path)
        except LinkcadError:
            pass

    check()


TOKENS = ["nan", "inf", "-inf", "-1", "0", '"x"', "[]", "1e400", "true", '""', "[1, 2]",
          "3.0e-9", "1e9", "[nan]", "{}", "0.0001"]


def test_mutated_presets_are_accepted_or_refused(tmp_path):
    from linkcad.presets import load_hardware

    text = (ROOT / "templates" / "hardware" / "m3.toml").read_text().splitlines()
    lines = [i for i, ln in enumerate(text) if "=" in ln and not ln.lstrip().startswith("#")]
    path = tmp_path / "hw.toml"

    @SETTINGS
    @given(st.data())
    def check(data):
        out = list(text)
        for _ in range(data.draw(st.integers(1, 3))):
            i = data.draw(st.sampled_from(lines))
            how = data.draw(st.sampled_from(["value", "delete", "garbage"]))
            key = out[i].split("=")[0]
            if how == "value":
                out[i] = f"{key}= {data.draw(st.sampled_from(TOKENS))}"
            elif how == "delete":
                out[i] = ""
            else:
                out[i] = data.draw(st.sampled_from(["[[", "= =", "\x00", "key", "[bolt]"]))
        path.write_text("\n".join(out))
        try:
            hw = load_hardware(str(path))
        except LinkcadError:
            return
        assert hw.clearance_hole > hw.bolt_diameter and hw.bar_width > hw.clearance_hole

    check()
