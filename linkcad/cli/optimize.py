"""``linkcad optimize``: compose the annealer with run files, checkpoints and progress."""

import sys
import time
from dataclasses import asdict

from linkcad.cli.common import parse_duration
from linkcad.cli.options import count, duration, number
from linkcad.errors import LinkcadError, interrupts_raised
from linkcad.optimize.objective import folded


def add_parsers(sub):
    p = sub.add_parser("optimize", help="reposition nodes and track lengths by simulated "
                       "annealing (paper 5.2)")
    p.add_argument("run", help="run directory (or its linkage.json) from 'linkcad design'")
    p.add_argument("--time-budget", default=None, type=duration,
                   help="wall-clock budget, e.g. 5m (default 5m unless --samples is given)")
    p.add_argument("--samples", type=count(1), default=None,
                   help="length samples per chain: fixes the schedule, so runs repeat bit "
                        "for bit given --seed")
    p.add_argument("--seed", type=count(0), default=0)
    p.add_argument("--chains", type=count(1), default=None, help="independent chains, the "
                   "best kept (default: for a time budget as many as it fits, a multiple "
                   "of the workers, each of at least 6,000 samples per node; 1 with "
                   "--samples, so that such a run repeats on any machine)")
    p.add_argument("--workers", type=count(1), default=None,
                   help="local worker processes (default: one per chain, up to the cores)")
    p.add_argument("--dask", metavar="SCHEDULER_ADDRESS", default=None,
                   help="run the chains on a Dask cluster (pip install 'linkcad[dask]')")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    p.add_argument("--objective", choices=["volume", "ratio", "angle"], default="ratio",
                   help="annealing objective: ratio (default: the contraction ratio), volume "
                        "(the paper's: may shrink the expanded shape), angle")
    p.add_argument("--min-dihedral", default=15.0,
                   type=number(0.0, 90.0, low_open=False, high_open=True, unit=" deg"),
                   help="smallest angle around a node's track between two of its units "
                        "(paper 5.2's dihedral), deg (default 15; kits need room for their "
                        "hubs: 30-45)")
    p.add_argument("--ignore-joints", action="store_true",
                   help="with hardware, score the zero-thickness bars only (the paper's "
                        "optimiser); by default thick parts on their layers (joints, joints "
                        "on bars, bars) that meet end the motion too, since bending cannot "
                        "undo them")
    p.add_argument("--no-report", action="store_true", help="do not write report.html")
    p.add_argument("--segment", type=count(1), default=200,
                   help="samples per chain between checkpoints")
    p.set_defaults(func=cmd_optimize)


def chain_count(args):
    """(workers, chains) of an optimisation. Chains: ``--chains``; else for a time budget
    alone None: the budget decides (:func:`linkcad.optimize.runner.budget_chains`, a
    multiple of the workers; the machine decides how far a budget goes anyway); else
    ``--workers``, else one per core with a time budget and one for a sample budget
    alone, so that it repeats bit for bit on any machine. Workers: ``--workers``, else
    one per chain up to the cores (chains are independent: the workers change the time,
    not the result)."""
    from linkcad.machine import cores

    if args.chains is None and args.samples is None:
        return args.workers or cores(), None
    fixed = args.samples is not None and args.time_budget is None
    chains = args.chains or args.workers or (1 if fixed else cores())
    return args.workers or min(chains, cores()), chains


def _executor(args):
    if args.dask:
        try:
            from distributed import Client
        except ImportError:
            raise LinkcadError("--dask needs the distributed package", item="--dask",
                               fix="pip install 'linkcad[dask]'") from None
        client = Client(args.dask)
        return client.get_executor(), client.close
    if args.workers > 1:
        from linkcad.optimize.runner import worker_pool

        ex = worker_pool(args.workers)
        return ex, lambda: ex.shutdown(cancel_futures=True)
    return None, lambda: None


class Progress:
    """One status line on stderr: samples, best ratio, acceptance, evaluations/s."""

    def __init__(self, total, original):
        self.total, self.original, self.t0 = total, original, time.monotonic()
        self.tty = sys.stderr.isatty()

    def __call__(self, state):
        from linkcad.optimize import runner as chains

        tot = chains.totals(state)
        best = chains.best_chain(state)["best"]
        done = sum(c["samples"] for c in state["chains"])
        self.total = state["schedule"]["samples"] * len(state["chains"])  # a re-fit moves it
        frac = done / max(self.total, 1)
        el = max(state["elapsed_s"], 1e-9)
        bar = "#" * int(24 * frac)
        line = (f"optimize [{bar:<24}] {100 * frac:5.1f}% best ratio {best['ratio']:.4f} "
                f"(start {self.original:.4f}) accepted {tot['accepted'] / max(tot['evaluations'], 1):.0%}"
                f" {tot['evaluations'] / el:.0f} eval/s")
        print(("\r" if self.tty else "") + line, end="" if self.tty else "\n", file=sys.stderr,
              flush=True)


def cmd_optimize(args):
    from linkcad import rundir
    from linkcad.files import json_text
    from linkcad.optimize import runner as chains
    from linkcad.optimize.anneal import Schedule
    from linkcad.optimize.problem import Limits, Problem
    from linkcad.optimize.result import repositioned
    from linkcad.runs import (
        history_csv,
        load_design,
        plot_history,
        read_checkpoint,
        resolve,
        write_checkpoint,
    )

    run = resolve(args.run)
    mesh, graph, linkage, hw, graph_raw = load_design(run)
    args.workers, n_chains = chain_count(args)
    if args.resume:
        state = read_checkpoint(run)
        limits = Limits(**{k: (tuple(v) if isinstance(v, list) else v)
                           for k, v in state["limits"].items()})
        problem = Problem(mesh, graph, linkage, hw, limits)
    else:
        if not 0 <= args.min_dihedral < 90:
            raise LinkcadError("must be in [0, 90) degrees", item="--min-dihedral",
                               fix="give an angle such as 15 (the default)")
        problem = Problem(mesh, graph, linkage, hw, Limits(min_dihedral_deg=args.min_dihedral,
                                                          joint_contacts=not args.ignore_joints))
        schedule = Schedule(objective=args.objective)
        budget = None if args.time_budget is None and args.samples else \
            parse_duration(args.time_budget or "5m")
        n_chains, schedule.samples, args.workers = chains.plan(
            problem, schedule, args.samples, budget, n_chains, args.workers)
        if not args.samples:
            print(f"linkcad: {n_chains} chain(s) of {schedule.samples} samples fit the "
                  f"{budget:.0f} s budget on {args.workers} worker(s); the best is kept",
                  file=sys.stderr)
        state = chains.new_run(problem, schedule, args.seed, n_chains,
                               calibrated=not args.samples)
        start = (linkage.extra.get("graph_screen") or {}).get("start")
        if start:  # build's graph screen annealed this design already: its best counts
            from linkcad.optimize.anneal import best_to_beat

            if all([best_to_beat(problem, c, schedule, start["P"], start["L"], start["n"])
                    for c in state["chains"]]):
                print(f"linkcad: the chains start from the design; the graph screen's best "
                      f"({state['chains'][0]['best']['ratio']:.4f}) is the one to beat",
                      file=sys.stderr)
        state["limits"] = asdict(problem.limits)
        state["time_budget_s"] = budget
    budget = state.get("time_budget_s")
    original = state["chains"][0]["original"]["ratio"]
    progress = Progress(state["schedule"]["samples"] * len(state["chains"]), original)

    def on_segment(st):  # a segment takes seconds, so this checkpoints well within 30 s
        progress(st)
        write_checkpoint(run, st)

    executor, close = _executor(args)
    interrupted = False
    try:
        with interrupts_raised():
            chains.run(problem, state, executor, segment=args.segment, time_budget=budget,
                       on_segment=on_segment)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        close()
    print(file=sys.stderr)
    write_checkpoint(run, state)
    link, design_link, gdict = repositioned(problem, state, linkage, graph, graph_raw,
                                            interrupted)
    tot = chains.totals(state)
    rows = chains.history_rows(state)
    files = {"graph.json": json_text(gdict), "linkage.json": json_text(link.to_dict()),
             "history.csv": history_csv(rows)}
    if rows:
        files["history.png"] = lambda path: plot_history(path, rows, state["schedule"]["objective"])
    retired = rundir.commit(run, "optimize", files, retire=rundir.later_outputs(run, "optimize"))
    if retired:
        print(f"moved what later stages wrote ({', '.join(retired)}) to {run / 'previous'}/",
              file=sys.stderr)
    r0, r1 = folded(design_link), folded(link)
    what = "the kit's parts' ratio" if "kit_contraction_ratio" in link.extra else \
        "contraction ratio"
    rec = link.extra["optimize"]
    if rec["kept_start"]:
        print(f"kept the start: the best found ({rec['best_found']:.4f}) is not below the "
              f"start's {r0:.4f} by {what}", file=sys.stderr)
    print(f"{'interrupted: ' if interrupted else ''}{what} {r0:.4f} -> {r1:.4f} "
          f"({r1 / r0:.3f} of the original) after {tot['evaluations']} evaluations in "
          f"{state['elapsed_s']:.1f} s; wrote {run}/graph.json, linkage.json, history.csv"
          + (", history.png" if rows else ""))
    if not interrupted and not args.no_report:
        from linkcad.cli.common import update_report

        update_report(run)
    if interrupted or not chains.finished(state):
        print(f"resume with: linkcad optimize {run} --resume", file=sys.stderr)
    return 130 if interrupted else 0
