"""Errors and warnings that reach the user.

Every :class:`LinkcadError` names the file, the item and the fix; the CLI
prints it without a traceback.
"""

import warnings
from contextlib import contextmanager


class LinkcadError(Exception):
    """A user-facing error: bad input, an impossible request, a missing extra."""

    def __init__(self, message, source=None, item=None, fix=None):
        self.source, self.item, self.fix, self.message = source, item, fix, message
        parts = []
        if source:
            parts.append(f"{source}:")
        if item:
            parts.append(f"{item}:")
        parts.append(message)
        text = " ".join(parts)
        if fix:
            text += f" (fix: {fix})"
        super().__init__(text)


class LinkcadWarning(UserWarning):
    """Something was repaired or assumed; the run goes on."""


def warn(message, source=None):
    """Emit a :class:`LinkcadWarning`, prefixed with its source."""
    text = f"{source}: {message}" if source else message
    warnings.warn(text, LinkcadWarning, stacklevel=2)


def is_interrupt(exc):
    """Is ``exc`` a Ctrl-C or SIGTERM?

    A signal that lands while a compiled kernel boxes its result reaches
    Python as a SystemError whose cause is the KeyboardInterrupt.
    """
    while exc is not None:
        if isinstance(exc, KeyboardInterrupt):
            return True
        if not isinstance(exc, SystemError):
            return False
        exc = exc.__cause__ or exc.__context__
    return False


@contextmanager
def interrupts_raised():
    """Re-raise a signal wrapped in a SystemError (see :func:`is_interrupt`) as the
    KeyboardInterrupt it is, so every Ctrl-C handler sees it."""
    try:
        yield
    except SystemError as exc:
        if is_interrupt(exc):
            raise KeyboardInterrupt from exc
        raise
