"""``linkcad deform RUN``: bend the bars (paper 5.3) and write the polylines."""

import sys
import time

import numpy as np

from linkcad.cli.common import run_hardware
from linkcad.cli.options import count, duration, number
from linkcad.errors import LinkcadError, interrupts_raised, warn

CHECKPOINT = "deform.checkpoint.json"


def add_parsers(sub):
    p = sub.add_parser("deform", help="bend bars to contract further with thick bars and "
                       "joints (paper 5.3); writes polylines into linkage.json")
    p.add_argument("run", help="run directory (or its linkage.json)")
    p.add_argument("--steps", type=count(2), default=90,
                   help="contraction steps over theta in [0, pi]")
    p.add_argument("--segments", type=count(1), default=None,
                   help="segments per arm (default: particle spacing <= its radius)")
    p.add_argument("--max-deviation", type=number(unit=" mm"), default=3.0,
                   help="largest bend away from the straight arm, mm (default 3)")
    p.add_argument("--max-curvature", type=number(unit=" 1/mm"), default=1 / 30,
                   help="largest curvature, 1/mm (default 1/30: bend radius >= 30 mm)")
    p.add_argument("--hardware", default=None, help="preset (default: the run's)")
    p.add_argument("--time-budget", default=None, type=duration,
                   help="stop after this long, e.g. 5m; the best so far is written and "
                        "--resume continues (default: no limit)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    p.add_argument("--no-report", action="store_true", help="do not rewrite report.html")
    p.set_defaults(func=cmd_deform)


def cmd_deform(args):
    from linkcad import rundir
    from linkcad.deform import model as rods
    from linkcad.deform.solve import bent_linkage, deform
    from linkcad.files import json_text, read_json, write_json
    from linkcad.linkage.model import read_linkage
    from linkcad.runs import resolve

    run = resolve(args.run)
    src = run / "linkage.json"
    straight = run / "linkage.straight.json"
    base = straight if straight.is_file() else src  # always bend the straight design
    linkage = read_linkage(base)
    linkage.polylines = {}
    raw = read_json(base)
    hw = run_hardware(run, args.hardware)
    if args.steps < 2:
        raise LinkcadError("need at least 2 steps", item="--steps",
                           fix="give --steps 2 or more (the default is 90)")
    start = None
    ck = run / CHECKPOINT
    if args.resume:
        if not ck.is_file():
            raise LinkcadError("no checkpoint to resume", source=str(ck),
                               fix="run 'linkcad deform' without --resume first")
        data = read_json(ck)
        start = {"X": np.array(data["X"], float), "step": int(data["step"])}
    limits = rods.Limits(args.max_deviation, args.max_curvature)
    from linkcad.cli.common import parse_duration

    budget = None if args.time_budget is None else parse_duration(args.time_budget)
    state = {}
    t0 = time.perf_counter()

    def progress(s, n, a):
        done = int(30 * s / n)
        print(f"\r  deform [{'#' * done}{'.' * (30 - done)}] step {s}/{n} alpha {a:.4f} "
              f"{time.perf_counter() - t0:6.1f} s", end="", file=sys.stderr, flush=True)

    # the kit's layers (paper Fig. 11): bend the bars where the kit will put them
    offset, chirality, why = rods.layers_or_planes(linkage, hw)
    if why:  # the kit cannot be built either; still bend, on the planes
        warn(f"no kit layers ({why}); bending the bars on their unit planes, which the "
             "kit cannot build as they are", source=str(base))
    interrupted = False
    try:
        with interrupts_raised():
            ch, res = deform(linkage, hw, steps=args.steps, segments=args.segments,
                             limits=limits, progress=progress, start=start, state=state,
                             time_budget=budget, bar_offset=offset)
    except KeyboardInterrupt:
        interrupted = True
        if "best" not in state:
            raise
        ch, res = state["chains"], state["best"]
        res.stop = "interrupted"
    print(file=sys.stderr)
    write_json(ck, {"format": "linkcad.deform/1", "X": res.X.tolist(), "step": res.step,
                    "steps": args.steps})
    out = bent_linkage(linkage, hw, ch, res, args.steps, offset, chirality, budget,
                       time.perf_counter() - t0, interrupted)
    files = {"linkage.json": json_text(out.to_dict())}
    if not straight.is_file():
        files[straight.name] = json_text(raw)
    retired = rundir.commit(run, "deform", files, retire=rundir.later_outputs(run, "deform"))
    if retired:
        print(f"moved what later stages wrote ({', '.join(retired)}) to {run / 'previous'}/",
              file=sys.stderr)
    print(f"wrote {src}: straight thick bars to alpha {res.straight_alpha:.4f} "
          f"(ratio {out.extra['straight_contraction_ratio']:.3f}); bent to alpha "
          f"{res.alpha:.4f} (ratio {out.extra['deformed_contraction_ratio']:.3f}); "
          f"stopped: {res.stop}" + ("; no polylines written, the kit keeps the straight bars"
                                    if res.kept_straight else ""))
    from linkcad.cli.common import update_report

    if not args.no_report:
        update_report(run)
    if interrupted:
        print(f"interrupted: best so far written; continue with 'linkcad deform {run} --resume'",
              file=sys.stderr)
        return 130
    if res.stop.startswith("time budget"):
        print(f"continue with 'linkcad deform {run} --resume'", file=sys.stderr)
    return 0
