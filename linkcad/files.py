"""Stage files: read with clear errors, write atomically.

Formats: ``graph.json`` (:mod:`linkcad.graph.model`), ``linkage.json``
(:mod:`linkcad.linkage.model`), ``parts.json`` (:mod:`linkcad.kit.export`).
A write goes to a temporary file beside the target and is renamed over it,
so a failed run never leaves a half-written file; files and folders get the
mode the user's umask asks for. Which folders the tool may write into is
:mod:`linkcad.rundir`'s rule.
"""

import json
import os
import shutil
from contextlib import contextmanager
from pathlib import Path

from linkcad.errors import LinkcadError
from linkcad.rundir import chmod_default, held_signals


def read_json(path):
    """Parse a JSON file; a missing file or bad JSON names the file and line."""
    path = Path(path)
    if not path.is_file():
        raise LinkcadError("file not found", source=str(path),
                           fix="check the path (a run folder holds graph.json and "
                               "linkage.json once 'linkcad design' has written them)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise LinkcadError(f"not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})",
                           source=str(path), fix="correct the JSON there, or rewrite the file with "
                                                 "the linkcad stage that made it") from None
    except UnicodeDecodeError:
        raise LinkcadError("not a UTF-8 text file", source=str(path),
                           fix="save it as UTF-8 JSON") from None


def json_text(data):
    """The text :func:`write_json` writes (floats at full precision, no NaN)."""
    return json.dumps(data, indent=1, allow_nan=False) + "\n"


def write_json(path, data):
    """Write JSON atomically (:func:`write_text` of :func:`json_text`). Floats keep full
    precision."""
    write_text(path, json_text(data))


def write_text(path, text):
    """Write a text file atomically (temporary file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = hidden_sibling(path)
    try:  # (made inside: an interrupt just after it is made removes it too)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        chmod_default(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def hidden_sibling(path):
    """A new name beside ``path`` for a file or folder being written (``.NAME.xxxxxxxx``):
    named before it is made, so that whatever interrupts its making can remove it."""
    import secrets

    return path.with_name(f".{path.name}.{secrets.token_hex(6)}")


def replaceable(target, owned_if=None, item=None):
    """``target`` as a Path, if it is absent, empty or holds ``owned_if`` (the tool's).

    Raises
    ------
    LinkcadError
        For a file, or a folder of the user's (checked before any work is done).
    """
    target = Path(target)
    if target.exists() and (not target.is_dir() or any(target.iterdir()) and
                            (owned_if is None or not (target / owned_if).is_file())):
        raise LinkcadError("holds files linkcad did not write", source=str(target), item=item,
                           fix="give a new or empty folder")
    return target


@contextmanager
def atomic_dir(target, owned_if=None):
    """Build a directory under a temporary name; rename it to ``target`` on success.

    An existing ``target`` is replaced only when the body finishes; on any
    error (or Ctrl-C) the temporary directory is removed and ``target`` is
    left as it was. ``target`` must be absent, empty, or hold the file
    ``owned_if`` names (the tool's own folder, e.g. a kit's parts.json):
    a folder of the user's is never replaced.
    """
    target = replaceable(target, owned_if)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = hidden_sibling(target)
    try:  # (made inside: an interrupt just after it is made removes it too)
        tmp.mkdir(0o700)
        chmod_default(tmp, directory=True)
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    with held_signals():
        old = None
        if target.exists():
            old = target.with_name(f".{target.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(target, old)
        os.replace(tmp, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
