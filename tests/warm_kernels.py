"""Compile the numba kernels into their on-disk caches before the test workers start.

Each pytest-xdist worker (and each ``linkcad`` subprocess a test starts) would
otherwise compile the kernels it meets for itself, the same ones at the same
time, about a minute of both cores on a fresh checkout. ``conftest.py`` runs the
two parts below side by side, once, when a kernel module's cache is stale; a kernel
neither part reaches compiles in the first test that calls it, as before.

    python tests/warm_kernels.py joints|bars
"""

import subprocess
import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def kernel_modules(root=ROOT):
    """The package's modules with numba kernels (``@njit``, all ``cache=True``)."""
    return sorted(p for p in (root / "linkcad").rglob("*.py") if "@njit" in p.read_text())


def stale(root=ROOT):
    """The kernel modules with no cache index newer than their source (numba keeps one
    ``MODULE.FUNCTION-LINE.py3X.nbi`` per kernel in ``__pycache__``)."""
    out = []
    for src in kernel_modules(root):
        idx = list((src.parent / "__pycache__").glob(f"{src.stem}.*.nbi"))
        if not any(i.stat().st_mtime >= src.stat().st_mtime for i in idx):
            out.append(src)
    return out


def warm(timeout=600):
    """Run both parts side by side; the parts that failed, [] when none did (a failure
    only costs the tests their compile time)."""
    procs = {part: subprocess.Popen([sys.executable, __file__, part], cwd=ROOT,
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
             for part in ("joints", "bars")}
    failed = []
    for part, proc in procs.items():
        try:
            _, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            err = b"timed out"
        if proc.returncode:
            failed.append(f"{part}: {err.decode(errors='replace').strip()[-300:]}")
    if not failed:  # numba checks a source's contents, not its time: a touched file
        for src in kernel_modules():  # (a checkout) would look stale ever after
            for i in (src.parent / "__pycache__").glob(f"{src.stem}.*.nbi"):
                i.touch()
    return failed


def joints():
    """The thick-part CCD (full and incremental), the hub and mechanics kernels: design
    and a short anneal of the cube with M3."""
    import linkcad

    linkcad.reposition(linkcad.design("cube", size=400.0, hardware="m3"), samples=40, seed=0)


def bars():
    """The bar CCD (closed form, sweep and incremental solves) and the surface distance:
    design and a short anneal of the sphere with ideal joints."""
    import linkcad

    linkcad.reposition(linkcad.design("sphere", size=200.0, hardware=None), samples=40, seed=0)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))  # the checkout's linkcad, whose caches the tests load
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        {"joints": joints, "bars": bars}[sys.argv[1]]()
