"""Simulated annealing (paper 5.2): improvement, reproducibility, constraints, resume."""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest
from test_linkage import check_coplanar, check_kinematics

from linkcad.graph.shapes import builtin_shape
from linkcad.optimize import anneal, problem
from linkcad.optimize import problem as samples
from linkcad.optimize import runner as chains
from linkcad.presets import load_hardware


def _problem(name="ellipsoid", hardware=None, **limits):
    from linkcad.linkage.design import design_linkage

    mesh, graph = builtin_shape(name)
    hw = None if hardware is None else load_hardware(hardware)
    link, graph = design_linkage(mesh, graph, hw)
    return samples.Problem(mesh, graph, link, hw, samples.Limits(**limits))


@pytest.fixture(scope="module")
def problem():
    return _problem()


def _run(problem, samples, seed=0, n_chains=1, segment=100, executor=None):
    sch = anneal.Schedule(samples=samples)
    st = chains.new_run(problem, sch, seed, n_chains)
    return chains.run(problem, st, executor, segment=segment)


def test_improves_and_is_reproducible(problem):
    a = _run(problem, 400, seed=3)
    b = _run(problem, 400, seed=3)
    best = chains.best_chain(a)
    start = best["original"]["ratio"]
    # measured: 0.172 -> 0.12 (ideal joints, 400 samples); demand at least 15% better
    assert best["best"]["ratio"] < 0.85 * start
    strip = lambda s: json.dumps({k: v for k, v in s.items() if k != "elapsed_s"})  # noqa: E731
    assert strip(a) == strip(b)
    assert strip(_run(problem, 400, seed=4)) != strip(a)


def test_optimised_linkage_is_rigid_and_scores_from_file(problem, tmp_path):
    from linkcad.files import write_json
    from linkcad.linkage.model import read_linkage

    st = _run(problem, 200, seed=1)
    link = anneal.final_linkage(problem, chains.best_chain(st)["best"])
    assert link.extra["coplanarity_residual"] <= 1e-9 * link.size
    check_kinematics(link)
    check_coplanar(link)
    write_json(tmp_path / "linkage.json", link.to_dict())
    back = read_linkage(tmp_path / "linkage.json")
    a = back.extra["collision"]["alpha"]
    ratio = back.bbox_volume(back.alpha_range[0] if a is None else a) / \
        back.bbox_volume(back.alpha_range[1])
    assert ratio == pytest.approx(back.extra["contraction_ratio"], rel=1e-12)
    # the moved nodes' angle to their own surface normals, recomputed (not the design's)
    import trimesh

    nodes = link.p[link.track_node >= 0]
    _, _, tri = trimesh.proximity.closest_point(problem.mesh, nodes)
    n0 = problem.mesh.face_normals[tri]
    n = link.n[link.track_node >= 0]
    ang = np.degrees(np.arccos(np.clip(np.abs(np.sum(n * n0, axis=1)), 0, 1))).max()
    assert back.extra["max_normal_angle_deg"] == pytest.approx(ang, abs=2.0)


def test_resume_equals_uninterrupted(problem):
    whole = _run(problem, 300, seed=7, segment=100)
    sch = anneal.Schedule(samples=300)
    st = chains.new_run(problem, sch, 7, 1)
    st["segment"] = 100
    st = chains.run(problem, st, None, time_budget=0.0)  # stops before any segment
    assert st["chains"][0]["samples"] == 0
    # one segment, then a JSON round trip as through the checkpoint file
    st["chains"][0] = anneal.run_chain(problem, st["chains"][0], sch, 100)
    st = json.loads(json.dumps(st))
    st = chains.run(problem, st, None)
    assert st["chains"][0]["best"] == whole["chains"][0]["best"]
    assert st["chains"][0]["current"] == whole["chains"][0]["current"]


def test_dask_local_cluster_matches_in_process(problem):
    distributed = pytest.importorskip("distributed", reason="pip install 'linkcad[dask]'")
    local = _run(problem, 100, seed=2, n_chains=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = _run(problem, 100, seed=2, n_chains=2, executor=client.get_executor())
    assert [c["best"] for c in remote["chains"]] == [c["best"] for c in local["chains"]]



def test_a_slow_chain_does_not_hold_the_others_back(problem, monkeypatch):
    """With workers, each chain's next segment starts as soon as its last is back (no
    barrier per segment), and the chains end where they end in one process."""
    from concurrent.futures import ThreadPoolExecutor

    local = _run(problem, 400, seed=2, n_chains=2)
    real = chains.run_chain
    slow = local["chains"][0]["seed"]

    def run_chain(problem, state, schedule, samples):
        if state["seed"] == slow:
            time.sleep(0.4)
        return real(problem, state, schedule, samples)

    monkeypatch.setattr(chains, "run_chain", run_chain)
    ahead = []
    sch = anneal.Schedule(samples=400)
    st = chains.new_run(problem, sch, 2, 2)
    with ThreadPoolExecutor(max_workers=2) as ex:
        st = chains.run(problem, st, ex, segment=100, on_segment=lambda s: ahead.append(
            s["chains"][1]["samples"] - s["chains"][0]["samples"]))
    assert max(ahead) >= 200  # the fast chain ran on while the slow one slept
    assert [c["best"] for c in st["chains"]] == [c["best"] for c in local["chains"]]
    assert [c["current"] for c in st["chains"]] == [c["current"] for c in local["chains"]]

# --- every constraint rejects a sample that breaks it --------------------------

def _stats():
    return dict.fromkeys(anneal.REJECTIONS, 0)


def _start(problem):
    return anneal.initial_sample(problem, "volume")


def test_rejects_node_beyond_move_radius(problem):
    tight = replace(problem.limits)
    p = _problem(move_radius=1e-9)
    stats, rng = _stats(), np.random.default_rng(0)
    cur = _start(p)
    assert all(anneal.propose_node(p, cur, rng, anneal.Schedule(step=100.0), stats) is None
               for _ in range(5))
    assert stats["move_radius"] == 5 and tight == problem.limits


def test_rejects_nodes_too_close():
    p = _problem(min_node_distance=10.0)  # 10 x the shortest edge: always too close
    stats, rng = _stats(), np.random.default_rng(0)
    assert anneal.propose_node(p, _start(p), rng, anneal.Schedule(), stats) is None
    assert stats["node_distance"] == 1


def test_rejects_length_out_of_bounds(problem):
    lo, hi = anneal.length_bounds(problem, problem.P0)
    assert (problem.L0 >= lo).all() and (problem.L0 <= hi).all()
    p = _problem(length_bounds=(0.0, 1e-3))
    st = chains.new_run(problem, anneal.Schedule(samples=60), 0, 1)["chains"][0]
    st = anneal.run_chain(p, st, anneal.Schedule(samples=60), 60)
    assert st["stats"]["length_bounds"] > 0 and st["stats"]["evaluations"] == 0


def test_rejects_hinges_off_the_surface(problem):
    cur = _start(problem)
    P = cur.P.copy()
    P[0] *= 1.6  # far outside the ellipsoid: its hinges leave the surface
    s, why = anneal.evaluate(problem, P, cur.L, cur.n, "volume")
    assert s is None and why in ("surface_distance", "build")


def test_relaxed_surface_limit_holds_at_the_sampled_range():
    """A hardware design that already stands beyond the surface limit is relaxed to
    where it stands, measured at the alpha_max the samples use (the optimiser's
    range sampling, not the design's finer one): the start must pass."""
    p = _problem("torus", "m3", surface_distance=0.0)
    s = anneal.initial_sample(p, "volume")
    assert s.surface[1].max() == pytest.approx(p.surface_limit, rel=1e-12)


def test_rejects_small_dihedral(problem):
    p = _problem()
    p.min_dihedral = 89.99
    cur = _start(problem)
    assert anneal.evaluate(p, cur.P, cur.L, cur.n, "volume") == (None, "dihedral")


def test_units_on_opposite_sides_of_a_track_are_not_a_narrow_pair():
    """Paper 5.2's dihedral check keeps units from crowding a hub. Two units on opposite
    sides of a node's track are coplanar but 180 deg apart: the torus's units around its
    ring are such pairs (the angle between their planes, 0, used to pin every sample of
    a torus grid to its start). The smallest dihedral at each node is its narrowest gap
    around the track, measured independently by sorting azimuths (hub_gaps)."""
    from linkcad.linkage.model import dihedral_angles, node_unit_pairs
    from linkcad.linkage.nodes import hub_gaps, node_units

    mesh, graph = builtin_shape("torus")
    from linkcad.linkage.design import design_linkage

    lk, graph = design_linkage(mesh, graph, None)
    pairs, node = node_unit_pairs(graph.edges, len(graph.nodes))
    ang = dihedral_angles(lk, pairs)
    N = lk.plane_normal
    planes = np.degrees(np.arccos(np.clip(np.abs(np.sum(N[pairs[:, 0]] * N[pairs[:, 1]], 1)),
                                          0, 1)))
    flat = planes < 1.0
    assert flat.sum() >= len(graph.nodes) // 2 and np.all(ang[flat] > 179.0)
    gaps = np.degrees(hub_gaps(lk, node_units(lk)))
    narrowest = np.array([ang[node == k].min() for k in range(len(graph.nodes))])
    assert narrowest == pytest.approx(gaps.min(axis=1), abs=1e-6)
    assert samples.Problem(mesh, graph, lk, None).min_dihedral == 15.0  # not relaxed to 0


def test_rejects_blocked_mechanism(problem):
    from linkcad.presets import Hardware

    cur = _start(problem)
    p = _problem()
    p.hardware = replace(load_hardware("m3"), washer_od=60.0, head_diameter=60.0)
    assert isinstance(p.hardware, Hardware)
    assert anneal.evaluate(p, cur.P, cur.L, cur.n, "volume") == (None, "mechanics")


def test_symmetry_plane_kept_exactly():
    from linkcad.graph.model import LinkageGraph
    from linkcad.linkage.design import design_linkage

    mesh, graph = builtin_shape("ellipsoid")
    sym = {"point": [0.0, 0.0, 0.0], "normal": [1.0, 0.0, 0.0]}
    g = LinkageGraph(graph.nodes, graph.edges, symmetry=sym)
    link, g = design_linkage(mesh, g, None)
    p = samples.Problem(mesh, g, link, None)
    assert p.mirror is not None
    st = _run(p, 200, seed=5)
    P = np.array(chains.best_chain(st)["best"]["P"])
    mirrored = P * [-1, 1, 1]
    assert np.abs(P[p.mirror] - mirrored).max() <= 1e-9 * 200
    assert not np.allclose(P, g.nodes)  # it did move


# --- the command: Ctrl-C writes the best so far, --resume continues ------------

def test_sigint_writes_best_and_resumes(tmp_path):
    from linkcad.linkage.model import read_linkage

    run = tmp_path / "ell"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [os.path.dirname(os.path.dirname(os.path.abspath(anneal.__file__))),
         os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "linkcad.cli"]
    subprocess.run(cmd + ["design", "ellipsoid", "--hardware", "none", "-o", str(run)],
                   check=True, env=env, capture_output=True)
    # (SIGINT reaches it even under a runner that ignores it: conftest.pytest_configure)
    proc = subprocess.Popen(cmd + ["optimize", str(run), "--samples", "200000", "--segment", "50"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (run / "anneal.checkpoint.json").exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in out and "--resume" in err
    link = read_linkage(run / "linkage.json")
    assert link.extra["optimize"]["interrupted"] is True
    assert link.extra["contraction_ratio"] <= link.extra["original_contraction_ratio"]
    state = json.loads((run / "anneal.checkpoint.json").read_text())
    done = state["chains"][0]["samples"]
    assert 0 < done < 200000


def test_linear_precheck_skips_only_rings_that_fail():
    """resolve_near skips a ring when the linearised system is inconsistent; on
    these moves such a ring's full solve indeed leaves a residual."""
    from conftest import builtin_linkage_and_graph
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path

    from linkcad.graph.tracks import _linearly_feasible, expanding_directions

    link, graph = builtin_linkage_and_graph("torus", None)
    N, E = len(graph.nodes), graph.edges
    hops_all = shortest_path(coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(N, N)),
                             unweighted=True, directed=False)
    rng = np.random.default_rng(2)
    skipped = 0
    for _ in range(8):
        k = int(rng.integers(N))
        P = graph.nodes.copy()
        P[k] += rng.normal(size=3) * 2.0
        for r in (1, 2, 3):
            free = hops_all[k] <= r
            if not _linearly_feasible(P, E, link.n[:N], free):
                skipped += 1
                n, info = expanding_directions(P, E, link.n[:N], free=free)
                assert info["max_residual"] > 1e-10 * link.size
    assert skipped > 0


def test_calibration_leaves_out_the_warmup(problem, monkeypatch):
    """The probe's first samples (kernel loading, the first full search) are not
    timed: with a clock that charges 2 s for them and 1 ms a sample after, the
    budget gets 0.9 x 1000 samples/s x budget."""
    clock = [0.0]
    real = chains.run_chain

    def fake(problem, state, schedule, samples):
        clock[0] += 2.0 if state["samples"] == 0 else 1e-3 * samples
        out = real(problem, state, schedule, min(samples, 2))  # keep the state valid
        out["samples"] = state["samples"] - min(samples, 2) + samples
        return out

    monkeypatch.setattr(chains, "run_chain", fake)
    monkeypatch.setattr(chains.time, "perf_counter", lambda: clock[0])
    n = chains.calibrate_samples(problem, anneal.Schedule(), 100.0, chains=2, workers=2)
    assert abs(n - 1000 * 100 * 0.9) <= 1  # (rounding of the rate)
    one = chains.calibrate_samples(problem, anneal.Schedule(), 100.0, chains=2, workers=1)
    assert abs(one - 1000 * 100 * 0.9 / 2) <= 1


def test_time_budget_refit_keeps_the_temperature_and_fills_the_budget(problem, monkeypatch):
    """A calibrated run re-fits its samples to its own rate: with a clock of 1 ms
    a sample and a calibration 4x too low, the chains still run to ~95% of the
    budget, and the temperature is continuous where the schedule moved."""
    clock = [0.0]
    real = chains.run_chain
    temps = []

    def fake(problem, state, schedule, samples):  # 1 ms a sample, 2 real ones
        clock[0] += 1e-3 * samples
        temps.append(anneal.temperature(schedule, state["t0"], state["samples"]))
        n = state["samples"]
        out = real(problem, state, schedule, min(samples, 2))
        out["samples"] = n + samples
        return out

    monkeypatch.setattr(chains, "run_chain", fake)
    monkeypatch.setattr(chains.time, "monotonic", lambda: clock[0])
    budget = 20.0  # s: 20,000 samples at 1 ms
    sch = anneal.Schedule(samples=5000)
    state = chains.new_run(problem, sch, 0, 1, calibrated=True)
    chains.run(problem, state, None, segment=100, time_budget=budget)
    total = state["schedule"]["samples"]
    assert 0.9 * budget * 1000 <= total <= budget * 1000
    assert state["chains"][0]["samples"] == total
    assert state["refit"] == []
    # each segment's starting temperature falls, no jump upwards at a re-fit
    assert all(b <= a * (1 + 1e-12) for a, b in zip(temps, temps[1:]))
    end = anneal.temperature(chains.schedule_of(state), state["chains"][0]["t0"], total)
    assert end == pytest.approx(state["chains"][0]["t0"] * sch.t_end)
    # a run given samples (not calibrated) never re-fits
    clock[0] = 0.0
    fixed = chains.new_run(problem, sch, 0, 1)
    chains.run(problem, fixed, None, segment=100, time_budget=budget)
    assert fixed["schedule"]["samples"] == 5000



def test_bench_optimize_takes_the_seed(monkeypatch, tmp_path):
    """``linkcad bench optimize --seed S`` runs the suite's chains with seed S."""
    from linkcad.bench import run as bench
    from linkcad.cli import main as cli

    seen = {}

    def fake(time_budget, seed, shapes, **kw):
        seen.update(seed=seed, shapes=shapes, objective=kw["objective"])
        return []

    monkeypatch.setattr(bench, "bench_optimize", fake)
    assert cli.main(["bench", "optimize", "--seed", "7", "--shapes", "cube",
                     "-o", str(tmp_path)]) == 0
    assert seen == {"seed": 7, "shapes": ["cube"], "objective": "ratio"}
    assert json.loads((tmp_path / "optimize.json").read_text())["seed"] == 7
    assert cli.main(["bench", "optimize", "--objective", "volume", "-o", str(tmp_path)]) == 0
    assert seen["objective"] == "volume"
    assert json.loads((tmp_path / "optimize.json").read_text())["objective"] == "volume"


def test_bench_reposition_runs_the_objective_it_is_given():
    """bench.reposition's chains score by the objective asked for (the table's ratio
    or the paper's volume): the best energy is that objective of the best sample."""
    from linkcad.bench import suite as bench
    from linkcad.linkage.design import design_linkage

    mesh, graph = builtin_shape("cube")
    link, graph = design_linkage(mesh, graph, None)
    for objective in ("ratio", "volume"):
        problem, state, _ = bench.reposition(mesh, graph, link, None, 1.0, 0, 1,
                                             objective=objective)
        assert state["schedule"]["objective"] == objective
        best = chains.best_chain(state)["best"]
        s = anneal.evaluate(problem, *(np.array(best[k]) for k in "PLn"), objective)[0]
        assert s.energy == pytest.approx(best["energy"], rel=1e-12)
        if objective == "ratio":
            assert best["energy"] == pytest.approx(best["ratio"], rel=1e-12)


def test_bench_optimize_with_hardware_rows(tmp_path, capsys):
    """``linkcad bench optimize --hardware m3``: both rates from the same process, the
    kit ratios at the start and of the best state, and the issue's targets."""
    from linkcad.cli.main import main

    assert main(["bench", "optimize", "--hardware", "m3", "--shapes", "cube",
                 "--time-budget", "2s", "--size", "200", "-o", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "optimize_hardware.json").read_text())
    row = doc["rows"][0]
    assert doc["hardware"] == "m3" and row["shape"] == "cube" and row["size_mm"] == 200
    assert 0 < row["evaluations_per_s"] <= row["tried_per_s"]
    assert row["ideal_evaluations_per_s"] > 0
    assert row["hardware_over_ideal"] == pytest.approx(
        row["evaluations_per_s"] / row["ideal_evaluations_per_s"], rel=1e-2)
    assert row["best_kit_ratio"] <= row["start_kit_ratio"] and not row["disagrees"]
    # the chain's samples replayed in this process, proofs afresh and derived: same energies
    assert row["replayed_samples"] >= 20 and row["replay_energy_difference"] <= 1e-9
    assert row["replay_ms_afresh"] > 0 and row["replay_ms_derived"] > 0
    assert "eval/s" in capsys.readouterr().out


def test_bench_optimize_with_hardware_fails_on_a_replay_that_disagrees(tmp_path, monkeypatch):
    """A replay whose two settings score a sample differently is a bug: exit 1."""
    from linkcad.bench import replay
    from linkcad.cli.main import main

    monkeypatch.setattr(replay, "compare", lambda problem, calls: (1.0, 1.0, 1e-6))
    assert main(["bench", "optimize", "--hardware", "m3", "--shapes", "cube",
                 "--time-budget", "1s", "--size", "200", "-o", str(tmp_path)]) == 1
    row = json.loads((tmp_path / "optimize_hardware.json").read_text())["rows"][0]
    assert row["disagrees"] and row["replay_energy_difference"] == 1e-6


def test_a_result_worse_than_the_start_is_not_written(monkeypatch):
    """Whatever the chains found, the written result is never worse than the start by the
    kit's measure: when every chain's best rescores worse, the start is kept and said."""
    import linkcad
    from linkcad.optimize import result

    d = linkcad.design("cube", hardware="m3")
    real = result.final_linkage

    def worse(problem, packed):  # every state but the start rescores 10% worse
        link = real(problem, packed)
        if packed is not runner_start[0]:
            link.extra["kit_contraction_ratio"] *= 1.1
        return link

    runner_start = [None]
    orig_best = chains.best_chain

    def best_chain(state):
        b = orig_best(state)
        runner_start[0] = b["original"]
        return b

    monkeypatch.setattr(result, "final_linkage", worse)
    monkeypatch.setattr(result.runner, "best_chain", best_chain)
    out = linkcad.reposition(d, samples=40, seed=2)
    rec = out.linkage.extra["optimize"]
    assert rec["kept_start"] and rec["best_found"] > out.linkage.extra["kit_contraction_ratio"]
    assert out.linkage.extra["kit_contraction_ratio"] == pytest.approx(
        d.linkage.extra["kit_contraction_ratio"], rel=1e-9)
    assert np.allclose(out.graph.nodes, d.graph.nodes)


def test_the_written_result_is_the_best_rescored_state():
    """On the cube with M3 the result is each chain's best rescored on the kit's layers;
    the one written is the lowest of them and never above the start."""
    import linkcad

    d = linkcad.design("cube", hardware="m3")
    out = linkcad.reposition(d, samples=150, seed=1, chains=2)
    rec = out.linkage.extra["optimize"]
    assert rec["measure"] == "kit_contraction_ratio"
    got = out.linkage.extra["kit_contraction_ratio"]
    assert got <= d.linkage.extra["kit_contraction_ratio"] + 1e-12
    assert got == pytest.approx(rec["best_found"] if not rec["kept_start"] else got)


@pytest.mark.parametrize("argv, want", [
    ([], (4, None)),                                # a time budget: it decides the chains
    (["--time-budget", "1m"], (4, None)),
    (["--time-budget", "1m", "--samples", "100"], (4, 4)),
    (["--samples", "100"], (1, 1)),                 # repeats on any machine
    (["--samples", "100", "--chains", "3"], (3, 3)),
    (["--samples", "100", "--chains", "9"], (4, 9)),  # workers up to the cores
    (["--workers", "2"], (2, None)),
    (["--workers", "2", "--samples", "100"], (2, 2)),
    (["--workers", "2", "--chains", "5"], (2, 5)),
])
def test_chains_and_workers_follow_the_budget(argv, want, monkeypatch):
    from linkcad import machine
    from linkcad.cli.main import build_parser
    from linkcad.cli.optimize import chain_count

    monkeypatch.setattr(machine, "cores", lambda: 4)
    args = build_parser().parse_args(["optimize", "RUN"] + argv)
    assert chain_count(args) == want


def test_a_time_budgeted_run_anneals_one_chain_per_core(tmp_path, monkeypatch):
    """``build --optimize 5m`` used one core of the machine: its chains are the cores."""
    from linkcad import machine
    from linkcad.cli.main import main
    from linkcad.runs import read_checkpoint

    run = tmp_path / "cube"
    assert main(["design", "cube", "--hardware", "none", "--no-report", "-o", str(run)]) == 0
    monkeypatch.setattr(machine, "cores", lambda: 2)
    assert main(["optimize", str(run), "--time-budget", "2s", "--no-report"]) == 0
    state = read_checkpoint(run)
    assert len(state["chains"]) == 2 and all(c["samples"] > 0 for c in state["chains"])
    assert json.loads((run / "linkage.json").read_text())["optimize"]["chains"] == 2


@pytest.mark.parametrize("rate, workers, per_chain, want", [
    (100.0, 2, 40000, (2, 27000)),     # short of a chain's samples: one chain per worker
    (1000.0, 2, 40000, (12, 45000)),   # 270,000 per worker: six chains each
    (1000.0, 1, 40000, (6, 45000)),
    (1000.0, 2, 200000, (2, 270000)),  # a bigger graph's chains need more
    (1e6, 2, 40000, (16, 33750000)),   # at most MAX_CHAINS_PER_WORKER each
])
def test_a_budget_goes_to_more_chains_of_enough_samples(problem, monkeypatch, rate, workers,
                                                        per_chain, want):
    monkeypatch.setattr(chains, "probe_rate", lambda *a, **k: rate)
    monkeypatch.setattr(chains, "CHAIN_SAMPLES_PER_NODE", per_chain / len(problem.P0))
    assert chains.budget_chains(problem, anneal.Schedule(), 300.0, workers) == want


@pytest.mark.parametrize("samples, chains_asked, workers, want", [
    (100, None, 2, (1, 100, 1)),          # a sample budget: one chain, repeatable
    (100, 3, 2, (3, 100, 2)),
    (None, None, 2, (4, 45000, 2)),       # 90,000 per worker: two chains each
    (None, 3, 2, (3, 60000, 2)),          # asked for: the budget split among them
    (None, 1, 2, (1, 90000, 1)),
])
def test_a_run_plans_its_chains_samples_and_workers(problem, monkeypatch, samples, chains_asked,
                                                    workers, want):
    monkeypatch.setattr(chains, "probe_rate", lambda *a, **k: 1000.0)
    monkeypatch.setattr(chains, "CHAIN_SAMPLES_PER_NODE", 45000 / len(problem.P0))
    assert chains.plan(problem, anneal.Schedule(), samples, 100.0, chains_asked,
                       workers) == want


def test_a_time_budgeted_run_restarts_in_more_chains(tmp_path, monkeypatch):
    """With chains of a few samples, ``optimize --time-budget`` runs a multiple of the
    workers (the cap here), and every chain advances on its own random stream."""
    from linkcad import machine
    from linkcad.cli.main import main
    from linkcad.runs import read_checkpoint

    run = tmp_path / "cube"
    assert main(["design", "cube", "--hardware", "none", "--no-report", "-o", str(run)]) == 0
    monkeypatch.setattr(machine, "cores", lambda: 2)
    monkeypatch.setattr(chains, "CHAIN_SAMPLES_PER_NODE", 1)
    assert main(["optimize", str(run), "--time-budget", "3s", "--workers", "1",
                 "--no-report"]) == 0
    state = read_checkpoint(run)
    assert len(state["chains"]) == chains.MAX_CHAINS_PER_WORKER
    assert all(c["samples"] > 0 for c in state["chains"])
    rec = json.loads((run / "linkage.json").read_text())["optimize"]
    assert rec["chains"] == chains.MAX_CHAINS_PER_WORKER
    assert len({json.dumps(c["current"]["P"]) for c in state["chains"]}) > 1  # independent


def test_a_small_dense_graph_gets_its_hop_counts():
    # scipy takes Floyd-Warshall for graphs this dense, which refuses COO input
    from linkcad.graph.autograph import propose_graph
    from linkcad.linkage.design import design_linkage

    mesh, _ = builtin_shape("sphere")
    link, graph = design_linkage(mesh, propose_graph(mesh, nodes=6), None)
    assert len(graph.edges) >= len(graph.nodes) ** 2 / 4  # dense: scipy's "auto" picks FW
    p = samples.Problem(mesh, graph, link, None)
    adj = {i: set() for i in range(len(graph.nodes))}
    for a, b in graph.edges:
        adj[int(a)].add(int(b))
        adj[int(b)].add(int(a))
    for s in adj:  # breadth-first hop counts, by hand
        seen, ring, h = {s: 0}, [s], 0
        while ring:
            h += 1
            ring = [v for u in ring for v in adj[u] if v not in seen]
            seen.update({v: h for v in ring})
        assert [seen[v] for v in range(len(adj))] == list(p.hops[s])
