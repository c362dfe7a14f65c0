"""Option types that refuse bad numbers up front, and a parser whose errors are one line.

Every refusal reads ``linkcad: error: OPTION: what is wrong (fix: ...)``, like
the errors of the stages, and exits with status 2.
"""

import argparse
import math
import re
import sys


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors naming the option."""

    def error(self, message):
        m = re.match(r"argument ([^:]+): (.*)", message)
        item, what = (m.group(1).split("/")[-1], m.group(2)) if m else (self.prog, message)
        print(f"linkcad: error: {item}: {what} (fix: see '{self.prog} --help')", file=sys.stderr)
        sys.exit(2)


def count(low=1, high=None):
    """An int option in [low, high]."""
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
        if v < low or (high is not None and v > high):
            span = f">= {low}" if high is None else f"in [{low}, {high}]"
            raise argparse.ArgumentTypeError(f"must be {span}, got {v}")
        return v
    parse.__name__ = "count"
    return parse


def number(low=0.0, high=None, low_open=True, high_open=False, unit=""):
    """A finite float option in (low, high] (by default; the ends as asked)."""
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        bad = not math.isfinite(v) or (v <= low if low_open else v < low) or \
            (high is not None and (v >= high if high_open else v > high))
        if bad:
            lo = f"{'>' if low_open else '>='} {low:g}"
            hi = "" if high is None else f" and {'<' if high_open else '<='} {high:g}"
            raise argparse.ArgumentTypeError(f"must be a finite number {lo}{hi}{unit}, "
                                             f"got {text!r}")
        return v
    parse.__name__ = "number"
    return parse


def duration(text, allow_zero=False):
    """'90', '90s', '5m', '1h' -> seconds (a finite, positive time)."""
    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([smh]?)\s*", str(text))
    if not m:
        raise argparse.ArgumentTypeError(f"not a duration: {text!r} (write it like 90s, 5m "
                                         "or 1h)")
    v = float(m.group(1)) * {"": 1, "s": 1, "m": 60, "h": 3600}[m.group(2)]
    if v <= 0 and not allow_zero:
        raise argparse.ArgumentTypeError(f"must be longer than 0 s, got {text!r}")
    return v


def duration_or_zero(text):
    """A duration that may be 0 (nothing)."""
    return duration(text, allow_zero=True)


def duration_zero_or_auto(text):
    """A duration, 0 (nothing) or ``auto`` (returned as the string)."""
    return "auto" if str(text).strip() == "auto" else duration(text, allow_zero=True)
