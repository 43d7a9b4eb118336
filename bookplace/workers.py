"""Worker processes that end with their parent (pool initializers of evaluate.py and train.py).

A pool's workers outlive a parent killed with SIGKILL: nothing tells them it is gone. Each worker
therefore asks Linux to send it SIGKILL when its parent dies (``prctl(PR_SET_PDEATHSIG)``) and,
on every platform, runs a daemon thread that exits the process once its parent pid changes. The
thread is the fallback where prctl is missing; it needs the GIL, so a solver call that holds it
delays the exit until the call returns.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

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
