"""Schemathesis against the live server's /openapi.json: no server error, no response that
breaks the schema (bounded examples, fixed seed)."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def live_server():
    port = free_port()
    env = {**os.environ, "TANDEM_PORT": str(port), "TANDEM_DEADLINE": "5", "TANDEM_LOG_LEVEL": "warning"}
    server = subprocess.Popen([sys.executable, "-m", "service"], cwd=ROOT, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(120):
            try:
                if httpx.get(f"{url}/readyz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.25)
        else:
            raise RuntimeError("the service did not become ready")
        yield url
    finally:
        server.terminate()
        server.wait(timeout=10)


def test_schemathesis_finds_no_server_error_and_no_schema_break(live_server):
    schemathesis = shutil.which("schemathesis", path=str(Path(sys.executable).parent)) or shutil.which("schemathesis")
    result = subprocess.run(
        [schemathesis, "run", f"{live_server}/openapi.json", "--max-examples", "30", "--seed", "7",
         "--checks", "all", "--exclude-checks", "positive_data_acceptance", "--request-timeout", "20"],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )
    assert result.returncode == 0, result.stdout[-4000:]
