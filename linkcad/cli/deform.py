"""``linkcad deform RUN``: bend the bars (paper 5.3) and write the polylines."""

import sys
import time

import numpy as np

from .errors import LinkcadError, warn

CHECKPOINT = "deform.checkpoint.json"


def add_parser(sub):
    p = sub.add_parser("deform", help="bend bars to contract further with thick bars and "
                       "joints (paper 5.3); writes polylines into linkage.json")
    p.add_argument("run", help="run directory (or its linkage.json)")
    p.add_argument("--steps", type=int, default=90, help="contraction steps over theta in [0, pi]")
    p.add_argument("--segments", type=int, default=None,
                   help="segments per arm (default: particle spacing <= its radius)")
    p.add_argument("--max-deviation", type=float, default=3.0,
                   help="largest bend away from the straight arm, mm (default 3)")
    p.add_argument("--max-curvature", type=float, default=1 / 30,
                   help="largest curvature, 1/mm (default 1/30: bend radius >= 30 mm)")
    p.add_argument("--hardware", default=None, help="preset (default: the run's)")
    p.add_argument("--time-budget", default=None,
                   help="stop after this long, e.g. 5m; the best so far is written and "
                        "--resume continues (default: no limit)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    p.set_defaults(func=cmd_deform)


def cmd_deform(args):
    from . import rods
    from .files import read_json, read_linkage, write_json
    from .presets import load_hardware
    from .runs import resolve

    run = resolve(args.run)
    src = run / "linkage.json"
    straight = run / "linkage.straight.json"
    base = straight if straight.is_file() else src  # always bend the straight design
    linkage = read_linkage(base)
    linkage.polylines = {}
    raw = read_json(base)
    hw = load_hardware(args.hardware or raw.get("hardware") or "m3")
    if args.steps < 2:
        raise LinkcadError("need at least 2 steps", item="--steps")
    start = None
    ck = run / CHECKPOINT
    if args.resume:
        if not ck.is_file():
            raise LinkcadError("no checkpoint to resume", source=str(ck),
                               fix="run 'linkcad deform' without --resume first")
        data = read_json(ck)
        start = {"X": np.array(data["X"], float), "step": int(data["step"])}
    limits = rods.Limits(args.max_deviation, args.max_curvature)
    from .cli_optimize import parse_duration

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
        ch, res = rods.deform(linkage, hw, steps=args.steps, segments=args.segments,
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
    if not straight.is_file():
        write_json(straight, raw)
    out = linkage
    out.polylines = rods.polylines(ch, res.X)
    r_straight, r_bent = rods.contraction_ratios(ch, linkage, res)
    dev = rods.deviation(ch, res.X)  # per chain; a bar's two arms are chains 2b, 2b + 1
    out.extra.update({
        "profile": {"width": hw.bar_width, "thickness": hw.bar_thickness},
        "joint_radius": hw.joint_radius,
        "thick_collision_alpha": res.straight_alpha,
        "straight_contraction_ratio": r_straight,
        "deformed_alpha": res.alpha,
        "deformed_contraction_ratio": r_bent,
        "deform": {"steps": args.steps, "segments": ch.X0.shape[1] - 1, "stop": res.stop,
                   "layers": offset is not None,
                   "chirality": None if chirality is None else [int(c) for c in chirality],
                   "time_budget_s": budget,
                   "max_deviation_mm": float(dev.max()),
                   "per_bar_max_deviation_mm": dev.reshape(-1, 2).max(axis=1).round(4).tolist(),
                   "elapsed_s": round(time.perf_counter() - t0, 2),
                   "interrupted": interrupted},
    })
    write_json(src, out.to_dict())
    print(f"wrote {src}: straight thick bars to alpha {res.straight_alpha:.4f} "
          f"(ratio {out.extra['straight_contraction_ratio']:.3f}); bent to alpha "
          f"{res.alpha:.4f} (ratio {out.extra['deformed_contraction_ratio']:.3f}); "
          f"stopped: {res.stop}")
    from .cli import update_report

    update_report(run)
    if interrupted:
        print(f"interrupted: best so far written; continue with 'linkcad deform {run} --resume'",
              file=sys.stderr)
        return 130
    if res.stop.startswith("time budget"):
        print(f"continue with 'linkcad deform {run} --resume'", file=sys.stderr)
    return 0
