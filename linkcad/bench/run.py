"""``linkcad bench WHAT``: run one benchmark, print its table, write its JSON."""

from linkcad.bench.ccd import HEADER, MOVE_REPEATS, bench_ccd
from linkcad.bench.optimize import OPTIMIZE_HEADER, bench_optimize
from linkcad.bench.suite import machine


def run(what, out, repeat=20, peer=True, time_budget=300.0, seed=0, shapes=None,
        repositioned=None, workers=1, optimize=None, objective="ratio", meshes=False,
        size=400.0, hardware=None):
    """Run a benchmark, print its table and write ``out/WHAT.json``."""
    from pathlib import Path

    from linkcad.files import write_json

    if what == "ccd":
        print(HEADER, flush=True)
        rows = bench_ccd(repeat, peer=peer)
        extra = {"repeat": repeat, "move_repeats": MOVE_REPEATS}
    elif what == "deform" and repositioned:
        from linkcad.bench.deform import REPOSITIONED_HEADER, bench_deform_repositioned

        print(REPOSITIONED_HEADER, flush=True)
        rows = bench_deform_repositioned(repositioned, shapes=shapes)
        extra = {"hardware": "m3", "steps": 90, "repositioned": str(repositioned)}
        what = "deform_repositioned"
    elif what == "deform" and optimize:
        from linkcad.bench.deform import (
            OPTIMIZED_HEADER,
            OPTIMIZED_MIN_DIHEDRAL,
            bench_deform_optimized,
        )

        print(OPTIMIZED_HEADER, flush=True)
        rows = bench_deform_optimized(optimize, seed, workers, shapes,
                                      save=Path(out) / "deform_optimized")
        extra = {"hardware": "m3", "steps": 90, "optimize_s": optimize, "seed": seed,
                 "workers": workers, "min_dihedral_deg": OPTIMIZED_MIN_DIHEDRAL}
        what = "deform_optimized"
    elif what == "deform":
        from linkcad.bench.deform import HEADER as DEFORM_HEADER
        from linkcad.bench.deform import bench_deform

        print(DEFORM_HEADER, flush=True)
        rows = bench_deform(shapes)
        extra = {"hardware": "m3", "steps": 90}
    elif what == "edit":
        from linkcad.bench.edit import HEADER as EDIT_HEADER
        from linkcad.bench.edit import bench_edit

        print(EDIT_HEADER, flush=True)
        rows = bench_edit(shapes)
        extra = {"hardware": "m3", "target_ms": 100}
    elif what == "kit" and meshes:
        from linkcad.bench.kit_meshes import HEADER as MESHES_HEADER
        from linkcad.bench.kit_meshes import bench_kit_meshes

        print(MESHES_HEADER, flush=True)
        rows = bench_kit_meshes(size, only=shapes, workers=max(workers, 2))
        extra = {"samples": 32, "hardware": "m3", "size_mm": size}
        what = "kit_meshes"
    elif what == "kit":
        from linkcad.bench.kit import HEADER as KIT_HEADER
        from linkcad.bench.kit import bench_kit

        print(KIT_HEADER, flush=True)
        rows = bench_kit(shapes)
        extra = {"samples": 32, "workers": 2, "hardware": "m3"}
    elif hardware is not None:
        from linkcad.bench.optimize_hardware import HEADER as HW_HEADER
        from linkcad.bench.optimize_hardware import bench_optimize_hardware

        print(HW_HEADER, flush=True)
        rows = bench_optimize_hardware(time_budget, seed, shapes, hardware, size)
        extra = {"time_budget_s": time_budget, "seed": seed, "hardware": hardware,
                 "size_mm": size, "chains": 1}
        what = "optimize_hardware"
    else:
        print(OPTIMIZE_HEADER, flush=True)
        rows = bench_optimize(time_budget, seed, shapes, save=Path(out) / "optimize",
                              workers=workers, objective=objective)
        extra = {"time_budget_s": time_budget, "seed": seed, "joints": "ideal",
                 "objective": objective,
                 "workers": workers, "chains": workers}
    out = Path(out)
    write_json(out / f"{what}.json", {"benchmark": what, **extra, "machine": machine(),
                                       "rows": rows})
    print(f"wrote {out / (what + '.json')}")
    bugs = [r for r in rows if isinstance(r, dict) and r.get("disagrees")]
    if bugs:
        print(f"linkcad: error: bench {what}: {len(bugs)} rows disagree with their peers "
              f"({', '.join(str(r.get('shape', r.get('linkage'))) for r in bugs)})")
        return 1
    return 0
