"""Stage files: read with clear errors, write atomically.

Formats: ``graph.json`` (:mod:`linkcad.graph`), ``linkage.json``
(:mod:`linkcad.linkage`). A write goes to a temporary file beside the target
and is renamed over it, so a failed run never leaves a half-written file.
"""

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from linkcad.errors import LinkcadError


def read_json(path):
    """Parse a JSON file; a missing file or bad JSON names the file and line."""
    path = Path(path)
    if not path.is_file():
        raise LinkcadError("file not found", source=str(path))
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise LinkcadError(f"not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})",
                           source=str(path)) from None
    except UnicodeDecodeError:
        raise LinkcadError("not a UTF-8 text file", source=str(path)) from None


def write_json(path, data):
    """Write JSON atomically (temporary file + rename). Floats keep full precision."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh, indent=1, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextmanager
def atomic_dir(target):
    """Build a directory under a temporary name; rename it to ``target`` on success.

    An existing ``target`` is replaced only when the body finishes; on any
    error (or Ctrl-C) the temporary directory is removed and ``target`` is
    left as it was.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(target, old)
    os.replace(tmp, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
