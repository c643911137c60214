"""The service layer under abuse, against a live `python -m service` on loopback (issue 11):
bounded metric labels, slow bodies and headers, big bodies validated off the event loop,
cheap refusals before the planning queue, one error format, HEAD, bearer tokens, validated
settings, a 500 that keeps its connection, JSON logs and a SIGTERM that drains.

Figures (peak RSS, /healthz latency) are printed: `pytest -s tests/test_hardening_service.py`."""

from __future__ import annotations

import concurrent.futures
import copy
import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import httpx
import pytest

from live import ROOT, LiveServer, children, peak_rss_kib, work_in_flight
from planning import SLOW, example, long_plan

BODY_TIMEOUT = 1.0
JSON = {"content-type": "application/json"}


@pytest.fixture(scope="module")
def server():
    # One planning thread and no queue: a second plan is refused while one runs. The deadline
    # far beyond long_plan() on a busy machine (at 20 s it was hit beside a CPU load and a
    # second install): no test here is about the deadline.
    with LiveServer(TANDEM_BODY_TIMEOUT=str(BODY_TIMEOUT), TANDEM_HEADER_TIMEOUT=str(BODY_TIMEOUT),
                    TANDEM_PLAN_THREADS="1", TANDEM_QUEUE_SIZE="0", TANDEM_DEADLINE="600", **SLOW) as live:
        yield live
        own, total = peak_rss_kib(live.process.pid)
        print(f"\n[figure] peak RSS over the abuse cases: server process {own / 1024:.0f} MiB, "
              f"with its worker processes {total / 1024:.0f} MiB")
        lines = [line for line in live.output().splitlines() if line.strip()]
        assert lines and all(json.loads(line) for line in lines), "every log line (uvicorn's too) is JSON"
        assert any(json.loads(line)["logger"].startswith("uvicorn") for line in lines)


def raw_exchange(url: str, data: bytes, wait: float = 5.0) -> bytes:
    """Send bytes on a fresh connection, read until the server closes it (bounded)."""
    host, port = url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=wait) as s:
        s.sendall(data)
        chunks = []
        try:
            while chunk := s.recv(65536):
                chunks.append(chunk)
        except TimeoutError:
            pass
    return b"".join(chunks)


def problem(response: httpx.Response, status: int) -> dict:
    assert response.status_code == status, response.text[:500]
    assert response.headers["content-type"] == "application/problem+json"
    body = response.json()
    assert body["status"] == status and body["title"] and body["detail"]
    return body


def test_made_up_methods_and_paths_do_not_grow_the_metrics(server):
    with httpx.Client(base_url=server.url, timeout=5) as client:
        client.request("XFIRST", "/healthz")  # the "other" series exist from here on
        client.get("/no/such/path")
        client.get("/metrics")
        before = client.get("/metrics").text
        for i in range(500):
            client.request(f"X{i:03d}", "/healthz")
        for i in range(100):
            client.get(f"/no/such/path/{i}")
        text = client.get("/metrics").text
    # No new series (the module's server has served other tests before: its size is theirs;
    # the values' digits may grow a little)
    assert len(text.splitlines()) == len(before.splitlines()) and len(text) < len(before) + 1000, \
        f"/metrics grew from {len(before)} to {len(text)} bytes"
    print(f"\n[figure] /metrics after 500 made-up methods and 100 made-up paths: {len(before)} -> {len(text)} bytes")
    assert 'tandem_requests_total{method="other",route="/healthz",status="405"} 501.0' in text
    assert 'route="other",status="404"' in text and "/no/such" not in text


def test_a_slow_body_is_a_408_problem(server):
    head = (b"POST /v1/plan HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b"Content-Length: 1000\r\n\r\n{\"workcell\":")
    started = time.monotonic()
    reply = raw_exchange(server.url, head, wait=BODY_TIMEOUT + 5)
    elapsed = time.monotonic() - started
    assert reply.startswith(b"HTTP/1.1 408"), reply[:200]
    assert b"application/problem+json" in reply and b"connection: close" in reply.lower()
    assert BODY_TIMEOUT * 0.9 < elapsed < BODY_TIMEOUT + 2


def test_slow_headers_are_a_408_and_an_idle_connection_is_closed(server):
    started = time.monotonic()
    reply = raw_exchange(server.url, b"GET /healthz HTTP/1.1\r\nHost: x\r\n", wait=BODY_TIMEOUT + 5)
    assert reply.startswith(b"HTTP/1.1 408") and b"application/problem+json" in reply, reply[:200]
    assert time.monotonic() - started < BODY_TIMEOUT + 2
    assert raw_exchange(server.url, b"", wait=BODY_TIMEOUT + 5) == b""  # nothing sent: closed quietly


def test_a_protocol_error_is_problem_json(server):
    reply = raw_exchange(server.url, b"NOT HTTP AT ALL\r\n\r\n")
    assert reply.startswith(b"HTTP/1.1 400") and b"application/problem+json" in reply, reply[:200]
    assert json.loads(reply.split(b"\r\n\r\n", 1)[1])["status"] == 400


def big_plan_body(megabytes: float = 3.0) -> bytes:
    """A schema-valid plan request of about `megabytes` (many waypoints) whose start has a
    joint too many: it fails only after validation, before planning."""
    body = example("square_two_ur5")
    body["start"] = body["start"] + [0.0]
    waypoint = {"position": {"x": 0.0, "y": 0.01, "z": 0.23}, "orientation": {"x": 0.0, "y": 1.0, "z": 0.0, "w": 0.0}}
    one_task = len(json.dumps({"type": "move", "waypoints": [waypoint] * 1000}))
    body["tasks"] = [{"type": "move", "waypoints": [waypoint] * 1000}] * int(megabytes * 1e6 / one_task + 1)
    return json.dumps(body).encode()


def test_big_bodies_are_validated_off_the_event_loop(server, tmp_path):
    raw = big_plan_body(3.0)
    assert len(raw) > 3_000_000
    (tmp_path / "big.json").write_bytes(raw)
    # curl sends the bodies: senders in this process would take its GIL from the probe. To
    # /v1/jobs, checked by the same workers as /v1/plan: plans beyond this server's one
    # planning place are refused before their body is read (PlanAdmission).
    send = ["curl", "-s", "-o", "/dev/null", "-w", "%{http_code}", "--max-time", "60", "-H", "content-type: application/json",
            "--data-binary", f"@{tmp_path / 'big.json'}", server.url + "/v1/jobs"]
    with httpx.Client(base_url=server.url, timeout=5) as probe:
        probe.get("/healthz")
        latencies: list[float] = []
        senders = [subprocess.Popen(send, stdout=subprocess.PIPE, text=True) for _ in range(4)]
        while any(sender.poll() is None for sender in senders) or not latencies:
            started = time.perf_counter()
            assert probe.get("/healthz").status_code == 200
            latencies.append(time.perf_counter() - started)
            time.sleep(0.02)
    assert [sender.communicate(timeout=5)[0] for sender in senders] == ["422"] * 4
    refused = httpx.post(server.url + "/v1/plan", content=raw, headers=JSON, timeout=60)
    assert problem(refused, 422)["errors"][0]["loc"] == ["body", "start"]  # valid, then refused before planning
    latencies.sort()
    print(f"\n[figure] /healthz under 4 parallel {len(raw) / 1e6:.1f} MB bodies: {len(latencies)} probes, "
          f"median {latencies[len(latencies) // 2] * 1e3:.1f} ms, max {latencies[-1] * 1e3:.1f} ms")
    # The bodies are validated in a worker process, so the event loop answers meanwhile: probes
    # came back while the bodies were in flight (11-15 ms worst here, idle), and none waited for
    # a body's validation (a second or more for 4 x 3 MB in the event loop).
    assert len(latencies) >= 3 and latencies[-1] < 0.5


def test_cheap_refusals_and_kinematics_do_not_wait_behind_plans(server):
    """While the only planning place is taken: a bad body is refused at once, with a 503 (an
    overloaded planner refuses before it validates: tests/test_hostile_live.py), kinematics
    answers, another plan is a 503; then the bad body gets its 422."""
    in_flight = long_plan()
    wrong_count = copy.deepcopy(in_flight)
    wrong_count["start"] = wrong_count["start"][:5]
    kinematics = {"workcell": in_flight["workcell"], "positions": in_flight["start"]}
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        running = pool.submit(httpx.post, server.url + "/v1/plan", json=in_flight, timeout=600)
        server.wait_for_work("plan")  # the only planning thread is busy, and the queue holds nothing
        with httpx.Client(base_url=server.url, timeout=10) as client:
            refused = client.post("/v1/plan", json=wrong_count)
            refused_while_planning = not running.done()  # it did not wait for the plan
            evaluated = client.post("/v1/kinematics", json=kinematics)
            busy = client.post("/v1/plan", json=in_flight)
        assert running.result().status_code == 200
        assert work_in_flight(httpx.get(server.url + "/metrics").text, "plan") == 0  # counted out
    assert problem(refused, 503)["type"] == "/problems/queue-full" and refused_while_planning
    assert evaluated.status_code == 200, evaluated.text
    assert problem(busy, 503) and busy.headers["retry-after"] == "1"
    refused = httpx.post(server.url + "/v1/plan", json=wrong_count, timeout=30)
    assert problem(refused, 422)["errors"][0]["loc"] == ["body", "start"]


def test_one_error_format_415_parse_errors_and_head(server):
    with httpx.Client(base_url=server.url, timeout=5) as client:
        for content_type in ("text/plain", "application/x-www-form-urlencoded", None):
            headers = {"content-type": content_type} if content_type else {}
            wrong = client.post("/v1/kinematics", content=b"{}", headers=headers)
            assert problem(wrong, 415)["errors"][0]["loc"] == ["header", "content-type"]
        assert client.post("/v1/kinematics", content=b"{}", headers={"content-type": "application/json; charset=utf-8"}).status_code == 422
        bodies = {"syntax": b'{"workcell":', "depth": b"[" * 5000 + b"]" * 5000, "utf-8": b'{"workcell": "\xff\xfe"}',
                  "empty": b"", "not an object": b"[1, 2]"}
        for name, raw in bodies.items():
            body = problem(client.post("/v1/plan", content=raw, headers=JSON), 422)
            assert body["errors"] and body["errors"][0]["loc"][0] == "body", name
        for path in ("/healthz", "/readyz", "/v1/robots", "/metrics", "/openapi.json"):
            head = client.head(path)
            assert head.status_code == 200 and head.content == b"", path
        problem(client.get("/nowhere"), 404)
        problem(client.delete("/v1/plan"), 405)
        assert "access-control-allow-origin" not in client.get("/v1/robots", headers={"origin": "https://elsewhere.example"}).headers


KEY = "correct horse battery staple"


def test_bearer_tokens_when_keys_are_set():
    digest = hashlib.sha256(KEY.encode()).hexdigest()
    other = hashlib.sha256(b"another key").hexdigest()
    with LiveServer(TANDEM_API_KEYS=f"sha256:{other},sha256:{digest}", TANDEM_CORS_ORIGINS="https://cell.example") as live:
        with httpx.Client(base_url=live.url, timeout=5) as client:
            assert client.get("/healthz").status_code == 200 and client.get("/readyz").status_code == 200
            for path in ("/v1/robots", "/metrics", "/openapi.json"):
                missing = client.get(path)
                problem(missing, 401)
                assert missing.headers["www-authenticate"].startswith("Bearer")
                problem(client.get(path, headers={"authorization": "Bearer wrong"}), 403)
                problem(client.get(path, headers={"authorization": f"Basic {KEY}"}), 401)
                assert client.get(path, headers={"authorization": f"Bearer {KEY}"}).status_code == 200
            problem(client.post("/v1/plan", json=example("square_two_ur5")), 401)
            # The viewer's page and assets hold no data and are open (the page asks for the
            # key); what it calls is not.
            for path in ("/viewer", "/viewer/assets/viewer.js", "/viewer/assets/tandem-three.js"):
                assert client.get(path).status_code == 200
            problem(client.get("/viewerx"), 401)
            problem(client.post("/v1/scene", json={"request": example("square_two_ur5")}), 401)
            document = client.get("/openapi.json", headers={"authorization": f"Bearer {KEY}"}).json()
            assert document["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
            assert "401" in document["paths"]["/v1/plan"]["post"]["responses"]
            assert "security" not in document["paths"]["/healthz"]["get"]
            allowed = client.get("/v1/robots", headers={"authorization": f"Bearer {KEY}", "origin": "https://cell.example"})
            assert allowed.headers["access-control-allow-origin"] == "https://cell.example"
        assert KEY not in live.output() and digest not in live.output()


BAD_SETTINGS = {"TANDEM_WORKERS": "0", "TANDEM_PLAN_THREADS": "0", "TANDEM_QUEUE_SIZE": "-5", "TANDEM_DEADLINE": "-1",
                "TANDEM_LOG_LEVEL": "verbose", "TANDEM_PORT": "http", "TANDEM_API_KEYS": "my-plain-key"}


def test_bad_settings_stop_start_up_with_a_message():
    runs = {name: subprocess.Popen([sys.executable, "-m", "service"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                   text=True, env={**os.environ, "TANDEM_PORT": "1", name: value})
            for name, value in BAD_SETTINGS.items()}
    for name, process in runs.items():
        _, stderr = process.communicate(timeout=30)
        assert process.returncode != 0, name
        assert name in stderr and "invalid settings" in stderr and "Traceback" not in stderr, stderr
        assert "my-plain-key" not in stderr  # a key put there by mistake is not echoed


@pytest.mark.parametrize("store, message", [
    ("{blocked}/jobs.sqlite", "cannot open"),  # a file where a folder should be
    ("postgresql+psycopg://tandem:s3cret-pw@127.0.0.1:1/jobs", "cannot open"),  # nobody listens
    ("postgresql://tandem:s3cret-pw@127.0.0.1:1/jobs", "cannot open"),  # psycopg is the driver
    ("mysql://tandem:s3cret-pw@127.0.0.1/jobs", "invalid settings"),  # no such store
])
def test_a_jobs_store_that_cannot_open_stops_start_up_before_any_worker(tmp_path, store, message):
    """A message naming TANDEM_JOBS_DB and exit status 1, before the pools start: no worker's
    line in the output, no traceback, no password echoed, and a URL is never taken for a file
    name (nothing is written where the service runs)."""
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    env = {**os.environ, "TANDEM_PORT": "1", "TANDEM_JOBS_DB": store.format(blocked=blocker)}
    run = subprocess.run([sys.executable, "-m", "service"], cwd=tmp_path, capture_output=True, text=True, env=env,
                         timeout=60)
    assert run.returncode == 1, run.stderr
    assert "TANDEM_JOBS_DB" in run.stderr and message in run.stderr, run.stderr
    assert "Traceback" not in run.stderr and "Started server process" not in run.stderr, run.stderr
    assert "s3cret-pw" not in run.stderr and sorted(os.listdir(tmp_path)) == ["a-file"]


CRASHING_APP = """
from service.app import app
from service.__main__ import main

@app.get("/v1/crash")
async def crash():
    raise RuntimeError("made to fail")

main(app)
"""


def test_a_500_keeps_the_connection_and_logs_one_json_line():
    with LiveServer(command=[sys.executable, "-c", CRASHING_APP]) as live:
        request = b"GET /v1/crash HTTP/1.1\r\nHost: x\r\n\r\n"
        host, port = live.url.removeprefix("http://").split(":")
        with socket.create_connection((host, int(port)), timeout=5) as s:
            replies = []
            for _ in range(2):  # the same connection, twice
                s.sendall(request)
                reply = b""
                while b"}" not in reply:
                    reply += s.recv(65536)
                replies.append(reply)
        for reply in replies:
            head, body = reply.split(b"\r\n\r\n", 1)
            assert head.startswith(b"HTTP/1.1 500") and b"application/problem+json" in head
            assert b"connection: close" not in head.lower() and json.loads(body)["status"] == 500
        time.sleep(0.2)
        output = live.output()
    mentions = [line for line in output.splitlines() if "made to fail" in line or "Traceback" in line]
    assert len(mentions) == 2, output  # one line per 500
    assert all(json.loads(line)["logger"] == "tandem.errors" for line in mentions)


def test_sigterm_lets_the_request_in_flight_finish():
    # The deadline (and with it uvicorn's graceful-shutdown bound, deadline + 2 s) far beyond
    # the plan's compute on a busy machine: the test is about the shutdown, not the deadline.
    with LiveServer(TANDEM_DEADLINE="120", **SLOW) as live:
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            in_flight = pool.submit(httpx.post, live.url + "/v1/plan", json=long_plan(), timeout=240)
            live.wait_for_work("plan")
            live.terminate()
            started = time.monotonic()
            response = in_flight.result()
        assert response.status_code == 200 and response.json()["points"]
        # uvicorn re-raises the signal once it has shut down: the exit status says "terminated".
        assert live.process.wait(timeout=130) in (0, -signal.SIGTERM)
        drained = time.monotonic() - started
        with pytest.raises(httpx.ConnectError):
            httpx.get(live.url + "/healthz", timeout=1)
        print(f"\n[figure] SIGTERM with a plan in flight: answered 200, exited after {drained:.2f} s")
        assert any("Shutting down" in json.loads(line)["msg"] for line in live.output().splitlines() if line.strip())


def _signal_all(pids: list[int], number: int) -> None:
    for pid in pids:
        try:
            os.kill(pid, number)
        except ProcessLookupError:
            pass


def _plans_again(url: str) -> None:
    """A plan succeeds again once the replacement worker has warmed up (bounded wait)."""
    give_up = time.monotonic() + 60
    while time.monotonic() < give_up:
        response = httpx.post(url + "/v1/plan", json=example("square_two_ur5"), timeout=30)
        if response.status_code == 200:
            return
        time.sleep(0.2)
    raise AssertionError(f"no plan succeeded after the worker was replaced: {response.status_code} {response.text[:300]}")


def test_a_worker_that_stops_answering_is_killed_at_the_deadline_and_replaced():
    """A job that never checks the deadline (here: its worker frozen by SIGSTOP, as a C call
    that never returns would hold it) still gets its 504 within a second of the deadline, by
    the server's own clock (the client's also counts its own time and the scheduler's: 3.02 s
    beside a CPU load, against the server's 2.67 s)."""
    deadline = 2.0
    with LiveServer(TANDEM_DEADLINE=str(deadline), **SLOW) as live:
        workers = children(live.process.pid)
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            started = time.monotonic()
            frozen = pool.submit(httpx.post, live.url + "/v1/plan", json=long_plan(), timeout=30)
            live.wait_for_work("plan")  # the plan runs for seconds
            _signal_all(workers, signal.SIGSTOP)
            response = frozen.result()
            elapsed = time.monotonic() - started
        _signal_all(workers, signal.SIGCONT)
        problem(response, 504)
        served = live.served_seconds(response)
        print(f"\n[figure] a frozen worker: 504 after {served:.2f} s by the server's clock, "
              f"{elapsed:.2f} s by the client's (deadline {deadline:g} s)")
        assert deadline < served < deadline + 1.0
        _plans_again(live.url)
        assert live.process.poll() is None and len(children(live.process.pid)) == len(workers)


def test_a_worker_that_dies_is_a_500_problem_and_is_replaced():
    with LiveServer(**SLOW) as live:
        workers = children(live.process.pid)
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            crashed = pool.submit(httpx.post, live.url + "/v1/plan", json=long_plan(), timeout=30)
            live.wait_for_work("plan")
            _signal_all(workers, signal.SIGKILL)  # as a segfault in a C library would end it
            response = crashed.result()
        assert problem(response, 500)["detail"]
        _plans_again(live.url)
        assert httpx.post(live.url + "/v1/kinematics", json={"workcell": example("square_two_ur5")["workcell"],
                                                           "positions": example("square_two_ur5")["start"]}).status_code == 200
        assert live.process.poll() is None and not set(children(live.process.pid)) & set(workers)
