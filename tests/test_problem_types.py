"""Every problem names its kind in `type` (/problems/<kind>), on a live server, from the
HTTP layer (a malformed request line, headers too slow) to the routes; each type's page is
served; and docs/api.md's table of kinds is the service's own."""

from __future__ import annotations

import hashlib
import json
import re
import socket

import httpx

from live import ROOT, LiveServer
from planning import example
from schemas.problem import PROBLEM_KINDS
from service.problems import problem_of, refusal_response
from service.runner import NotReady, QueueFull
from solver.errors import DeadlineExceeded

KEY = "problem types"


def _kind(response: httpx.Response, status: int) -> str:
    assert response.status_code == status, response.text[:300]
    assert response.headers["content-type"] == "application/problem+json"
    body = response.json()
    assert body["status"] == status and body["type"].startswith("/problems/"), body
    kind = body["type"].removeprefix("/problems/")
    assert PROBLEM_KINDS[kind][0] == status, (kind, status)
    return kind


def _raw(port: int, data: bytes) -> dict:
    """What the server answers to these bytes before it closes the connection."""
    with socket.create_connection(("127.0.0.1", port), timeout=30) as connection:
        connection.sendall(data)
        answer = b""
        while chunk := connection.recv(65536):
            answer += chunk
    return json.loads(answer.split(b"\r\n\r\n", 1)[1])


def test_each_error_names_its_kind_and_each_kind_has_its_page():
    digest = hashlib.sha256(KEY.encode()).hexdigest()
    settings = {"TANDEM_API_KEYS": f"sha256:{digest}", "TANDEM_MAX_BODY_BYTES": "20000",
                "TANDEM_HEADER_TIMEOUT": "0.5"}
    key = {"authorization": f"Bearer {KEY}"}
    with LiveServer(**settings) as live, httpx.Client(base_url=live.url, timeout=60) as client:
        seen = {
            _kind(client.get("/v1/robots"), 401),
            _kind(client.get("/v1/robots", headers={"authorization": "Bearer wrong"}), 403),
            _kind(client.get("/v1/no-such-path", headers=key), 404),
            _kind(client.delete("/v1/plan", headers=key), 405),
            _kind(client.post("/v1/plan", content=b"x" * 30_000, headers=key), 413),
            _kind(client.post("/v1/plan", content=b"{}", headers={**key, "content-type": "text/plain"}), 415),
            _kind(client.post("/v1/plan", json={**example("square_two_ur5"), "start": [0.0]}, headers=key), 422),
        }
        assert seen == {"unauthenticated", "forbidden", "not-found", "method-not-allowed",
                        "body-too-large", "unsupported-media-type", "invalid-input"}
        # The HTTP layer's own: a request line that is not HTTP, headers that never end
        assert _raw(live.port, b"NOT HTTP AT ALL\r\n\r\n")["type"] == "/problems/bad-request"
        assert _raw(live.port, b"GET /healthz HTTP/1.1\r\nHost: x\r\n")["type"] == "/problems/request-timeout"
        for kind, (status, meaning) in PROBLEM_KINDS.items():
            page = client.get(f"/problems/{kind}", headers=key)
            assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
            assert f"HTTP {status}" in page.text and kind in page.text
        assert _kind(client.get("/problems/no-such-kind", headers=key), 404) == "not-found"


def test_the_workers_problems_name_theirs():
    assert problem_of(DeadlineExceeded("the 30 s deadline was exceeded")).type == "/problems/deadline"
    assert problem_of(RuntimeError("a worker died")).type == "/problems/server-error"
    answer = refusal_response(QueueFull("8 requests queued"))
    assert json.loads(answer.body)["type"] == "/problems/queue-full" and answer.status_code == 503
    assert json.loads(refusal_response(NotReady("starting")).body)["type"] == "/problems/not-ready"


def test_the_docs_table_of_kinds_is_the_services():
    text = (ROOT / "docs" / "api.md").read_text()
    rows = re.findall(r"^\| `/problems/([a-z-]+)` \| (\d+) \| (.+) \|$", text, re.M)
    assert {kind: (int(status), meaning) for kind, status, meaning in rows} == PROBLEM_KINDS
