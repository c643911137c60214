"""A live `python -m service` on a free loopback port, for tests that need the real server
(uvicorn's protocol, signals, several connections at once). Bounded waits throughout."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
from prometheus_client.parser import text_string_to_metric_families

ROOT = Path(__file__).resolve().parent.parent
# s a started server may take to be ready: its workers warm up, on a machine that may be busy
# with the rest of the test pass and a stress load (a bound on a condition, not a duration)
READY_WITHIN = 240


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss_kib(pid: int, field: str = "VmHWM") -> int:
    """A memory figure of a process from /proc (VmHWM: its peak RSS so far, VmRSS: now), KiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    return 0


def _direct_children(pid: int) -> list[int]:
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(child) for child in (task / "children").read_text().split()]
    return found


def descendants(pid: int) -> list[int]:
    """Every process below pid: the service's fork server, its resource tracker, its workers."""
    found = []
    for child in _direct_children(pid):
        found += [child, *descendants(child)]
    return found


def children(pid: int) -> list[int]:
    """The service's worker processes: the fork server's children (service.runner)."""
    return [worker for server in _direct_children(pid) for worker in _direct_children(server)]


def peak_rss_kib(pid: int) -> tuple[int, int]:
    """(the process's own peak, the sum of its own and every live descendant's peaks), KiB."""
    own = rss_kib(pid)
    return own, own + sum(rss_kib(child) for child in descendants(pid))


def work_in_flight(metrics: str, pool: str) -> float:
    for family in text_string_to_metric_families(metrics):
        for sample in family.samples:
            if sample.name == "tandem_work_in_flight" and sample.labels.get("pool") == pool:
                return sample.value
    return 0.0


class LiveServer:
    """`with LiveServer(TANDEM_DEADLINE="5") as server:` ... server.url, server.output()."""

    def __init__(self, command: list[str] | None = None, ready_path: str = "/readyz", **env: str):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.command = command or [sys.executable, "-m", "service"]
        self.env = {**os.environ, "TANDEM_HOST": "127.0.0.1", "TANDEM_PORT": str(self.port), **env}
        self.ready_path = ready_path
        self.log = None
        self.process: subprocess.Popen | None = None

    def __enter__(self) -> "LiveServer":
        self.log = open(Path(os.environ.get("TMPDIR", "/tmp")) / f"tandem-live-{self.port}.log", "w+")
        self.process = subprocess.Popen(self.command, cwd=ROOT, env=self.env, stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + READY_WITHIN
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"the service exited ({self.process.returncode}):\n{self.output()}")
            try:
                if httpx.get(self.url + self.ready_path, timeout=1).status_code < 500:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.stop()
        raise RuntimeError(f"the service did not become ready:\n{self.output()}")

    def output(self) -> str:
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def wait_for_work(self, pool: str = "plan", count: int = 1) -> None:
        """Return once `count` requests are running or queued in the worker pool (the server's
        tandem_work_in_flight gauge): a request is in flight by the server's own account,
        however long the client and the machine took to get it there."""
        deadline = time.monotonic() + READY_WITHIN
        while time.monotonic() < deadline:
            if work_in_flight(httpx.get(self.url + "/metrics", timeout=10).text, pool) >= count:
                return
            time.sleep(0.02)
        raise AssertionError(f"no {pool} request in flight within {READY_WITHIN} s")

    def served_seconds(self, response: httpx.Response) -> float:
        """The server's own time for this answer (its access log's `duration_ms`, from the
        request's arrival to the answer's end), without the client's and the scheduler's time
        around it. The line is written as the answer ends: waited for, bounded."""
        marker = f'"request_id": "{response.headers["x-request-id"]}"'
        give_up = time.monotonic() + READY_WITHIN
        while time.monotonic() < give_up:
            for line in self.output().splitlines():
                if marker in line and '"logger": "tandem.access"' in line:
                    return json.loads(line)["duration_ms"] / 1000.0
            time.sleep(0.05)
        raise AssertionError(f"no access log line for {marker}")

    def terminate(self) -> None:
        self.process.send_signal(signal.SIGTERM)

    def stop(self) -> int:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=5)
        return self.process.returncode

    def __exit__(self, *_exc) -> None:
        self.stop()
        self.log.close()
