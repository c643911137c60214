"""A worker process's entry point (service.runner forks it from its fork server). Light on
purpose: the server imports only this module, not the solver. Logging is set up first, so
what the worker logs is a JSON line like everything else."""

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
