"""The command line: one module per command over :mod:`linkcad.cli.common`.

:mod:`~linkcad.cli.main` builds the parser and turns errors into one line each.
"""
