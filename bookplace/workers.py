"""Worker processes of evaluate.py and train.py: a pool that fails fast, whose workers end with their
parent.

:func:`pool_map` runs a function over jobs in spawned processes and yields the results as they
come. A worker that dies, or cannot even start, ends the whole map at once with one
:class:`WorkerError` saying so (``multiprocessing.Pool`` respawns dead workers forever: a script
that calls ``evaluate.main([... "--jobs", "2"])`` without an ``if __name__ == "__main__":`` guard
made every spawned worker fail in its bootstrapping, and the pool kept replacing them); work not
yet started is cancelled and the workers are ended.

A pool's workers outlive a parent killed with SIGKILL: nothing tells them it is gone. Each worker
therefore asks Linux to send it SIGKILL when its parent dies (``prctl(PR_SET_PDEATHSIG)``) and,
on every platform, runs a daemon thread that exits the process once its parent pid changes. The
thread is the fallback where prctl is missing; it needs the GIL, so a solver call that holds it
delays the exit until the call returns.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

POLL_S = 0.2  # how often the fallback thread looks at the parent pid
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent: int) -> None:
    """Pool initializer: end this process when process ``parent`` (pass ``os.getpid()``) dies.

    The death signal fires when the thread that started the worker ends, so pools using it are
    created from the thread that lives as long as they do (the main thread in both scripts).
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no libc prctl (musl without it, sandboxes): poll only
            pass
    if os.getppid() != parent:  # it died before this worker got here
        os._exit(1)
    threading.Thread(target=_watch, args=(parent,), name="die-with-parent", daemon=True).start()


def _watch(parent: int) -> None:
    while True:
        time.sleep(POLL_S)
        if os.getppid() != parent:
            os._exit(1)


class WorkerError(RuntimeError):
    """A worker process died or could not start: the pool's work ended (one line to the user)."""


MAIN_GUARD = (
    "worker processes start by importing the main script, so a script that runs evaluate or train "
    'with --jobs > 1 must make that call under `if __name__ == "__main__":`'
)


def pool_map(fn: Callable[[Any], Any], jobs: Iterable[Any], workers: int) -> Iterator[Any]:
    """``fn(job)`` for every job in ``workers`` spawned processes (no forked casadi or pymunk state),
    each ending with its parent; results in the order they complete.

    Raises:
        WorkerError: a worker died (killed, crashed, or failed to start); the rest is cancelled.
    """
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=die_with_parent, initargs=(os.getpid(),))
    futures = [pool.submit(fn, job) for job in jobs]
    try:
        for fut in as_completed(futures):
            try:
                yield fut.result()
            except BrokenProcessPool:
                raise WorkerError(f"a worker process died before its work was done; {MAIN_GUARD}") from None
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
        for process in list((getattr(pool, "_processes", None) or {}).values()):  # no public handle
            process.terminate()
