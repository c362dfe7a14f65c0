"""Shared fixtures: built-in linkages, seeded random graphs, the shared meshes."""

import time
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from linkcad.graph.autograph import graph_with_nodes
from linkcad.graph.shapes import builtin_shape, shape_names
from linkcad.linkage.design import design_linkage
from linkcad.presets import load_hardware

SHARED_MESHES = Path(__file__).resolve().parents[2] / "shared" / "meshes"


def pytest_configure(config):
    """Ctrl-C raises KeyboardInterrupt here and in the processes the tests start; with
    xdist, compile the numba kernels once before the workers start (each would compile
    them itself, at the same time: about a minute on a fresh checkout)."""
    import os
    import signal

    # a shell or runner that starts the tests in the background starts them with SIGINT
    # ignored, which every child inherits and Python then keeps: the tests of what an
    # interrupt does would send theirs into nothing and wait for ever (CI ran out its
    # 5400 s so); a handler, unlike an ignore, is reset to the default by exec
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if hasattr(config, "workerinput") or not config.getoption("numprocesses", None) or \
            os.environ.get("NUMBA_DISABLE_JIT", "0") != "0":
        return
    from warm_kernels import stale, warm

    if not stale():
        return
    print("compiling the numba kernels once for the workers (about 40 s here)", flush=True)
    for why in warm():
        config.issue_config_time_warning(pytest.PytestWarning(
            f"warming the kernel caches failed ({why}): the tests compile them"), stacklevel=2)


def shared_mesh(name):
    """Path of a mesh in ../shared/meshes, or skip the test with the reason."""
    path = SHARED_MESHES / f"{name}.obj"
    if not path.is_file():
        pytest.skip(f"{path} is absent (../shared/meshes is not beside the checkout)")
    return path


@pytest.fixture(scope="session")
def cube_build(tmp_path_factory):
    """`linkcad build cube` end to end (the paper's fabricated CUBE), timed; shared
    read-only by the kit and report tests: (run folder, exit code, seconds)."""
    from linkcad.cli.main import main

    out = tmp_path_factory.mktemp("cube") / "run"
    t0 = time.perf_counter()
    code = main(["build", "cube", "-o", str(out)])
    return out, code, time.perf_counter() - t0


@lru_cache(maxsize=None)
def builtin_linkage(name, hardware="m3"):
    return builtin_linkage_and_graph(name, hardware)[0]


def builtin_linkage_and_graph(name, hardware="m3"):
    mesh, graph = builtin_shape(name)
    hw = None if hardware is None else load_hardware(hardware)
    return design_linkage(mesh, graph, hw)


@lru_cache(maxsize=None)
def _surface(name):
    return builtin_shape(name)[0]


def random_linkage(seed, hardware=None):
    """A linkage on a random graph on sphere / ellipsoid / torus (seeded).

    The graph comes from the automatic proposer started at a random vertex
    with a random node count; track lengths are jittered around the
    default so the linkages differ in more than topology.
    """
    rng = np.random.default_rng(seed)
    shape = ("sphere", "ellipsoid", "torus")[seed % 3]
    mesh = _surface(shape)
    k = int(rng.integers(8, 15))
    graph = graph_with_nodes(mesh, k, start=int(rng.integers(len(mesh.vertices))))
    from linkcad.graph.tracks import default_lengths

    graph.L = default_lengths(graph.nodes, graph.edges) * rng.uniform(0.6, 1.1, len(graph.nodes))
    hw = None if hardware is None else load_hardware(hardware)
    return design_linkage(mesh, graph, hw)[0]


BUILTINS = shape_names()


def move_sequence(problem, start, steps, seed, keep=0.6, node_share=0.7, node_step=0.15,
                  length_step=0.15, until=None):
    """Samples of a random walk of node moves and L changes from ``start`` (each from the
    last one kept, as a chain walks: a new sample is kept with probability ``keep``),
    each with the sample it was built from; ``until``: stop at that many samples."""
    from linkcad.optimize import problem as samples

    rng = np.random.default_rng(seed)
    s, out = start, []
    N = len(problem.P0)
    for _ in range(steps):
        if until is not None and len(out) >= until:
            break
        i = int(rng.integers(N))
        P, L = s.P.copy(), s.L.copy()
        if rng.random() < node_share:
            step = problem.tangent_step(i, rng, node_step * problem.radius[i])
            P[i] = problem.project((P[i] + step)[None])[0]
        else:
            L[i] *= np.exp(length_step * rng.normal())
        new, _ = samples.evaluate(problem, P, L, s.n, "ratio", base=s)
        if new is not None:
            out.append((s, new))
            if rng.random() < keep:
                s = new
    return out
