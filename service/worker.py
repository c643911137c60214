"""A worker process's entry point (service.runner spawns it). Light on purpose: logging is
set up before the solver is imported, so what its libraries log while importing (numba's
cache on a read-only root, say) is a JSON line like everything else; the server imports only
this module, not the solver."""

from __future__ import annotations

import logging.config
import signal

from .observability import uvicorn_log_config

PlanRecord = tuple[
    str, float, "str | None"
]  # mode, compute time (s), failure kind: the server's metrics


class RemoteTraceback(Exception):
    """The worker's traceback, as the cause of the error it raised."""


def serve(connection, warm: str, log_level: str) -> None:
    signal.signal(
        signal.SIGINT, signal.SIG_IGN
    )  # Ctrl-C reaches the whole group: the server decides
    logging.config.dictConfig(uvicorn_log_config(log_level))
    from . import work

    work.serve(connection, warm)
