"""``linkcad``: the parser of every command and the one place errors become messages."""

import os
import signal
import sys
import warnings
from contextlib import contextmanager

from linkcad.cli import bench, deform, design, edit, kit, optimize
from linkcad.cli.options import Parser
from linkcad.errors import LinkcadError, LinkcadWarning, interrupts_raised
from linkcad.machine import cores


def build_parser():
    parser = Parser(
        prog="linkcad", description="Deployable 3D scissor linkages from any shape.")
    from linkcad import __version__

    parser.add_argument("--version", action="version", version=f"linkcad {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for stage in (design, optimize, kit, deform, edit):
        stage.add_parsers(sub)
    design.add_report_parser(sub)
    bench.add_parsers(sub)
    return parser


def warning_printer():
    """``warnings.showwarning`` for the CLI: one line each, and a warning about a file
    said once per run, however a later stage spells the file's path (``build`` reloads
    the mesh through the run's relative path)."""
    seen = set()

    def show(message, category, filename, lineno, file=None, line=None):
        text = str(message)
        src, sep, rest = text.partition(": ")
        key = (os.path.realpath(src) if sep and os.path.exists(src) else src, rest, category)
        if key in seen:
            return
        seen.add(key)
        if issubclass(category, LinkcadWarning):
            print(f"linkcad: warning: {text}", file=sys.stderr)
        else:
            print(f"linkcad: warning: {category.__name__}: {text}", file=sys.stderr)

    return show


def main(argv=None):
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["demo"] and len(argv) == 1:
        argv = ["demo", "cube", "-o", "out/demo"]
    args = parser.parse_args(argv)

    with warnings.catch_warnings(), terminate_as_interrupt():
        warnings.showwarning = warning_printer()
        try:
            with interrupts_raised():
                cores()  # (a bad $LINKCAD_WORKERS is named before any work)
                return args.func(args)
        except LinkcadError as exc:
            print(f"linkcad: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("linkcad: interrupted; nothing was written", file=sys.stderr)
            return 130
        except Exception as exc:  # a bug: one line, the traceback on request
            if os.environ.get("LINKCAD_DEBUG"):
                raise
            print(f"linkcad: error: internal error: {type(exc).__name__}: {exc} (fix: report "
                  "this with the command and its input; LINKCAD_DEBUG=1 shows the traceback)",
                  file=sys.stderr)
            return 70


@contextmanager
def terminate_as_interrupt():
    """SIGTERM ends a command as Ctrl-C does: the same clean-up, the same best result."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt

    try:
        old = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


if __name__ == "__main__":
    sys.exit(main())
