"""The Python API (linkcad.design, reposition, bend, build_kit, write_kit, load_design)
gives what the command line writes for the same inputs."""

import json

import numpy as np
import pytest

import linkcad
from linkcad.cli.main import main
from linkcad.kit.export import read_parts


@pytest.fixture(scope="module")
def cube():
    return linkcad.design("cube", hardware="m3")


def test_design_equals_the_command(cube, tmp_path):
    assert main(["design", "cube", "-o", str(tmp_path / "cli"), "--no-report"]) == 0
    lk = json.loads((tmp_path / "cli" / "linkage.json").read_text())
    assert cube.contraction_ratio == lk["contraction_ratio"]
    assert cube.collision == lk["collision"]
    assert 0 < cube.contraction_ratio < 1


def test_save_and_load_round_trip(cube, tmp_path):
    cube.save(tmp_path / "run")
    back = linkcad.load_design(tmp_path / "run")
    assert back.contraction_ratio == cube.contraction_ratio
    assert np.array_equal(back.linkage.p, cube.linkage.p)
    assert back.hardware.name == cube.hardware.name and back.meta["shape"] == "cube"
    np.testing.assert_allclose(back.mesh.vertices, cube.mesh.vertices)


def test_reposition_is_reproducible_and_keeps_the_start(cube):
    a = linkcad.reposition(cube, samples=60, seed=3)
    b = linkcad.reposition(cube, samples=60, seed=3)
    assert a.contraction_ratio == b.contraction_ratio
    assert np.array_equal(a.graph.nodes, b.graph.nodes)
    assert a.linkage.extra["original_contraction_ratio"] == pytest.approx(cube.contraction_ratio,
                                                                          rel=1e-9)
    assert cube.linkage.extra.get("optimize") is None  # the input is not changed


def test_reposition_in_worker_processes_equals_one_process(cube):
    one = linkcad.reposition(cube, samples=60, seed=5, chains=2)
    two = linkcad.reposition(cube, samples=60, seed=5, chains=2, workers=2)
    assert np.array_equal(one.graph.nodes, two.graph.nodes)
    assert one.linkage.extra["kit_contraction_ratio"] == two.linkage.extra["kit_contraction_ratio"]
    with pytest.raises(linkcad.LinkcadError, match="workers"):
        linkcad.reposition(cube, samples=60, workers=0)


def test_bad_arguments_are_named(cube):
    with pytest.raises(linkcad.LinkcadError, match="samples"):
        linkcad.reposition(cube, samples=0)
    ideal = linkcad.design("cube", hardware="none")
    with pytest.raises(linkcad.LinkcadError, match="hardware"):
        linkcad.build_kit(ideal)
    with pytest.raises(linkcad.LinkcadError, match="hardware"):
        linkcad.bend(ideal)
    with pytest.raises(linkcad.LinkcadError, match="SHAPE_OR_MESH"):
        linkcad.design("no-such-shape")


def test_shapes_are_described():
    s = linkcad.shapes()
    assert set(s) == {"cube", "sphere", "ellipsoid", "torus"}
    assert all(len(v) > 10 for v in s.values())


def test_kit_written_from_the_api_reads_back(cube, tmp_path):
    kit = linkcad.build_kit(cube, samples=2, workers=1)
    out = linkcad.write_kit(kit, cube, tmp_path / "kit")
    doc = read_parts(out / "parts.json")
    assert sum(p["quantity"] for p in doc["parts"]) == len(doc["instances"])
    assert doc["alpha_range"] == [float(a) for a in kit.claim]


def test_shape_descriptions_count_right():
    """The node and edge counts ``linkcad shapes`` prints are the graphs'."""
    import re

    from linkcad.graph.shapes import builtin_shape

    for name, text in linkcad.shapes().items():
        m = re.search(r"(\d+) nodes, (\d+) edges", text)
        if m:
            g = builtin_shape(name)[1]
            assert (len(g.nodes), len(g.edges)) == (int(m[1]), int(m[2])), name


def test_build_optimises_a_design_that_folds_too_little_first(cube, capsys):
    """``build``'s default ``--optimize auto``: a design whose kit is predicted to fold
    less than 30% is annealed first, with a fixed sample count (so it repeats with the
    seed; fewer samples for more units), said on stderr; one that folds further, or
    ``--optimize 0``, is built as designed. (Measured end to end: the bird at 400 mm
    with M3, designed 0.889, is built at 0.574 by its solids.)"""
    from linkcad.cli import kit as cli_kit
    from linkcad.cli.main import build_parser
    from linkcad.optimize.objective import RESCUE_ABOVE, RESCUE_SAMPLES, RESCUE_UNITS

    link = cube.linkage
    assert link.extra["kit_contraction_ratio"] <= RESCUE_ABOVE
    assert cli_kit.rescue_samples(link) == 0
    assert capsys.readouterr().err == ""
    poor = type(link)(**{**link.__dict__, "extra": {**link.extra, "kit_contraction_ratio": 0.85}})
    assert link.n_units <= RESCUE_UNITS and cli_kit.rescue_samples(poor) == RESCUE_SAMPLES
    err = capsys.readouterr().err
    assert "0.850" in err and "--optimize 0" in err and str(RESCUE_SAMPLES) in err
    many = type(link)(**{**poor.__dict__, "unit_tracks": np.repeat(link.unit_tracks, 4, axis=0)})
    assert cli_kit.rescue_samples(many) == int(RESCUE_SAMPLES * RESCUE_UNITS / many.n_units)
    args = build_parser().parse_args(["build", "cube"])
    assert args.optimize == "auto"
    assert build_parser().parse_args(["build", "cube", "--optimize", "0"]).optimize == 0.0


def test_build_anneals_a_poor_design_in_two_chains(cube, monkeypatch, tmp_path):
    """``--optimize auto`` runs RESCUE_CHAINS chains of its fixed samples (the best kept,
    one per core: the same minute on two cores), whatever the machine's cores."""
    import argparse

    from linkcad import machine
    from linkcad.cli import common
    from linkcad.cli import kit as cli_kit
    from linkcad.cli import optimize as cli_optimize
    from linkcad.optimize.objective import RESCUE_CHAINS, RESCUE_SAMPLES

    link = cube.linkage
    poor = type(link)(**{**link.__dict__, "extra": {**link.extra, "kit_contraction_ratio": 0.85}})
    monkeypatch.setattr(common, "run_design", lambda args: (tmp_path, poor))
    seen = []
    monkeypatch.setattr(cli_kit, "_stage", lambda module, argv: seen.append((module, argv)) or 4)
    assert main(["build", "cube", "--size", "400", "--no-report"]) == 4  # stops after it
    module, argv = seen[0]
    assert module is cli_optimize and argv[:2] == ["optimize", str(tmp_path)]
    parser = argparse.ArgumentParser()
    cli_optimize.add_parsers(parser.add_subparsers())
    assert parser.parse_args(argv).samples == RESCUE_SAMPLES and RESCUE_CHAINS == 2
    for n in (1, 2, 8):  # the same chains on any machine, one worker each up to the cores
        monkeypatch.setattr(machine, "cores", lambda: n)
        assert cli_optimize.chain_count(parser.parse_args(argv)) == (min(n, 2), 2)


def test_build_with_a_budget_anneals_coarser_graphs_and_optimises_the_best(monkeypatch, tmp_path,
                                                                          capsys):
    """``build MESH --optimize 5m``: the automatic graph and the coarser ones whose kits can
    be built are annealed for a share of the budget (two cores: the two at once), the one
    whose kit folds furthest is designed and optimised for the rest, and the run records
    why; an explicit ``--nodes``, a graph of the user's or a short budget is not screened."""
    import trimesh

    from linkcad import api
    from linkcad.cli import kit as cli_kit
    from linkcad.cli.main import build_parser
    from linkcad.graph.autograph import propose_graph
    from linkcad.graph.model import LinkageGraph
    from linkcad.optimize import graphs
    from linkcad.optimize.graphs import SCREEN_MIN_BUDGET

    path = tmp_path / "egg.obj"
    trimesh.creation.icosphere(3).apply_scale((1.0, 0.8, 0.65)).export(path)
    asked = []

    def coarser(mesh, hw, graph, max_valence=4):
        g = propose_graph(mesh, nodes=len(graph.nodes) - 2, max_valence=max_valence)
        return [g, LinkageGraph(g.nodes * 3.0, g.edges)]  # the second cannot be designed

    def screen(mesh, meta, gs, hw, seconds, seed, workers, max_valence):
        asked.append(([len(g.nodes) for g in gs], seconds, workers))
        d = real_design(mesh, gs[1], hw, meta, source="automatic graph")  # as a start
        n = len(gs[1].nodes)
        start = {"P": d.graph.nodes.tolist(), "L": d.linkage.L[:n].tolist(),
                 "n": d.linkage.n[:n].tolist()}
        return [(0.61, None), (0.47, start)]  # the coarser folds further

    real_design = api.design_on
    monkeypatch.setattr(graphs, "coarser_graphs", coarser)
    monkeypatch.setattr(api, "screen_graphs", screen)
    monkeypatch.setattr("linkcad.machine.cores", lambda: 2)
    stages = []

    def stage(module, argv):  # the optimise stage, briefly; then stop before the kit
        stages.append(argv)
        if len(stages) == 1:
            assert module.cmd_optimize(build_parser().parse_args(
                argv[:2] + ["--samples", "20", "--no-report"])) == 0
        return 4

    monkeypatch.setattr(cli_kit, "_stage", stage)
    run = tmp_path / "run"
    assert main(["build", str(path), "--size", "400", "--optimize", "5m", "--seed", "3",
                 "-o", str(run), "--no-report"]) == 4  # (stops after the optimise stage)
    (counts, seconds, workers), = asked  # (the one that cannot be designed is left out)
    assert len(counts) == 2 and counts[1] == counts[0] - 2 and workers == 2
    assert seconds == pytest.approx(0.35 * 300)  # two graphs on two cores: one round
    graph = json.loads((run / "graph.json").read_text())
    assert len(graph["nodes"]) == counts[1]
    rec = json.loads((run / "linkage.json").read_text())["graph_screen"]  # kept by optimize
    assert rec == json.loads((run / "design" / "linkage.json").read_text())["graph_screen"]
    assert rec["chosen"] == counts[1] and rec["seed"] == 3
    assert [g["annealed_ratio"] for g in rec["graphs"]] == [0.61, 0.47]
    budget = float(stages[0][stages[0].index("--time-budget") + 1])
    assert 0.5 * 300 <= budget < 300  # what the screen took comes off the budget
    err = capsys.readouterr().err
    assert f"optimising the {counts[1]}-node graph" in err and "0.470" in err
    assert "the graph screen's best" in err and "is the one to beat" in err
    for extra in (["--nodes", "12"], ["--optimize", f"{SCREEN_MIN_BUDGET - 1:.0f}"]):
        asked.clear()
        argv = ["build", str(path), "--size", "400", "--optimize", "5m", "-o",
                str(tmp_path / "again"), "--no-report", "--force"] + extra
        assert main(argv) == 4 and not asked


def test_screened_graphs_are_annealed_in_child_processes_in_order(tmp_path):
    """``api.screen_graphs`` on two cores: each graph's design annealed in a spawned child
    (the mesh goes as arrays: a pickled mesh's rtree cache breaks its closest points),
    the ratios in the graphs' order, None for a graph that cannot be designed."""
    import trimesh

    from linkcad import api
    from linkcad.graph.model import LinkageGraph
    from linkcad.presets import load_hardware

    path = tmp_path / "egg.obj"
    trimesh.creation.icosphere(3).apply_scale((1.0, 0.8, 0.65)).export(path)
    hw = load_hardware("m3")
    # its automatic graph folds as designed (0.749), so the screen's ratio is below 1
    # however far 3 s of annealing get on a loaded machine
    mesh, meta, good, _ = api.surface_and_graph(str(path), 400.0, hw)
    far = LinkageGraph(good.nodes * 3.0, good.edges)  # nodes far off the surface
    (ratio, start), gone = api.screen_graphs(mesh, meta, [good, far], hw, 3.0, seed=0,
                                             workers=2)
    assert gone == (None, None) and 0 < ratio < 1
    assert 0 < api.screen_graphs(mesh, meta, [good], hw, 3.0, seed=0, workers=1)[0][0] < 1
    # that state is the optimiser's best to beat; the design stays its start
    from linkcad.optimize import anneal, runner
    from linkcad.optimize.problem import Limits, Problem

    d = api.design_on(mesh, good, hw, meta, source="automatic graph")
    problem = Problem(d.mesh, d.graph, d.linkage, hw, Limits(min_dihedral_deg=30.0))
    schedule = anneal.Schedule(samples=10)
    state = runner.new_run(problem, schedule, 0, 1)
    chain = state["chains"][0]
    design_ratio = chain["original"]["ratio"]
    assert anneal.best_to_beat(problem, chain, schedule, start["P"], start["L"], start["n"])
    assert chain["original"]["ratio"] == chain["current"]["ratio"] == design_ratio
    assert chain["best"]["ratio"] == pytest.approx(ratio, rel=0.05)
    assert chain["best"]["ratio"] <= design_ratio
    assert not anneal.best_to_beat(problem, chain, schedule, start["P"][1:], start["L"][1:],
                                   start["n"][1:])
    best = chain["best"]
    state = runner.run(problem, state)  # the chain runs on; its best is never worse
    assert state["chains"][0]["best"]["energy"] <= best["energy"]
