"""What the benchmarks share: the suites' linkages, timing, the machine, repositioning."""

import time
from pathlib import Path

import numpy as np

# (label, torus grid or None for the cube): 24 to ~380 scissor units; then the
# shared meshes with automatic graphs of the paper's sizes (150-212 units)
CCD_SUITE = (("cube", None), ("torus 4x3", (4, 3)), ("torus 6x4", (6, 4)),
             ("torus 10x5", (10, 5)), ("torus 14x7", (14, 7)))


CCD_MESHES = (("octopus", 71), ("bob", 58), ("beanbag", 59))


def median_ms(fn, repeat):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1000 * float(np.median(ts))


def suite_surface(spec, size, meshes):
    """(mesh, graph) of a benchmark entry at a size.

    ``spec``: None for the cube, a built-in shape name, (mesh name, nodes) for
    a shared mesh with an automatic graph, or a torus grid (nu, nv).
    """
    from linkcad.graph.autograph import propose_graph
    from linkcad.graph.shapes import builtin_shape, prepared, torus_grid
    from linkcad.surface.mesh import load_mesh, prepare_mesh

    if spec is None or isinstance(spec, str):
        return builtin_shape(spec or "cube", size)
    if isinstance(spec[0], str):
        mesh = prepare_mesh(load_mesh(Path(meshes) / f"{spec[0]}.obj"), size=size)
        return mesh, propose_graph(mesh, nodes=spec[1])
    return prepared(*torus_grid(1.0, 0.4, *spec), size=size, source="torus")


def fitted_surface(spec, hw, margin=1.05, meshes="../shared/meshes"):
    """(mesh, graph) at 200 mm, or at ``margin`` x the size ``hw`` needs when larger."""
    from linkcad.linkage.design import design_linkage
    from linkcad.linkage.mechanics import min_scale

    size = 200.0
    for _ in range(2):  # design, then redesign at the size the joints need
        mesh, graph = suite_surface(spec, size, meshes)
        if hw is None:
            break
        k = min_scale(design_linkage(mesh, graph, None)[0], hw)
        if k is None or k <= 1.0:
            break
        size *= k * margin
    return mesh, graph


def suite_linkage(grid, hardware="m3", meshes="../shared/meshes"):
    """A linkage of the CCD suite at the smallest size its hardware fits (x1.05).

    ``grid``: a torus grid, None for the cube, or (mesh name, nodes) for a
    shared mesh with an automatic graph. ``hardware=None``: ideal joints at
    200 mm, alpha range [0, 1].

    Returns
    -------
    linkage, graph, mesh
    """
    from linkcad.linkage.design import design_linkage
    from linkcad.presets import load_hardware

    hw = None if hardware is None else load_hardware(hardware)
    mesh, graph = fitted_surface(grid, hw, 1.05, meshes)
    link, graph = design_linkage(mesh, graph, hw)
    return link, graph, mesh


def machine():
    import os
    import platform

    return {"cpus": os.cpu_count(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine()}


def reposition(mesh, graph, link, hw, time_budget, seed, workers, limits=None,
               objective="ratio"):
    """Anneal ``workers`` chains for ``time_budget`` s; (problem, run state, seconds)."""
    from linkcad.optimize import runner as chains
    from linkcad.optimize.anneal import Schedule
    from linkcad.optimize.problem import Problem

    problem = Problem(mesh, graph, link, hw, limits)
    schedule = Schedule(objective=objective)
    schedule.samples = chains.calibrate_samples(problem, schedule, time_budget, workers, workers)
    state = chains.new_run(problem, schedule, seed, workers, calibrated=True)
    t = time.perf_counter()
    chains.run_local(problem, state, workers, segment=500, time_budget=time_budget)
    return problem, state, time.perf_counter() - t
