"""``linkcad kit RUN`` and ``linkcad build SHAPE_OR_MESH``: write a fabrication kit."""

import sys
import time
from pathlib import Path

from linkcad.cli.common import add_design_options, run_hardware
from linkcad.cli.options import count, duration_zero_or_auto
from linkcad.errors import LinkcadError


def add_parsers(sub):
    p = sub.add_parser("kit", help="run directory -> fabrication kit (STEP/STL, assembly, BOM, "
                       "labels, clearance proof) in RUN/kit")
    p.add_argument("run", help="run directory (or its linkage.json)")
    _kit_options(p)
    p.set_defaults(func=cmd_kit)
    for name, what in (("build", "the whole pipeline: design (and optionally optimise), then "
                                 "the kit"),
                       ("demo", "the whole pipeline on a built-in shape (default cube): design, "
                                "kit and report, as 'build'")):
        _build_parser(sub.add_parser(name, help=what))


def _build_parser(p):
    from linkcad.optimize.objective import RESCUE_ABOVE, WELL_REACH

    add_design_options(p)
    p.add_argument("--optimize", default="auto", type=duration_zero_or_auto, metavar="DURATION",
                   help="optimisation budget before the kit, e.g. 2m; 0: none; auto (the "
                        "default): none, unless the design's kit is predicted to fold less "
                        f"than {round(100 * (1 - RESCUE_ABOVE))}%%, then a fixed number of "
                        "samples (1-2 minutes on two cores; repeats with --seed)")
    p.add_argument("--seed", type=count(0), default=0)
    p.add_argument("--deform", action="store_true",
                   help="bend the bars (paper 5.3) before the kit: the kit's bars follow "
                        "the bend and are checked like the others")
    p.add_argument("--fit-size", action="store_true",
                   help="grow --size from the one given to the smallest at which the kit's "
                        f"parts fold below 0.9 of their volume, or, up to {WELL_REACH:g}x that, "
                        f"below {RESCUE_ABOVE:g} (then no optimisation is needed); the default "
                        "without --size")
    _kit_options(p, hardware=False)
    p.set_defaults(func=cmd_build, size=None)


def _kit_options(p, hardware=True):
    if hardware:
        p.add_argument("--hardware", default=None,
                       help="hardware preset name or .toml (default: the one the run used)")
    p.add_argument("--samples", type=count(2), default=32,
                   help="alphas of the exact clearance check across the range (default 32)")
    p.add_argument("--workers", type=count(1), default=None,
                   help="processes for the clearance check (default: the cores)")
    p.add_argument("--kit-dir", default=None, help="output folder (default RUN/kit)")


def _progress():
    last = {"t": 0.0}

    def say(stage, done, total):
        now = time.perf_counter()
        if done == total or now - last["t"] > 1.0:
            last["t"] = now
            # (a log gets lines: a line ended by \r would run into the next message)
            end = "\n" if done == total or not sys.stderr.isatty() else "\r"
            print(f"  {stage}: {done}/{total}", end=end, file=sys.stderr, flush=True)
    return say


def write_kit(run, linkage, hw, args):
    """Build, verify and write the kit of a run directory; returns (kit dir, kit)."""
    from linkcad import rundir
    from linkcad.files import replaceable
    from linkcad.kit import export
    from linkcad.kit.build import build_kit

    if args.samples < 2:
        raise LinkcadError("need at least 2 alphas", item="--samples",
                           fix="give --samples 2 or more (the default, 32, samples the "
                               "range finely)")
    t0 = time.perf_counter()
    out = replaceable(Path(args.kit_dir) if args.kit_dir else run / "kit", "parts.json",
                      item="--kit-dir")
    from linkcad.machine import cores

    workers = args.workers or cores()
    kit = build_kit(linkage, hw, samples=args.samples, workers=workers, progress=_progress())
    export.write_kit(kit, linkage, hw, out, run / "linkage.json" if run is not None else None,
                     started=t0, workers=workers)
    if run is not None and out.resolve() == (run / "kit").resolve():
        rundir.commit(run, "kit", {})  # the run's marker records the kit
    return out, kit


def predicted(linkage, hw):
    """The ratio the kit's parts were scored to fold to (``kit_contraction_ratio``), when
    ``linkage.json`` was scored with this hardware; else None."""
    from linkcad.presets import recorded_hardware

    r = linkage.extra.get("kit_contraction_ratio")
    try:
        same = recorded_hardware(linkage.extra) == hw
    except LinkcadError:
        return None
    return float(r) if r is not None and same else None


def _summary(out, kit, ratio=None):
    """The kit's summary lines; ``ratio``: the one predicted for it (:func:`predicted`)."""
    m = kit.model
    printed = sum(p.quantity for p in m.parts.values() if p.printed)
    hw_n = sum(p.quantity for p in m.parts.values() if not p.printed)
    r = kit.report
    lines = [f"wrote {out}: {len(m.parts)} unique parts, {printed} printed, {hw_n} hardware",
             f"  clearance: {len(r.alphas)} alphas, {r.pairs_checked} pairs intersected "
             f"({r.pairs_congruent} congruent, {r.pairs_swept} proven swept), {r.seconds:.1f} s, "
             f"{'ok' if r.ok else 'FAILED'}"]
    if kit.claim is not None:
        lines.append(f"  claimed alpha range [{kit.claim[0]:.4f}, {kit.claim[1]:.4f}] (the part "
                     "of the mechanical range the solids are proven to clear)")
        said = "" if ratio is None else f"; predicted {ratio:.3f}"
        lines.append(f"  contraction ratio {kit.ratio_solids:.3f} by the solids' bounding box "
                     f"({kit.ratio_model:.3f} by the joint centres at the same alpha{said})")
    if kit.true_range is not None:
        lines.append(f"  solids clean down to alpha = {kit.true_range[0]:.4f}")
    for msg in kit.notes:
        lines.append(f"  note: {msg}")
    for msg in kit.messages:
        lines.append(f"  FLAGGED: {msg}")
    return "\n".join(lines)


def cmd_kit(args):
    from linkcad.linkage.model import read_linkage
    from linkcad.runs import resolve

    run = resolve(args.run)
    linkage = read_linkage(run / "linkage.json")
    hw = run_hardware(run, args.hardware)
    out, kit = write_kit(run, linkage, hw, args)
    print(_summary(out, kit, predicted(linkage, hw)))
    from linkcad.cli.common import update_report

    update_report(run)
    return 3 if kit.flagged else 0


#: a mesh's fitted size at or past this many times the base: its limbs are likely too thin
#: for the joints there, and a smaller size would thicken them (said, not done)
THICKEN_HINT = 2.0


def thickens_smaller(args, base):
    """Whether ``build`` says that a smaller ``--size`` would design on a thickened
    surface: a mesh (not a built-in, no graph or node count given, --thicken auto) whose
    fitted ``args.size`` is :data:`THICKEN_HINT` x ``base`` or more (a dog on thin legs at
    no size: 991 mm as it is, 0.565 by the solids at 400 mm thickened 7 mm)."""
    from linkcad.graph.shapes import SHAPES

    return str(args.shape_or_mesh) not in SHAPES and args.graph is None and \
        getattr(args, "nodes", None) is None and getattr(args, "thicken", "auto") == "auto" \
        and args.size >= THICKEN_HINT * base


def fitted_size(args, hw, base):
    """``(size, folding)``, mm: the smallest --size (from ``base``) at which the kit's parts
    fold below 0.9 of their volume, or a little larger the smallest at which they fold well
    enough to need no optimisation (:func:`linkcad.api.fitted_size`)."""
    from linkcad import api
    from linkcad.optimize.objective import RESCUE_ABOVE

    return api.fitted_size(args.shape_or_mesh, hw, graph=args.graph, base=base,
                           nodes=getattr(args, "nodes", None), max_valence=args.max_valence,
                           well=RESCUE_ABOVE)


def _stage(module, argv):
    """Run a later stage's command through its own parser (its defaults are not copied)."""
    import argparse

    parser = argparse.ArgumentParser(prog="linkcad")
    module.add_parsers(parser.add_subparsers())
    ns = parser.parse_args(argv)
    return ns.func(ns)


def rescue_samples(linkage):
    """``--optimize auto`` (:func:`linkcad.optimize.objective.rescue_samples`), said on
    stderr when it optimises."""
    from linkcad.optimize.objective import RESCUE_CHAINS, folded
    from linkcad.optimize.objective import rescue_samples as samples

    n = samples(linkage)
    if n > 0:
        r = folded(linkage)
        what = "is not predicted to fold" if r is None else \
            f"is predicted to fold to {r:.3f} of its volume"
        print(f"the design {what}: optimising it first ({RESCUE_CHAINS} chains of {n} "
              "annealing samples, 1-2 minutes on two cores; --optimize 0 builds it as designed)",
              file=sys.stderr)
    return n


def cmd_build(args):
    from linkcad.cli.common import run_design
    from linkcad.optimize.graphs import SCREEN_MIN_BUDGET, SCREEN_SHARE
    from linkcad.linkage.model import read_linkage
    from linkcad.presets import load_hardware

    if args.hardware == "none":
        raise LinkcadError("a kit needs real hardware", item="--hardware", fix="use m3 or a .toml")
    if args.size is None or args.fit_size:
        base = 200.0 if args.size is None else args.size
        from linkcad.optimize.objective import RESCUE_ABOVE, WELL_REACH

        args.size, folds = fitted_size(args, load_hardware(args.hardware), base)
        if args.size > folds:
            print(f"size: {args.size:.0f} mm, the smallest at which the kit's parts fold below "
                  f"{RESCUE_ABOVE:g} of their volume (from {folds:.0f} mm they fold below 0.9; "
                  f"a kit that folds well is worth up to {WELL_REACH:g}x the size; --size "
                  "chooses one)", file=sys.stderr)
        else:
            print(f"size: {args.size:.0f} mm, the smallest from {base:.0f} mm at which the "
                  "kit's parts fold below 0.9 of their volume (--size chooses one)",
                  file=sys.stderr)
        if thickens_smaller(args, base):
            print(f"size: a smaller --size ({THICKEN_HINT * base:.0f}, say) designs on the "
                  "surface offset outwards where its limbs are too thin for the joints, when "
                  "an offset lets them fold there (--thicken); this size keeps the surface "
                  "as it is", file=sys.stderr)
    if isinstance(args.optimize, float) and args.optimize >= SCREEN_MIN_BUDGET \
            and args.graph is None and args.nodes is None:
        args.screen_budget = args.optimize  # a coarser graph may anneal further: screened
    out, linkage = run_design(args)
    r = linkage.extra.get("kit_contraction_ratio")
    print(f"design: {out}/linkage.json" + ("" if r is None else
          f" (its kit's parts predicted to fold to {r:.3f} of their volume)"))
    spent = getattr(args, "screen_spent", 0.0)
    if spent:  # the rest of the budget, for the graph chosen
        args.optimize = max(args.optimize - spent, (1 - SCREEN_SHARE) * args.optimize / 2)
    quiet = ["--no-report"] if args.no_report else []
    samples = 0
    if args.optimize == "auto":
        samples, args.optimize = rescue_samples(linkage), 0.0
    if samples or args.optimize > 0:
        from linkcad.cli import optimize as cli_optimize
        from linkcad.optimize.objective import RESCUE_CHAINS

        how = ["--samples", str(samples), "--chains", str(RESCUE_CHAINS)] if samples else \
            ["--time-budget", str(args.optimize)]
        code = _stage(cli_optimize, ["optimize", str(out)] + how +
                      ["--seed", str(args.seed), "--min-dihedral", "30"] + quiet)
        if code:
            return code
    if args.deform:
        from linkcad.cli import deform as cli_deform

        code = _stage(cli_deform, ["deform", str(out)] + quiet)
        if code:
            return code
    linkage = read_linkage(out / "linkage.json")
    hw = load_hardware(args.hardware)
    kdir, kit = write_kit(out, linkage, hw, args)
    print(_summary(kdir, kit, predicted(linkage, hw)))
    if not args.no_report:
        from linkcad.cli.common import update_report

        update_report(out)
    return 3 if kit.flagged else 0
