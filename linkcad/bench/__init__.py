"""Benchmarks (``linkcad bench WHAT``): figures and ratios on this machine, not timed tests.

:mod:`~linkcad.bench.suite` holds the shared suites; one module per benchmark;
:mod:`~linkcad.bench.run` prints and writes the table.
"""
