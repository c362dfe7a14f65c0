"""What the machine offers a run: the CPUs this process may use, and child processes for
long calls that Python cannot interrupt."""

import os
import signal
import sys
from contextlib import contextmanager

from linkcad.errors import LinkcadError


WORKERS_ENV = "LINKCAD_WORKERS"


def cores():
    """The worker processes a run uses by default (the clearance check, the parts, a
    time-budgeted optimisation's chains), int >= 1: ``$LINKCAD_WORKERS`` when set (a
    machine shared with other work), else the CPUs this process may run on."""
    env = os.environ.get(WORKERS_ENV, "").strip()
    if env:
        if not env.isdigit() or int(env) < 1:
            raise LinkcadError(f"{env!r} is not a count of workers", item=WORKERS_ENV,
                               fix=f"set {WORKERS_ENV} to a whole number from 1, or unset it")
        return int(env)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # (not Linux)
        return max(1, os.cpu_count() or 1)


def clean_context(preload=()):
    """The start method of worker processes that run C++ libraries with thread pools
    (OCCT, manifold3d's TBB): a process forked from one whose pools have run can hang
    on a lock that a thread held at the fork, so workers fork from a clean server with
    ``preload`` (module names) imported once. The server starts with the first call in
    a process; later preloads are imported by each worker as it needs them."""
    import multiprocessing as mp

    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(list(preload))
    return ctx


@contextmanager
def main_hidden():
    """Child processes that do not import the caller's script: they only run our modules,
    and a script without an ``if __name__ == '__main__'`` guard would run again in each."""
    main = sys.modules.get("__main__")
    saved = {k: getattr(main, k) for k in ("__file__", "__spec__") if hasattr(main, k)}
    try:
        if "__file__" in saved:
            del main.__file__
        main.__spec__ = None
        yield
    finally:
        for k, v in saved.items():
            setattr(main, k, v)
        if "__spec__" not in saved:
            del main.__spec__


def ignore_sigint():
    """A worker's initializer: Ctrl-C reaches the whole process group, and the parent,
    not its workers, decides what an interrupt keeps."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def child_start(parent):
    """The initializer of :func:`map_in_children`'s children: SIGINT ignored (the parent
    decides), the signals the parent held while it started them unblocked (a SIGTERM
    from ``Pool.terminate`` ends them), and on Linux killed with ``parent`` (pid) if it
    dies first: a parent killed outright leaves no child computing."""
    ignore_sigint()
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    if sys.platform.startswith("linux"):
        import ctypes

        try:  # prctl(PR_SET_PDEATHSIG, SIGKILL)
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
        if os.getppid() != parent:  # (it died before the prctl)
            os._exit(1)


def in_child(fn, *args, poll=0.05):
    """``fn(*args)`` run in a fresh (spawned) child process; its result or its exception.

    For a long C++ call that holds the GIL (manifold3d's Minkowski sum takes 5-12 s on a
    shared mesh): Python runs signal handlers only between bytecodes, so Ctrl-C or SIGTERM
    would wait for the call to end. Here the parent waits instead, and an interrupt ends
    the child at once. ``fn`` and its arguments must be picklable (a module's function,
    arrays).
    """
    return map_in_children(_call, [(fn, args)], 1, poll)[0]


def _call(item):
    fn, args = item
    return fn(*args)


def map_in_children(fn, items, workers, poll=0.05):
    """``[fn(x) for x in items]`` in up to ``workers`` spawned child processes, in order.

    As :func:`in_child`: the children ignore SIGINT and the parent waits, so Ctrl-C
    or SIGTERM ends them all at once (a pool whose shutdown waits for its tasks would
    hold an interrupt for as long as the longest runs).
    """
    import multiprocessing as mp

    items = list(items)
    ctx = mp.get_context("spawn")  # (a fork would inherit the parent's thread pools)
    before = set(mp.active_children())
    # an interrupt while the pool starts (seconds on a loaded machine) would leave its
    # children running: it is held until ``pool`` can be ended, and the children, which
    # inherit the mask, unblock it (:func:`child_start`); one delivered to another thread
    # still raises here, and what the pool had started is ended below
    mask = getattr(signal, "pthread_sigmask", None)  # (POSIX)
    pool = None
    try:
        old = mask and mask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            with main_hidden():
                pool = ctx.Pool(max(1, min(int(workers), len(items))), initializer=child_start,
                                initargs=(os.getpid(),))
        finally:
            if mask:
                mask(signal.SIG_SETMASK, old)  # (a held interrupt is raised here)
        job = pool.map_async(fn, items, chunksize=1)
        seen = set()
        while True:
            try:
                return job.get(poll)
            except mp.TimeoutError:
                seen |= set(mp.active_children()) - before
                dead = [p for p in seen if p.exitcode not in (None, 0)]
                if dead:  # (a pool replaces it, and its task never comes back)
                    raise LinkcadError(
                        f"a worker process ended with exit code {dead[0].exitcode} "
                        "(out of memory?)", item="workers",
                        fix=f"set {WORKERS_ENV}=1, or free memory, and run again")
    finally:
        end_children(pool, before)


def end_children(pool, before):
    """End ``pool`` (or None) and every child process started since ``before`` (a set of
    processes), even when a second interrupt comes while they end; then raise it."""
    import multiprocessing as mp

    again = None
    while True:
        try:
            if pool is not None:
                pool.terminate()
                pool.join()
                pool = None
            for p in set(mp.active_children()) - before:
                p.kill()
                p.join()
            break
        except KeyboardInterrupt as exc:
            again = exc
    if again is not None:
        raise again
