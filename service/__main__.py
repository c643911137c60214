"""`python -m service`: serve with the TANDEM_* settings (host, port, workers, ...)."""

from __future__ import annotations

import os
import tempfile

import uvicorn

from .settings import Settings


def main() -> None:
    settings = Settings.from_env()
    if settings.workers > 1 and not os.environ.get("PROMETHEUS_MULTIPROC_DIR"):
        # prometheus-client's multiprocess mode: each worker writes here, /metrics sums them.
        os.environ["PROMETHEUS_MULTIPROC_DIR"] = tempfile.mkdtemp(prefix="tandem-metrics-")
    uvicorn.run("service.app:app", host=settings.host, port=settings.port, workers=settings.workers,
                access_log=False, log_level=settings.log_level)


if __name__ == "__main__":
    main()
