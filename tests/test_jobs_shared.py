"""Jobs shared by many clients, on live servers: each job is its key's (another key gets 404,
an admin key sees all, GET /v1/jobs lists the caller's a page at a time); quotas per key
(queued jobs, event streams) answer 429, the store's byte budget 503; one poller per
followed job whatever its streams; a request's meshes are read before it is stored; and a
short plan never waits behind a long one (two lanes)."""

from __future__ import annotations

import base64
import hashlib
import json
import os
import threading
import time
import zlib
from contextlib import ExitStack

import httpx
import pytest
from prometheus_client.parser import text_string_to_metric_families

from live import READY_WITHIN, LiveServer, work_in_flight
from planning import example, long_plan

KEYS = {"a": "key-of-cell-a", "b": "key-of-cell-b", "admin": "key-of-the-operator"}


def _digest(key: str) -> str:
    return "sha256:" + hashlib.sha256(key.encode()).hexdigest()


def _as(who: str) -> dict:
    return {"authorization": f"Bearer {KEYS[who]}"}


def _problem(response: httpx.Response, status: int, kind: str) -> dict:
    assert response.status_code == status, response.text[:400]
    assert response.headers["content-type"] == "application/problem+json"
    problem = response.json()
    assert problem["type"] == f"/problems/{kind}", problem
    return problem


def _metric(url: str, name: str) -> float:
    text = httpx.get(url + "/metrics", headers=_as("admin"), timeout=10).text
    return sum(s.value for f in text_string_to_metric_families(text) for s in f.samples if s.name == name)


def _wait_metric(url: str, name: str, value: float) -> None:
    deadline = time.monotonic() + READY_WITHIN
    while time.monotonic() < deadline:
        if _metric(url, name) == value:
            return
        time.sleep(0.05)
    raise AssertionError(f"{name} never reached {value} (now {_metric(url, name)})")


def _create(url: str, who: str, body: dict | None = None) -> str:
    created = httpx.post(f"{url}/v1/jobs", json=body or long_plan(), headers=_as(who), timeout=60)
    assert created.status_code == 202, created.text[:400]
    return created.json()["id"]


def _cancel(url: str, *job_ids: str) -> None:
    """Cancelled by the admin key (anyone's), and waited for: a running job ends within a
    second or so (its worker is replaced)."""
    for job_id in job_ids:
        assert httpx.delete(f"{url}/v1/jobs/{job_id}", headers=_as("admin"), timeout=10).status_code == 200
    deadline = time.monotonic() + READY_WITHIN
    while time.monotonic() < deadline:
        states = [httpx.get(f"{url}/v1/jobs/{j}", headers=_as("admin"), timeout=10).json()["status"] for j in job_ids]
        if all(state == "cancelled" for state in states):
            return
        time.sleep(0.05)
    raise AssertionError(f"not all cancelled: {states}")


@pytest.fixture(scope="module")
def keyed():
    """Three keys, one an admin's; two jobs queued or running per key, two streams per key;
    one job worker, slowed so that a job stays queued behind the running one."""
    env = {
        "TANDEM_API_KEYS": ",".join(_digest(KEYS[who]) for who in ("a", "b")),
        "TANDEM_ADMIN_KEYS": _digest(KEYS["admin"]),
        "TANDEM_JOBS_PER_KEY": "2",
        "TANDEM_STREAMS_PER_KEY": "2",
        "TANDEM_TEST_STEP_PAUSE": "0.005",  # long_plan: 27 s at least; cancelled by the tests
    }
    with LiveServer(**env) as server:
        yield server


def test_a_job_is_its_keys_and_an_admin_sees_every_one(keyed):
    url = keyed.url
    first, second = _create(url, "a"), _create(url, "a")
    other = _create(url, "b")
    try:
        for path in (f"/v1/jobs/{first}", f"/v1/jobs/{first}?request=true"):
            assert httpx.get(url + path, headers=_as("a"), timeout=10).status_code == 200
        for path in (f"/v1/jobs/{first}", f"/v1/jobs/{first}?request=true", f"/v1/jobs/{first}/events"):
            _problem(httpx.get(url + path, headers=_as("b"), timeout=10), 404, "not-found")
        _problem(httpx.delete(f"{url}/v1/jobs/{first}", headers=_as("b"), timeout=10), 404, "not-found")
        assert httpx.get(f"{url}/v1/jobs/{first}", headers=_as("a"), timeout=10).json()["status"] != "cancelled"
        assert httpx.get(f"{url}/v1/jobs/{other}", headers=_as("admin"), timeout=10).status_code == 200

        # A key's listing: its own jobs, newest first, a page at a time (this module's other
        # tests may have made older ones: the pages are followed to the end).
        pages, cursor = [], None
        while True:
            page = httpx.get(f"{url}/v1/jobs", params={"limit": 1, **({"cursor": cursor} if cursor else {})},
                             headers=_as("a"), timeout=10).json()
            pages.append([job["id"] for job in page["jobs"]])
            if (cursor := page["next_cursor"]) is None:
                break
        assert all(len(page) == 1 for page in pages) and [page[0] for page in pages[:2]] == [second, first]
        whole = httpx.get(f"{url}/v1/jobs", headers=_as("a"), timeout=10).json()["jobs"]
        assert [job["id"] for job in whole] == [page[0] for page in pages]
        of_b = [job["id"] for job in httpx.get(f"{url}/v1/jobs", headers=_as("b"), timeout=10).json()["jobs"]]
        assert of_b[0] == other and not {first, second} & set(of_b)
        everyone = httpx.get(f"{url}/v1/jobs", headers=_as("admin"), timeout=10).json()["jobs"]
        assert {first, second, other} <= {job["id"] for job in everyone}
        bad = _problem(httpx.get(f"{url}/v1/jobs?cursor=nonsense", headers=_as("a"), timeout=10), 422, "invalid-input")
        assert bad["errors"][0]["loc"] == ["query", "cursor"], bad
        # A cursor names a place in the order, whether or not its job is still stored.
        late = httpx.get(f"{url}/v1/jobs", params={"cursor": f"{1e11}_{'f' * 32}"}, headers=_as("a"), timeout=10)
        assert [job["id"] for job in late.json()["jobs"]] == [job["id"] for job in whole]
        assert bad["errors"][0]["loc"] == ["query", "cursor"], bad

        # Its quota: two queued or running; the other key's are its own.
        refused = httpx.post(f"{url}/v1/jobs", json=long_plan(), headers=_as("a"), timeout=60)
        assert "TANDEM_JOBS_PER_KEY" in _problem(refused, 429, "quota")["detail"]
        assert refused.headers["retry-after"]
    finally:
        _cancel(url, first, second, other)


def test_event_streams_are_capped_per_key_and_one_poller_serves_a_jobs_streams(keyed):
    url = keyed.url
    running, queued = _create(url, "a"), _create(url, "a")
    other = _create(url, "b")
    try:
        with ExitStack() as streams:
            client = streams.enter_context(httpx.Client(timeout=60))
            for who, job_id in (("a", queued), ("a", queued), ("b", other)):
                opened = streams.enter_context(client.stream("GET", f"{url}/v1/jobs/{job_id}/events", headers=_as(who)))
                assert opened.status_code == 200
            _wait_metric(url, "tandem_job_streams", 3)
            assert _metric(url, "tandem_job_pollers") == 2  # one per job followed, not per stream
            third = client.get(f"{url}/v1/jobs/{running}/events", headers=_as("a"))
            problem = _problem(third, 429, "quota")
            assert "TANDEM_STREAMS_PER_KEY" in problem["detail"] and third.headers["retry-after"]
        _wait_metric(url, "tandem_job_streams", 0)
        _wait_metric(url, "tandem_job_pollers", 0)
    finally:
        _cancel(url, running, queued, other)


def _stored_size(body: bytes) -> int:
    return len(zlib.compress(body, 6))


def test_the_stores_byte_budget_is_a_503_and_meshes_are_read_before_they_are_stored(tmp_path):
    from test_geometry import _inline_ur5_request

    body = json.dumps(long_plan()).encode()
    budget = 2 * _stored_size(body) + _stored_size(body) // 2  # room for two such jobs
    send = {"content": body, "headers": {"content-type": "application/json"}, "timeout": 60}
    with LiveServer(TANDEM_JOBS_MAX_BYTES=str(budget), TANDEM_TEST_STEP_PAUSE="0.005",
                    TANDEM_JOBS_DB=str(tmp_path / "jobs.sqlite")) as live:
        first = httpx.post(live.url + "/v1/jobs", **send)
        second = httpx.post(live.url + "/v1/jobs", **send)
        assert first.status_code == second.status_code == 202
        full = _problem(httpx.post(live.url + "/v1/jobs", **send), 503, "unavailable")
        assert "TANDEM_JOBS_MAX_BYTES" in full["detail"] and str(budget) in full["detail"]
        for created in (first, second):
            httpx.delete(f"{live.url}/v1/jobs/{created.json()['id']}", timeout=10)
        # Cancelled, the two are finished: they make room, oldest first.
        assert httpx.post(live.url + "/v1/jobs", **send).status_code == 202

        # A <visual> mesh is read like a collision one: random bytes are no mesh.
        request = _inline_ur5_request()
        urdf = request["workcell"]["robots"][1]["description"]["urdf"]
        junk = "package://cell/visual/base.stl"
        urdf["xml"] = urdf["xml"].replace("<collision>", f'<visual><geometry><mesh filename="{junk}"/></geometry></visual><collision>', 1)
        urdf["meshes"][junk] = base64.b64encode(os.urandom(300_000)).decode()
        for path in ("/v1/jobs", "/v1/plan"):
            problem = _problem(httpx.post(live.url + path, json=request, timeout=60), 422, "invalid-input")
            loc = ["body", "workcell", "robots", 1, "description", "urdf", "meshes", junk]
            assert problem["errors"][0]["loc"] == loc, problem
        request["workcell"]["robots"][1]["collision"] = "capsules"  # not drawn as collision: still read
        problem = _problem(httpx.post(live.url + "/v1/jobs", json=request, timeout=60), 422, "invalid-input")
        assert problem["errors"][0]["loc"][-1] == junk


def test_a_short_plan_does_not_wait_behind_a_long_one():
    """The long plan (5,400 steps by the admission's estimate, above TANDEM_LONG_PLAN_STEPS)
    takes the long lane; the square (1,000 steps) is planned beside it, and answered while
    the long plan still runs: each lasts by its steps (the step pause), not by the machine."""
    slow = {"TANDEM_TEST_STEP_PAUSE": "0.004", "TANDEM_DEADLINE": "120"}  # the long one: 22 s at least
    with LiveServer(TANDEM_LONG_PLAN_STEPS="3000", **slow) as live:
        answers: dict = {}

        def long_one() -> None:
            answers["long"] = httpx.post(live.url + "/v1/plan", json=long_plan(), timeout=120)

        thread = threading.Thread(target=long_one)
        thread.start()
        live.wait_for_work("long plans")
        short = httpx.post(live.url + "/v1/plan", json=example("square_two_ur5"), timeout=120)
        metrics = httpx.get(live.url + "/metrics", timeout=10).text
        assert short.status_code == 200 and short.json()["status"] == "succeeded", short.text[:300]
        assert work_in_flight(metrics, "long plans") == 1, "the short plan waited for the long one"
        thread.join(timeout=120)
        assert answers["long"].status_code == 200, answers["long"].text[:300]
