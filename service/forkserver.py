"""The workers' fork server: a fresh interpreter, sharing no state with the server, that has
imported the solver and loaded its kernels (service.preload), and forks every worker
(service.runner): each start, and each replacement, begins warm.

Light on purpose (the standard library only): `python -m service` starts it before it
imports anything else, so the fork server's imports and kernel loads, the longest part of a
start, run on the other core while the server imports its settings, uvicorn and the app."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from multiprocessing import forkserver

PRELOAD = ["service.work", "service.preload"]
CONTEXT = multiprocessing.get_context("forkserver")
CONTEXT.set_forkserver_preload(PRELOAD)


def start_fork_server() -> None:
    """Start the fork server now; else the first worker starts it."""
    forkserver.ensure_running()


def stop_fork_server() -> None:
    """Kill the fork server at once: for a start-up that stops (a bad setting), whose fork
    server, still importing, would hold the process's output open for seconds after it."""
    pid = getattr(forkserver._forkserver, "_forkserver_pid", None)  # CPython 3.11-3.13
    if pid:
        with contextlib.suppress(ProcessLookupError, ChildProcessError):
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
