"""``linkcad bench WHAT``: benchmarks that print figures and ratios (JSON in out/bench)."""

from pathlib import Path

from linkcad.cli.options import count, duration, number


def cmd_bench(args):
    from linkcad.bench import run as bench
    from linkcad.cli.common import parse_duration

    return bench.run(args.what, out=Path(args.output), repeat=args.repeat,
                     peer=not args.no_peer, time_budget=parse_duration(args.time_budget),
                     shapes=args.shapes, repositioned=args.repositioned, workers=args.workers,
                     seed=args.seed,
                     optimize=parse_duration(args.optimize) if args.optimize else None,
                     objective=args.objective, meshes=args.meshes, size=args.size,
                     hardware=args.hardware)


def add_parsers(sub):
    p = sub.add_parser("bench", help="benchmarks that print figures and ratios")
    p.add_argument("what", choices=["ccd", "optimize", "kit", "deform", "edit"])
    p.add_argument("-o", "--output", default="out/bench", help="folder for the JSON results")
    p.add_argument("--repeat", type=count(1), default=20, help="timed repetitions (median)")
    p.add_argument("--time-budget", default="5m", type=duration, help="optimize: budget per shape")
    p.add_argument("--shapes", nargs="*", help="optimize: only these suite shapes")
    p.add_argument("--workers", type=count(1), default=1,
                   help="optimize: one chain per local worker process (default 1)")
    p.add_argument("--seed", type=count(0), default=0,
                   help="optimize: the annealing chains' seed (default 0)")
    p.add_argument("--repositioned", metavar="DIR", default=None,
                   help="deform: bend the linkages 'bench optimize' saved in DIR "
                        "(e.g. out/bench/optimize) instead of fresh designs")
    p.add_argument("--objective", choices=["volume", "ratio", "angle"], default="ratio",
                   help="optimize: the annealing objective (default ratio, what the table "
                        "reports; volume is the paper's)")
    p.add_argument("--optimize", metavar="DURATION", default=None, type=duration,
                   help="deform: design with M3 at the bench sizes, reposition with that "
                        "hardware for DURATION (e.g. 2m, --workers chains), then bend")
    p.add_argument("--meshes", action="store_true",
                   help="kit: one row per built-in and shared mesh (build at --size): kit or "
                        "why not, predicted and solids ratio, counts, time")
    p.add_argument("--size", type=number(unit=" mm"), default=400.0,
                   help="kit --meshes, optimize --hardware: the model size (default 400)")
    p.add_argument("--hardware", default=None,
                   help="optimize: anneal with this preset's thick parts at --size, one chain, "
                        "with the ideal-joint rate on the same linkage as the baseline")
    p.add_argument("--no-peer", action="store_true",
                   help="skip the ipctk peer (needs pip install 'linkcad[bench]')")
    p.set_defaults(func=cmd_bench)
