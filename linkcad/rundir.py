"""Run folders: the tool writes only its own files, and a stage's files land together.

A run folder carries a marker, ``run.json`` (format ``linkcad.run/1``: what
made it and which stages wrote to it). The tool writes into a folder only
when it is new, empty, or marked (or holds a run of a linkcad without the
marker: a ``linkage.json`` of format ``linkcad.linkage/1``); any other
non-empty folder is refused before any work, unless the user forces it, and
even then only the tool's own file names are written, never a user's file
removed.

A stage commits its files in one step (:func:`commit`): each is written
under a temporary name beside its target, then all are renamed into place
with Ctrl-C and SIGTERM held off, so an interrupted or failed stage leaves the
folder as it was. Rerunning an earlier stage moves what the later stages
wrote into ``RUN/previous/`` (replacing an older one) and says so.
"""

import json
import os
import shutil
import signal
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from linkcad.errors import LinkcadError

MARKER = "run.json"
RUN_FORMAT = "linkcad.run/1"
PREVIOUS = "previous"

#: What each stage writes in a run folder (files and folders), in pipeline order.
STAGE_OUTPUTS = {
    "design": ("graph.json", "linkage.json", "thickened.npz"),
    "optimize": ("design", "history.csv", "history.png", "anneal.checkpoint.json"),
    "deform": ("linkage.straight.json", "deform.checkpoint.json"),
    "kit": ("kit",),
    "report": ("report.html", "report"),
    "edit": ("edit-run",),
}
STAGES = ("design", "optimize", "deform", "kit")


def umask():
    """The process's umask (read without changing it for good)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def chmod_default(path, directory=False):
    """Give a file made by ``tempfile`` (0600, 0700) the mode the user's umask asks for."""
    os.chmod(path, (0o777 if directory else 0o666) & ~umask())


def owned(folder):
    """Whether ``folder`` is one the tool may write into (absent, empty, or a run)."""
    folder = Path(folder)
    if not folder.exists():
        return True
    if not folder.is_dir():
        return False
    if not any(folder.iterdir()):
        return True
    return read_marker(folder) is not None or _legacy_run(folder)


def _legacy_run(folder):
    return tool_file(Path(folder) / "linkage.json", "linkcad.linkage/1")


def tool_file(path, fmt):
    """Whether ``path`` is a JSON file of format ``fmt`` (one the tool wrote)."""
    try:
        return json.loads(Path(path).read_text()).get("format") == fmt
    except (OSError, ValueError, UnicodeDecodeError, AttributeError):
        return False


def read_marker(folder):
    """The folder's ``run.json``, or None when it has none (or not ours)."""
    try:
        data = json.loads((Path(folder) / MARKER).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return data if isinstance(data, dict) and data.get("format") == RUN_FORMAT else None


def claim(folder, force=False, item="-o"):
    """Check up front that the tool may write into ``folder``; its Path.

    Raises
    ------
    LinkcadError
        When ``folder`` is a file, or a non-empty folder that is not a run and
        ``force`` is off.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise LinkcadError("is a file, not a folder", source=str(folder), item=item,
                           fix="give a folder for the run")
    if not force and not owned(folder):
        raise LinkcadError("holds files linkcad did not write (no run.json)", source=str(folder),
                           item=item, fix="give a new or empty folder, or --force to add the "
                           "run's files beside them (none of yours is changed)")
    return folder


def later_outputs(folder, stage):
    """Names in ``folder`` that stages after ``stage`` wrote (they would be stale)."""
    later = STAGES[STAGES.index(stage) + 1:] if stage in STAGES else ()
    names = [n for s in later for n in STAGE_OUTPUTS[s]]
    return [n for n in names if (Path(folder) / n).exists()]


@contextmanager
def held_signals():
    """Hold SIGINT and SIGTERM off for a few renames (they are delivered after)."""
    sigs = {signal.SIGINT, signal.SIGTERM}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    except (AttributeError, ValueError):  # not the main thread / no pthreads
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def commit(folder, stage, files, retire=(), made_by=None):
    """Write a stage's files into ``folder`` together; moves ``retire`` to previous/.

    Parameters
    ----------
    folder : Path
        A folder :func:`claim` accepted (created here if absent).
    stage : str
        Recorded in ``run.json``.
    files : dict name -> str or bytes or callable(path)
        Each file's content, or a function that writes it to the given path.
    retire : list of str
        Names (of :func:`later_outputs`) to move into ``previous/`` first.

    Returns
    -------
    list of str
        The names retired.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    temps = {}
    try:
        for name, content in files.items():
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", dir=folder)
            os.close(fd)
            temps[name] = tmp
            if callable(content):
                content(Path(tmp))
            else:
                Path(tmp).write_bytes(content.encode() if isinstance(content, str) else content)
            chmod_default(tmp)
        marker = dict(read_marker(folder) or {"format": RUN_FORMAT, "stages": {}})
        marker["made_by"] = made_by or _version()
        marker.setdefault("stages", {})[stage] = time.strftime("%Y-%m-%dT%H:%M:%S")
        for s in list(marker["stages"]):
            if s in STAGES and stage in STAGES and STAGES.index(s) > STAGES.index(stage):
                del marker["stages"][s]
        fd, tmp = tempfile.mkstemp(prefix=f".{MARKER}.", dir=folder)
        with os.fdopen(fd, "w") as fh:
            json.dump(marker, fh, indent=1)
            fh.write("\n")
        temps[MARKER] = tmp
        chmod_default(tmp)
    except BaseException:
        for tmp in temps.values():
            Path(tmp).unlink(missing_ok=True)
        raise
    with held_signals():
        if retire:
            prev = folder / PREVIOUS
            if prev.exists():
                shutil.rmtree(prev)
            prev.mkdir()
            chmod_default(prev, directory=True)
            for name in retire:
                os.replace(folder / name, prev / name)
        for name, tmp in temps.items():
            os.replace(tmp, folder / name)
    return list(retire)


def _version():
    from linkcad import __version__

    return f"linkcad {__version__}"
