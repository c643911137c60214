"""`python -m service`: serve with the TANDEM_* settings (host, port, workers, ...), which are
validated before anything is served: a bad value stops start-up with a message naming it
(exit status 1).

The workers' fork server (service.forkserver) starts first, before the settings, uvicorn and
the app are imported: its imports and kernel loads, the longest part of a start, run on the
other core while the server imports. A bad setting still stops start-up (the fork server
ends with it)."""

from __future__ import annotations

import os
import tempfile
from typing import TYPE_CHECKING

from .forkserver import start_fork_server, stop_fork_server

if TYPE_CHECKING:
    from .settings import Settings


def uvicorn_options(settings: Settings) -> dict:
    """uvicorn's options for these settings: JSON logs, bounded keep-alive and header times,
    and a graceful shutdown (SIGTERM) that lets a request in flight finish within its deadline."""
    from .observability import uvicorn_log_config
    from .server import ProblemH11Protocol

    return dict(
        host=settings.host,
        port=settings.port,
        workers=settings.workers,
        http=ProblemH11Protocol.with_header_timeout(settings.header_timeout),
        timeout_keep_alive=settings.keep_alive_timeout,
        timeout_graceful_shutdown=settings.deadline + 2,
        log_config=uvicorn_log_config(settings.log_level),
        log_level=settings.log_level,
        access_log=False,  # tandem.access logs one line per request, with its request id
        server_header=False,
    )


def _one_server_process() -> bool:
    """TANDEM_WORKERS unset or 1, read as the settings read it (any case), before they are
    imported: the fork server serves one server process's pools."""
    return all(v.strip() == "1" for k, v in os.environ.items() if k.upper() == "TANDEM_WORKERS")


def _checked_settings() -> Settings:
    """The settings, and the jobs' store opened once: SystemExit naming the setting for a bad
    value, or a store that cannot open (before any worker starts)."""
    from .settings import Settings  # the imports from here on overlap the fork server's

    settings = Settings.from_env()
    if settings.job_workers:
        from .app import open_job_store

        try:
            open_job_store(settings).close()
        except RuntimeError as error:
            raise SystemExit(str(error)) from None
    return settings


def main(app: str = "service.app:app") -> None:
    if _one_server_process():
        start_fork_server()
    try:
        settings = _checked_settings()
    except SystemExit:
        stop_fork_server()
        raise
    if settings.workers > 1 and not os.environ.get("PROMETHEUS_MULTIPROC_DIR"):
        # prometheus-client's multiprocess mode: each worker writes here, /metrics sums them.
        os.environ["PROMETHEUS_MULTIPROC_DIR"] = tempfile.mkdtemp(prefix="tandem-metrics-")
    import uvicorn

    uvicorn.run(app, **uvicorn_options(settings))


if __name__ == "__main__":
    main()
