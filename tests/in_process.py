"""The app in the test's own process (Starlette's TestClient), once it is ready: its lifespan
serves at once and answers 503 not-ready until its worker processes are warm."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

from fastapi import FastAPI
from fastapi.testclient import TestClient
from live import READY_WITHIN


@contextmanager
def ready_client(app: FastAPI) -> Iterator[TestClient]:
    with TestClient(app) as client:
        give_up = time.monotonic() + READY_WITHIN
        while client.get("/readyz").status_code != 200:
            assert time.monotonic() < give_up, f"not ready within {READY_WITHIN} s"
            time.sleep(0.05)
        yield client
