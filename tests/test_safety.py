"""A user's files are sacred: the tool writes only its own, together, with the user's umask;
bad options, presets and meshes get one line naming the item."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from linkcad import rundir
from linkcad.cli.main import main
from linkcad.errors import LinkcadError
from linkcad.presets import load_hardware

ROOT = Path(__file__).resolve().parents[1]


def snapshot(folder):
    """{relative path: bytes} of every file under folder."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(Path(folder).rglob("*"))
            if p.is_file()}


def one_error_line(capsys, item):
    err = capsys.readouterr().err.strip().splitlines()
    errors = [ln for ln in err if ln.startswith("linkcad: error:")]
    assert len(errors) == 1 and "Traceback" not in "\n".join(err), err
    assert f"{item}:" in errors[0] and "(fix:" in errors[0], errors[0]
    return errors[0]


@pytest.fixture
def user_folder(tmp_path):
    """A folder of the user's: a document and a subfolder."""
    f = tmp_path / "Documents"
    (f / "photos").mkdir(parents=True)
    (f / "thesis.txt").write_text("my work")
    (f / "photos" / "a.jpg").write_bytes(b"\xff\xd8")
    (f / "graph.json").write_text('{"mine": true}')
    return f


@pytest.fixture(scope="module")
def ideal_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("runs") / "cube"
    assert main(["design", "cube", "--hardware", "none", "-o", str(run), "--no-report"]) == 0
    return run


COMMANDS = [
    ["design", "cube", "--hardware", "none", "--no-report", "-o", "{f}"],
    ["build", "cube", "--samples", "2", "--no-report", "-o", "{f}"],
    ["demo", "cube", "--samples", "2", "--no-report", "-o", "{f}"],
    ["graph", "cube", "-o", "{f}/graph.json"],
    ["optimize", "{f}", "--samples", "10"],
    ["kit", "{f}", "--samples", "2"],
    ["kit", "{run}", "--samples", "2", "--kit-dir", "{f}"],
    ["deform", "{f}"],
    ["report", "{f}"],
]


@pytest.mark.parametrize("cmd", COMMANDS, ids=lambda c: " ".join(c[:2]))
def test_a_users_folder_survives_every_command(cmd, user_folder, ideal_run, capsys):
    before = snapshot(user_folder)
    code = main([a.format(f=user_folder, run=ideal_run) for a in cmd])
    assert code == 2
    assert snapshot(user_folder) == before
    assert not [p for p in user_folder.parent.iterdir() if p.name.startswith(".")]
    capsys.readouterr()


def test_force_adds_the_runs_files_and_changes_none_of_the_users(user_folder, capsys):
    before = snapshot(user_folder)
    (user_folder / "graph.json").unlink()  # (the one name a run writes)
    del before["graph.json"]
    assert main(["design", "cube", "--hardware", "none", "--no-report", "--force",
                 "-o", str(user_folder)]) == 0
    after = snapshot(user_folder)
    assert {k: after[k] for k in before} == before
    assert {"graph.json", "linkage.json", "run.json"} <= set(after)
    assert rundir.read_marker(user_folder)["stages"].keys() == {"design"}


def test_output_dot_is_refused_before_any_work(user_folder, monkeypatch, capsys):
    monkeypatch.chdir(user_folder)
    t0 = time.perf_counter()
    assert main(["design", "sphere", "-o", "."]) == 2
    assert time.perf_counter() - t0 < 2.0  # refused up front, not after the design
    one_error_line(capsys, "-o")
    assert not [p for p in user_folder.iterdir() if p.name.startswith(".")]


def test_rerunning_design_keeps_what_later_stages_wrote(tmp_path, capsys):
    run = tmp_path / "cube"
    assert main(["design", "cube", "--hardware", "none", "--no-report", "-o", str(run)]) == 0
    assert main(["optimize", str(run), "--samples", "30", "--no-report"]) == 0
    optimised = (run / "linkage.json").read_bytes()
    assert (run / "design").is_dir() and (run / "history.csv").is_file()
    capsys.readouterr()
    assert main(["design", "cube", "--hardware", "none", "--no-report", "-o", str(run)]) == 0
    err = capsys.readouterr().err
    assert "previous" in err and "design" in err and "history.csv" in err
    prev = run / "previous"
    assert (prev / "design" / "linkage.json").is_file() and (prev / "history.csv").is_file()
    assert not (run / "design").exists() and not (run / "history.csv").exists()
    assert (run / "linkage.json").read_bytes() != optimised


def test_a_failed_commit_leaves_the_folder_as_it_was(tmp_path):
    run = tmp_path / "run"
    rundir.commit(run, "design", {"graph.json": "{}", "linkage.json": "{}"})
    before = snapshot(run)

    def boom(path):
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        rundir.commit(run, "design", {"graph.json": "new", "linkage.json": boom})
    assert snapshot(run) == before
    assert not [p for p in run.iterdir() if p.name.startswith(".")]


def test_files_and_folders_follow_the_umask(tmp_path, cube_build):
    old = os.umask(0o022)
    try:
        run = tmp_path / "cube"
        assert main(["design", "cube", "--no-report", "-o", str(run)]) == 0
    finally:
        os.umask(old)
    for name in ("graph.json", "linkage.json", "run.json"):
        assert (run / name).stat().st_mode & 0o777 == 0o644, name
    kit = cube_build[0] / "kit"
    assert kit.stat().st_mode & 0o777 == 0o777 & ~old
    assert (kit / "parts.json").stat().st_mode & 0o777 == 0o666 & ~old


def test_an_interrupt_as_a_file_or_folder_is_made_leaves_nothing(tmp_path, monkeypatch):
    """Ctrl-C or SIGTERM the moment a temporary file or folder exists (the CI once caught
    a SIGTERM there: a '.anneal.checkpoint.json.*' was left): it is removed, and the
    file it would replace is as it was."""
    from linkcad.files import atomic_dir, write_text

    target = tmp_path / "a.json"
    target.write_text("old")
    real_open, real_mkdir = os.open, os.mkdir

    def open_then_interrupt(*args, **kw):
        os.close(real_open(*args, **kw))
        raise KeyboardInterrupt

    def mkdir_then_interrupt(path, mode=0o777, *args, **kw):
        real_mkdir(path, mode)
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "open", open_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_text(target, "new")
    monkeypatch.setattr(os, "open", real_open)
    monkeypatch.setattr(os, "mkdir", mkdir_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        with atomic_dir(tmp_path / "kit"):
            pass
    monkeypatch.setattr(os, "mkdir", real_mkdir)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    assert target.read_text() == "old"


def test_sigterm_is_handled_as_ctrl_c(tmp_path):
    run = tmp_path / "ell"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT),
                                                      os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "linkcad.cli"]
    subprocess.run(cmd + ["design", "ellipsoid", "--hardware", "none", "--no-report",
                          "-o", str(run)], check=True, env=env, capture_output=True)
    proc = subprocess.Popen(cmd + ["optimize", str(run), "--samples", "200000", "--segment",
                                   "50", "--no-report"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (run / "anneal.checkpoint.json").exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "--resume" in err
    assert not [p.name for p in run.iterdir() if p.name.startswith(".")]
    assert json.loads((run / "linkage.json").read_text())["optimize"]["interrupted"] is True


def kernel_interrupted():
    """The SystemError a signal raises when it lands while numba boxes a result."""
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as cause:
            raise SystemError("CPUDispatcher(edge_rows) returned a result with an "
                              "exception set") from cause
    except SystemError as exc:
        return exc


def test_a_signal_inside_a_kernel_is_an_interrupt_not_an_internal_error(tmp_path, monkeypatch,
                                                                       capsys):
    from linkcad.errors import is_interrupt
    from linkcad.optimize import runner

    assert is_interrupt(kernel_interrupted()) and not is_interrupt(SystemError("x"))
    run = tmp_path / "cube"
    assert main(["design", "cube", "--hardware", "none", "-o", str(run), "--no-report"]) == 0
    before = (run / "linkage.json").read_text()
    real = runner.run

    def run_then_signal(problem, state, executor, on_segment=None, **kw):
        def segment_then_signal(st):  # the signal lands in a kernel after one segment
            on_segment(st)
            raise kernel_interrupted()
        real(problem, state, executor, on_segment=segment_then_signal, **kw)

    monkeypatch.setattr(runner, "run", run_then_signal)
    code = main(["optimize", str(run), "--samples", "2000", "--segment", "50", "--no-report"])
    err = capsys.readouterr().err
    assert code == 130 and "internal error" not in err and "--resume" in err
    link = json.loads((run / "linkage.json").read_text())
    assert link["optimize"]["interrupted"] is True and before != json.dumps(link)
    monkeypatch.setattr(runner, "run", lambda *a, **k: (_ for _ in ()).throw(SystemError("x")))
    assert main(["optimize", str(run), "--samples", "10", "--no-report"]) == 70
    assert "internal error: SystemError" in capsys.readouterr().err


@pytest.mark.parametrize("args, item", [
    (["design", "cube", "--size", "inf"], "--size"),
    (["design", "cube", "--size", "nan"], "--size"),
    (["design", "cube", "--size", "-3"], "--size"),
    (["design", "cube", "--size", "0"], "--size"),
    (["build", "sphere", "--size", "1e9"], "--size"),  # (its design ran an hour, deaf to ^C)
    (["design", "cube", "--surface-tol", "inf"], "--surface-tol"),
    (["design", "cube", "--nodes", "1"], "--nodes"),
    (["design", "cube", "--max-valence", "x"], "--max-valence"),
    (["optimize", "{run}", "--segment", "0"], "--segment"),
    (["optimize", "{run}", "--samples", "-5"], "--samples"),
    (["optimize", "{run}", "--samples", "0"], "--samples"),
    (["optimize", "{run}", "--time-budget", "0"], "--time-budget"),
    (["optimize", "{run}", "--min-dihedral", "95"], "--min-dihedral"),
    (["kit", "{run}", "--samples", "1"], "--samples"),
    (["deform", "{run}", "--steps", "1"], "--steps"),
    (["edit", "cube", "--port", "70000"], "--port"),
    (["design", "cube", "--hardware", "nonexistent"], "--hardware"),
])
def test_bad_options_get_one_line(args, item, ideal_run, capsys):
    before = snapshot(ideal_run)
    code = _run([a.format(run=ideal_run) for a in args])
    assert code == 2
    line = one_error_line(capsys, item)
    assert "site-packages" not in line
    assert snapshot(ideal_run) == before


def _run(argv):
    try:
        return main(argv)
    except SystemExit as exc:  # argparse refusals exit (status 2) like any CLI
        return exc.code


def test_a_size_past_the_limit_is_refused_by_the_api_too():
    """The Python API (and a hand-edited graph.json's size) meet the same limit."""
    import linkcad
    from linkcad.surface.mesh import MAX_SIZE

    with pytest.raises(LinkcadError, match="--size: must be a finite size > 0 and <= 100000"):
        linkcad.design("sphere", size=10 * MAX_SIZE)


def test_unknown_preset_lists_the_known_ones(capsys):
    assert _run(["design", "cube", "--hardware", "nonexistent"]) == 2
    line = one_error_line(capsys, "--hardware")
    assert "nonexistent" in line and "'m3'" in line and "templates" not in line


def test_kit_and_deform_refuse_an_ideal_joint_run(ideal_run, capsys):
    for cmd in (["kit", str(ideal_run), "--samples", "2"], ["deform", str(ideal_run)]):
        before = snapshot(ideal_run)
        assert main(cmd) == 2
        assert "ideal joints" in one_error_line(capsys, "--hardware")
        assert snapshot(ideal_run) == before


M3 = (ROOT / "templates" / "hardware" / "m3.toml").read_text()


@pytest.mark.parametrize("change, item", [
    (("clearance_hole = 3.4", "clearance_hole = 2.9"), "[bolt] clearance_hole"),
    (("width = 6.0", "width = 3.5"), "[bar] width"),
    (("thickness = 3.0", "thickness = nan"), "[bar] thickness"),
    (("thickness = 3.0", "thickness = inf"), "[bar] thickness"),
    (("axial = 0.3", "axial = -0.1"), "[gaps] axial"),
    (("pilot_hole = 2.5", "pilot_hole = 3.5"), "[hub] pilot_hole"),
    (("label_depth = 0.4", "label_depth = 2.0"), "[print] label_depth"),
    (("thread = \"M3-0.5\"", "thread = 3"), "[bolt] lengths, thread"),
])
def test_inconsistent_presets_are_named(tmp_path, change, item):
    assert change[0] in M3
    p = tmp_path / "hw.toml"
    p.write_text(M3.replace(*change))
    with pytest.raises(LinkcadError) as err:
        load_hardware(str(p))
    assert item in str(err.value)


def test_a_preset_that_is_not_utf8_is_named(tmp_path):
    p = tmp_path / "hw.toml"
    p.write_bytes(M3.encode().replace(b"# Default", b"# D\xe9fault"))
    with pytest.raises(LinkcadError, match="UTF-8"):
        load_hardware(str(p))


@pytest.mark.parametrize("mesh", ["triangle", "sheet"])
def test_meshes_without_volume_are_refused(tmp_path, mesh, capsys):
    if mesh == "triangle":
        m = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    else:
        m = trimesh.creation.box(extents=(1, 1, 1e-6))
    path = tmp_path / f"{mesh}.stl"
    m.export(path)
    assert main(["design", str(path), "-o", str(tmp_path / "run")]) == 2
    assert "flat" in one_error_line(capsys, "")
    assert not (tmp_path / "run").exists()


def test_inverted_and_open_meshes_are_repaired_with_a_word(tmp_path, capsys):
    m = trimesh.creation.icosphere(subdivisions=3)
    m.invert()
    m.update_faces(np.arange(len(m.faces)) != 5)  # a hole
    path = tmp_path / "ball.stl"
    m.export(path)
    assert main(["design", str(path), "--hardware", "none", "--nodes", "12", "--no-report",
                 "-o", str(tmp_path / "run")]) == 0
    err = capsys.readouterr().err
    assert "flipped" in err and "filled 1 of 1 holes" in err
    lk = json.loads((tmp_path / "run" / "linkage.json").read_text())
    c = np.asarray(lk["center"])
    p = np.array([t["p"] for t in lk["tracks"] if t["node"] is not None])
    n = np.array([t["n"] for t in lk["tracks"] if t["node"] is not None])
    assert (np.einsum("ij,ij->i", p - c, n) > 0).all()  # tracks point out


def test_track_longer_than_the_model_is_named(tmp_path, capsys):
    from linkcad.graph.shapes import builtin_shape

    g = builtin_shape("cube")[1].to_dict()
    g["L"] = [1e5] * len(g["nodes"])
    path = tmp_path / "g.json"
    path.write_text(json.dumps(g))
    assert main(["design", "cube", "--graph", str(path), "-o", str(tmp_path / "r")]) == 2
    assert "longer than the whole model" in one_error_line(capsys, "L[0]")


def test_a_ratio_above_one_is_refused():
    from linkcad.api import check_folds

    class Fake:
        extra = {"contraction_ratio": 1.2, "collision": {"alpha": 0.5}}
        alpha_range = (0.1, 0.9)

    with pytest.raises(LinkcadError, match="grows as it folds"):
        check_folds(Fake(), None)


def test_a_growing_box_with_hardware_is_optimised_not_refused():
    """With hardware the annealer can shorten the tracks of a box that grows (a flat
    shape's): ``design`` warns and ``build`` optimises it first."""
    from linkcad.api import check_folds
    from linkcad.errors import LinkcadWarning
    from linkcad.optimize.objective import rescue_samples

    class Fake:
        extra = {"contraction_ratio": 1.0456, "kit_contraction_ratio": 1.0084,
                 "collision": {"alpha": 0.5}}
        alpha_range = (0.1, 0.9)
        n_units = 40

    with pytest.warns(LinkcadWarning, match=r"grows as it folds .*1\.0456.*linkcad optimize"):
        check_folds(Fake(), load_hardware("m3"))
    assert rescue_samples(Fake()) > 0


def test_a_design_that_cannot_fold_says_the_size_that_does(tmp_path, capsys):
    assert main(["design", "sphere", "--no-report", "-o", str(tmp_path / "s")]) == 0
    err = capsys.readouterr().err
    assert "warning: the kit's parts would contract to 1.000" in err and "--size" in err
    size = int(err.split("--size ")[1].split()[0])
    assert main(["design", "sphere", "--no-report", "--size", str(size),
                 "-o", str(tmp_path / "t")]) == 0
    assert "warning" not in capsys.readouterr().err
    lk = json.loads((tmp_path / "t" / "linkage.json").read_text())
    assert lk["contraction_ratio"] < 0.9


def test_unknown_thread_is_warned_not_hidden():
    from linkcad.kit.parts import Part
    from linkcad.kit.solids import part_solid

    hw = load_hardware("m3")
    part = Part("BOLT-M7", "bolt", {"thread": "M7-0.9", "length": 10.0, "diameter": 7.0,
                                    "head_diameter": 11.0, "head_height": 7.0})
    with pytest.warns(UserWarning, match="M7-0.9"):
        part_solid(part, hw)


def test_a_call_in_a_child_returns_raises_and_is_ended_by_an_interrupt():
    """``machine.in_child`` runs a call that holds the GIL (as manifold3d's Minkowski sum
    does) where a signal can still end it: the parent raises at once, the child is gone."""
    import multiprocessing
    import threading

    from linkcad.machine import in_child

    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # (conftest)
    assert in_child(sum, range(1000)) == 499500
    with pytest.raises(ZeroDivisionError):
        in_child(divmod, 1, 0)
    before = {p.pid for p in multiprocessing.active_children()}
    threading.Timer(1.5, os.kill, (os.getpid(), signal.SIGINT)).start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        in_child(sum, range(10 ** 12))  # about an hour in C, GIL held
    assert time.monotonic() - t0 < 5
    assert {p.pid for p in multiprocessing.active_children()} <= before


def test_calls_in_children_come_back_in_order_and_an_interrupt_ends_them_all():
    """``machine.map_in_children`` (the graph screen of ``build --optimize``): results in
    the items' order, a child's exception raised in the parent, and Ctrl-C ends every
    child at once (a process pool's shutdown would wait for its tasks)."""
    import multiprocessing
    import threading

    from linkcad.machine import map_in_children

    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # (conftest)
    assert map_in_children(sum, [range(n) for n in (10, 1000, 3)], 2) == [45, 499500, 3]
    with pytest.raises(ValueError):
        map_in_children(float, ["1.5", "one"], 2)
    before = {p.pid for p in multiprocessing.active_children()}
    threading.Timer(2.0, os.kill, (os.getpid(), signal.SIGINT)).start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        map_in_children(sum, [range(10 ** 12)] * 2, 2)  # hours in C, GIL held
    assert time.monotonic() - t0 < 6
    assert {p.pid for p in multiprocessing.active_children()} <= before
    # an interrupt while the pool is still starting (it takes seconds under load) is held
    # until the pool can be ended: no child is left computing
    threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT)).start()
    with pytest.raises(KeyboardInterrupt):
        map_in_children(sum, [range(10 ** 12)] * 2, 2)
    assert {p.pid for p in multiprocessing.active_children()} <= before


def test_a_worker_that_dies_is_an_error_not_a_hang():
    """A child killed mid-task (the kernel's OOM killer) never sends its task back, and
    a pool would wait for it for ever: ``map_in_children`` names it on one line, at once,
    and leaves no child."""
    import multiprocessing

    from linkcad.machine import map_in_children

    before = {p.pid for p in multiprocessing.active_children()}
    t0 = time.monotonic()
    with pytest.raises(LinkcadError, match=r"exit code -9 .*\(fix: set LINKCAD_WORKERS=1"):
        map_in_children(signal.raise_signal, [signal.SIGKILL] * 2, 2)
    assert time.monotonic() - t0 < 60
    assert {p.pid for p in multiprocessing.active_children()} <= before


def test_default_workers_come_from_the_environment(monkeypatch, tmp_path, capsys):
    """``LINKCAD_WORKERS`` sets the default worker count (a machine shared with other
    work); unset, it is the CPUs; a bad value is named before any work."""
    from linkcad import machine

    monkeypatch.setenv("LINKCAD_WORKERS", " 3 ")
    assert machine.cores() == 3
    monkeypatch.delenv("LINKCAD_WORKERS")
    assert machine.cores() == len(os.sched_getaffinity(0))
    for bad in ("0", "two", "-1", "1.5"):
        monkeypatch.setenv("LINKCAD_WORKERS", bad)
        with pytest.raises(LinkcadError, match=r"LINKCAD_WORKERS: .* \(fix: set LINKCAD_WORK"):
            machine.cores()
    assert main(["design", "cube", "--no-report", "-o", str(tmp_path / "run")]) == 2
    assert "set LINKCAD_WORKERS" in one_error_line(capsys, "LINKCAD_WORKERS")
    assert not (tmp_path / "run").exists()  # named before any work


def test_an_error_raised_in_a_worker_arrives_whole(monkeypatch):
    """A worker pool sends back what its workers raise, pickled: the kit's part makers
    and writers raise a :class:`LinkcadError` there, and the user reads the same line,
    with its item and fix (a bad ``LINKCAD_WORKERS`` in a worker, here)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from linkcad import machine

    monkeypatch.setenv("LINKCAD_WORKERS", "two")
    with pytest.raises(LinkcadError) as here:
        machine.cores()
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as ex:
        with pytest.raises(LinkcadError) as there:
            ex.submit(machine.cores).result()
    got, want = there.value, here.value
    assert (str(got), got.message, got.source, got.item, got.fix) == \
        (str(want), want.message, want.source, want.item, want.fix)
    assert got.item == "LINKCAD_WORKERS" and got.fix


def test_children_end_with_a_parent_killed_outright():
    """A parent killed with SIGKILL (no clean-up runs) leaves no child computing: the
    children of ``map_in_children`` are killed with it (Linux)."""
    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux's")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT),
                                                      os.environ.get("PYTHONPATH", "")]))
    code = ("from linkcad.machine import map_in_children\n"
            "map_in_children(sum, [range(10 ** 12)] * 2, 2)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], env=env)
    deadline = time.time() + 120
    kids = []
    while time.time() < deadline and len(kids) < 2:
        time.sleep(0.05)
        kids = [k for k in _children_of(proc.pid) if b"spawn_main" in _cmdline(k)]
    try:
        assert len(kids) == 2, "the children did not start"
        time.sleep(1.0)  # (their initializer has run)
    finally:
        proc.kill()
        proc.wait(timeout=60)
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.05)
    assert not any(_alive(k) for k in kids)


def _alive(pid):
    try:  # (a zombie has ended: it only waits for its parent's parent to reap it)
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except OSError:
        return False


def test_ending_children_survives_a_second_interrupt():
    """What a pool had started is ended even when it never became a pool (an interrupt
    inside ``Pool()``) and when a second Ctrl-C comes while it ends; that interrupt is
    raised after."""
    import multiprocessing as mp

    from linkcad.machine import end_children

    ctx = mp.get_context("spawn")
    before = set(mp.active_children())
    started = [ctx.Process(target=time.sleep, args=(600,), daemon=True) for _ in range(2)]
    for p in started:
        p.start()

    class Pool:  # its first terminate is interrupted
        calls = 0

        def terminate(self):
            Pool.calls += 1
            if Pool.calls == 1:
                raise KeyboardInterrupt

        def join(self):
            pass

    with pytest.raises(KeyboardInterrupt):
        end_children(Pool(), before)
    assert Pool.calls == 2
    assert not any(p.is_alive() for p in started)
    assert set(mp.active_children()) <= before
    end_children(None, before)  # (nothing left: nothing raised)


def test_sigterm_during_the_surface_offset_exits_at_once(tmp_path):
    """``design --thicken`` on a mesh: a SIGTERM while manifold3d offsets the surface ends
    the run within seconds, with the interrupt's exit status and nothing written."""
    from test_thicken import jack

    path = jack(tmp_path / "jack.obj", arm=40.0)
    run = tmp_path / "run"
    proc = _linkcad(["design", str(path), "--size", "400", "--thicken", "30", "--no-report",
                     "-o", str(run)])
    deadline = time.time() + 60  # until the offset's child process is running
    while time.time() < deadline and not _children_of(proc.pid):
        time.sleep(0.05)
    assert _children_of(proc.pid), "the offset did not start in a child process"
    time.sleep(0.5)
    err = _interrupted(proc, signal.SIGTERM)
    assert "Traceback" not in err
    assert not run.exists() or not any(run.iterdir())


def _linkcad(argv, **env):
    """``linkcad ARGV`` as a process of its own, this checkout's package first."""
    env = dict(os.environ, **env, PYTHONPATH=os.pathsep.join([str(ROOT),
                                                             os.environ.get("PYTHONPATH", "")]))
    return subprocess.Popen([sys.executable, "-m", "linkcad.cli"] + argv, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _interrupted(proc, sig):
    """Send ``sig``; the run must end within 5 s with the interrupt's status. Its stderr."""
    t0 = time.monotonic()
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:  # (leave no run loading the machine)
        proc.kill()
        raise
    assert time.monotonic() - t0 < 5, err
    assert proc.returncode == 130, err
    return err


def _cmdline(pid):
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _children_of(pid):
    try:
        return [int(c) for c in
                Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def test_ctrl_c_while_build_screens_its_graphs_ends_the_children_and_writes_nothing(tmp_path):
    """``build MESH --optimize 5m`` anneals its candidate graphs in child processes first:
    Ctrl-C then ends the run within seconds, with the interrupt's status, no child left
    running and no run folder."""
    import trimesh

    path = tmp_path / "egg.obj"
    trimesh.creation.icosphere(3).apply_scale((1.0, 0.8, 0.65)).export(path)
    run = tmp_path / "run"
    proc = _linkcad(["build", str(path), "--size", "400", "--optimize", "5m", "--no-report",
                     "-o", str(run)], LINKCAD_WORKERS="2")  # (two graphs at once)
    # until the screen's children are running: its graph choice designs seven graphs first,
    # which took over 120 s on CI beside the other tests
    deadline = time.time() + 400
    kids = []
    try:
        while time.time() < deadline and len(kids) < 2 and proc.poll() is None:
            time.sleep(0.05)
            kids = [k for k in _children_of(proc.pid) if b"spawn_main" in _cmdline(k)]
        if len(kids) < 2:  # (say what the run did; leave no build running)
            proc.kill()
            raise AssertionError("the graphs were not annealed in child processes: "
                                 + proc.communicate(timeout=60)[1][-2000:])
    except BaseException:
        if proc.poll() is None:
            proc.kill()
        raise
    time.sleep(1.0)
    err = _interrupted(proc, signal.SIGINT)
    assert "annealing the automatic graphs" in err and not run.exists()
    assert not any(Path(f"/proc/{k}").exists() for k in kids)
