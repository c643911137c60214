"""`python -m service` as a subprocess on a free loopback port, for tests that need the real
process (its survival, its memory): started ready, stopped at the end."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import httpx

from live import descendants, rss_kib

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveServer:
    def __init__(self, url: str, process: subprocess.Popen):
        self.url = url
        self.process = process

    def alive(self) -> bool:
        return self.process.poll() is None

    def status_kb(self, field: str) -> int:
        """A memory figure from /proc (VmHWM: peak RSS, VmRSS: now), kB: the server process and
        its worker processes (where bodies are validated and models built), summed."""
        return sum(rss_kib(pid, field) for pid in [self.process.pid, *descendants(self.process.pid)])


@contextmanager
def live_server(ready_seconds: float = 240.0, **settings: str) -> Iterator[LiveServer]:
    """settings: TANDEM_* variables without the prefix, e.g. deadline="5"."""
    port = free_port()
    env = {**os.environ, "TANDEM_HOST": "127.0.0.1", "TANDEM_PORT": str(port), "TANDEM_LOG_LEVEL": "warning"}
    env.update({f"TANDEM_{name.upper()}": value for name, value in settings.items()})
    process = subprocess.Popen([sys.executable, "-m", "service"], cwd=ROOT, env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + ready_seconds
        while True:
            if process.poll() is not None:
                raise RuntimeError(f"the service exited with {process.returncode} before it was ready")
            try:
                if httpx.get(f"{url}/readyz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("the service did not become ready")
            time.sleep(0.25)
        yield LiveServer(url, process)
    finally:
        process.terminate()
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=5)
