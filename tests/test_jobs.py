"""Stored jobs (API.md, "Long work: jobs") against a live server: progress events in order,
none lost when tasks end milliseconds apart, a result equal to /v1/plan's, cancelling, and a
restart with the results still there and the queue resumed. The store's retention and its
record of events, on their own."""

from __future__ import annotations

import copy
import datetime
import json
import re
import statistics
import time

import httpx
import pytest

import schemas
from live import LiveServer
from planning import SLOW, example, long_plan
from service.jobs.store import JobStore, JobStoreFull, Report, StoreLimits
from solver.plan import plan

FINISHED = ("succeeded", "failed", "cancelled")


@pytest.fixture(scope="module")
def server():
    with LiveServer(**SLOW) as live:  # jobs in memory (conftest); long_plan() lasts seconds
        yield live


def _without_compute_time(trajectory: dict) -> dict:
    trajectory = json.loads(json.dumps(trajectory))
    trajectory["metrics"].pop("compute_time")
    return trajectory


def _events(url: str, job_id: str, timeout: float = 120, ids: list[int] | None = None,
            headers: dict | None = None) -> list[tuple[str, dict, float]]:
    """(event, data, arrival time) of a job's event stream, to its end; the events' ids go
    to ids."""
    events, event, started = [], None, time.monotonic()
    with httpx.stream("GET", f"{url}/v1/jobs/{job_id}/events", timeout=timeout, headers=headers) as stream:
        assert stream.status_code == 200 and stream.headers["content-type"].startswith("text/event-stream")
        for line in stream.iter_lines():
            if line.startswith("event: "):
                event = line[len("event: "):]
            elif line.startswith("id: ") and ids is not None:
                ids.append(int(line[len("id: "):]))
            elif line.startswith("data: "):
                events.append((event, json.loads(line[len("data: "):]), time.monotonic() - started))
    return events


def _wait(url: str, job_id: str, statuses=FINISHED, timeout: float = 120) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = httpx.get(f"{url}/v1/jobs/{job_id}", timeout=10).json()
        if job["status"] in statuses:
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s")


def _create(url: str, body: dict) -> str:
    created = httpx.post(f"{url}/v1/jobs", json=body, timeout=30)
    assert created.status_code == 202, created.text
    assert created.headers["location"] == f"/v1/jobs/{created.json()['id']}"
    assert created.json()["status"] == "queued"
    return created.json()["id"]


def test_a_job_reports_progress_in_order_and_ends_with_the_plan_of_v1_plan(tmp_path):
    body = example("screw_nut_bolt")
    with LiveServer(TANDEM_JOBS_DB=str(tmp_path / "jobs.sqlite")) as live:
        started = time.monotonic()
        direct = httpx.post(live.url + "/v1/plan", json=body, timeout=60)
        plan_seconds = time.monotonic() - started
        started = time.monotonic()
        job_id = _create(live.url, body)
        events = _events(live.url, job_id)
        job_seconds = time.monotonic() - started
        job = httpx.get(f"{live.url}/v1/jobs/{job_id}", timeout=10).json()
    names = [name for name, _, _ in events]
    assert names[-1] == "done" and set(names[:-1]) == {"progress"}, names
    progress = [data for name, data, _ in events if name == "progress"]
    assert [p["progress"] for p in progress] == sorted(p["progress"] for p in progress)
    assert [p["tasks_done"] for p in progress] == sorted(p["tasks_done"] for p in progress)
    assert progress[-1]["status"] == "succeeded" and progress[-1]["progress"] == 1.0
    task_count = len(body["tasks"])
    seen = {p["tasks_done"] for p in progress if p["task_count"] == task_count}
    assert seen >= set(range(1, task_count + 1)), seen  # one event per task at least
    gaps = [later - earlier for (_, _, earlier), (_, _, later) in zip(events, events[1:])]
    assert max(gaps) < 1.5  # one a second at least while nothing changes
    assert events[-1][1] == {"id": job_id, "status": "succeeded", "problem": None}
    assert job["status"] == "succeeded" and job["problem"] is None and job["request"] is None
    for when in ("created", "started", "finished"):  # RFC 3339 UTC beside the Unix time
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}Z", job[f"{when}_at"]), job
        parsed = datetime.datetime.fromisoformat(job[f"{when}_at"].replace("Z", "+00:00"))
        assert abs(parsed.timestamp() - job[when]) < 1e-6 and parsed.utcoffset().total_seconds() == 0
    assert job["created"] <= job["started"] <= job["finished"]
    assert direct.status_code == 200
    assert _without_compute_time(job["result"]) == _without_compute_time(direct.json())
    print(f"\n[figure] screw as a job: {job_seconds:.2f} s to its done event against "
          f"{plan_seconds:.2f} s for /v1/plan ({job_seconds - plan_seconds:+.2f} s); "
          f"{len(events)} events, {len(events) / job_seconds:.1f} per s")


def _tiny_moves(count: int) -> dict:
    """square_two_ur5 with its task replaced by count moves, each a single waypoint 1 mm above
    the previous one: a few integration steps each, so the tasks end milliseconds apart."""
    body = example("square_two_ur5")
    first = body["tasks"][0]["waypoints"][0]
    tasks = []
    for index in range(count):
        waypoint = copy.deepcopy(first)
        waypoint["position"]["z"] = round(first["position"]["z"] + 0.001 * index, 6)
        tasks.append({"type": "move", "linear_speed": 0.1, "waypoints": [waypoint]})
    return {**body, "tasks": tasks}


def test_each_task_end_reaches_the_event_stream_when_tasks_end_milliseconds_apart(server):
    count = 16
    body = _tiny_moves(count)
    ended: dict[int, float] = {}  # tasks done -> when, planned here
    trajectory = plan(
        schemas.PlanRequest.model_validate(copy.deepcopy(body)),
        progress=lambda p: ended.setdefault(p.tasks_done, time.perf_counter()),
    )
    assert trajectory.status == "succeeded" and set(ended) >= set(range(1, count + 1))
    gaps = [1000 * (ended[done] - ended[done - 1]) for done in range(2, count + 1)]
    busy = _create(server.url, long_plan())  # the one job worker plans it: the next job waits
    job_id = _create(server.url, body)
    ids: list[int] = []
    events = _events(server.url, job_id, ids=ids)
    names = [name for name, _, _ in events]
    assert names[-1] == "done" and set(names[:-1]) == {"progress"}, names
    assert events[-1][1] == {"id": job_id, "status": "succeeded", "problem": None}
    progress = [data for name, data, _ in events if name == "progress"]
    assert progress[0]["status"] == "queued"  # the stream followed it from the queue on
    assert _wait(server.url, busy)["status"] == "succeeded"
    tasks_done = [p["tasks_done"] for p in progress]
    assert tasks_done == sorted(tasks_done)
    reported = {p["tasks_done"] for p in progress if p["task_count"] == count and p["stage"] == "planning"}
    assert reported >= set(range(1, count + 1)), tasks_done  # every task's end, none lost
    assert ids == sorted(set(ids)) and len(ids) >= count + 2  # claim, each task, timing, finish
    # A client reconnecting with the last id it saw gets only the events after it.
    resumed: list[int] = []
    later = _events(server.url, job_id, ids=resumed, headers={"Last-Event-ID": str(ids[4])})
    assert resumed == ids[5:] and later[-1][0] == "done"
    print(f"\n[figure] {count} tasks ending {statistics.median(gaps):.1f} ms apart (median; "
          f"{max(gaps):.1f} ms at most) when planned here: {len(progress)} progress events, "
          f"tasks done {tasks_done}")


def test_cancel_a_running_and_a_queued_job_then_plan_again(tmp_path):
    with LiveServer(TANDEM_JOBS_DB=str(tmp_path / "jobs.sqlite"), **SLOW) as live:
        running = _create(live.url, long_plan())
        queued = _create(live.url, long_plan())
        _wait(live.url, running, ("running",))
        assert httpx.get(f"{live.url}/v1/jobs/{queued}", timeout=10).json()["status"] == "queued"
        cancelled = httpx.delete(f"{live.url}/v1/jobs/{queued}", timeout=10)
        assert cancelled.status_code == 200 and cancelled.json()["status"] == "cancelled"
        started = time.monotonic()
        assert httpx.delete(f"{live.url}/v1/jobs/{running}", timeout=10).json()["status"] == "running"
        stopped = _wait(live.url, running, timeout=10)
        stop_seconds = time.monotonic() - started
        assert stopped["status"] == "cancelled" and stopped["result"] is None
        # a finished job stays as it is; an unknown one is a 404
        assert httpx.delete(f"{live.url}/v1/jobs/{running}", timeout=10).json()["status"] == "cancelled"
        assert httpx.delete(f"{live.url}/v1/jobs/{'0' * 32}", timeout=10).status_code == 404
        # the worker that was stopped is replaced: the next job plans
        after = _wait(live.url, _create(live.url, example("square_two_ur5")), timeout=60)
        assert after["status"] == "succeeded", after
        events = _events(live.url, queued)
        assert events[-1][0] == "done" and events[-1][1]["status"] == "cancelled"
    print(f"\n[figure] a running job cancelled in {stop_seconds:.2f} s")


def test_a_restart_keeps_finished_results_and_resumes_the_queue(tmp_path):
    database = str(tmp_path / "jobs.sqlite")
    with LiveServer(TANDEM_JOBS_DB=database, **SLOW) as first:
        finished = _create(first.url, example("square_two_ur5"))
        before = _wait(first.url, finished)
        interrupted = _create(first.url, long_plan())
        waiting = _create(first.url, example("carry_box_two_ur5"))
        _wait(first.url, interrupted, ("running",))
        first.terminate()  # SIGTERM while one job runs and another waits
        first.process.wait(timeout=40)
    assert before["status"] == "succeeded"
    with LiveServer(TANDEM_JOBS_DB=database) as second:
        after = httpx.get(f"{second.url}/v1/jobs/{finished}?request=true", timeout=10).json()
        assert after["result"] == before["result"]
        assert after["request"] == example("square_two_ur5")
        resumed = _wait(second.url, interrupted)
        carried = _wait(second.url, waiting)
        direct = httpx.post(second.url + "/v1/plan", json=long_plan(), timeout=60).json()
    assert resumed["status"] == "succeeded" and carried["status"] == "succeeded", (resumed, carried)
    assert _without_compute_time(resumed["result"]) == _without_compute_time(direct)


def test_bad_requests_are_refused_at_creation_and_bad_ids_named(server):
    wrong = {**example("square_two_ur5"), "start": [0.0]}
    refused = httpx.post(server.url + "/v1/jobs", json=wrong, timeout=10)
    assert refused.status_code == 422 and refused.json()["errors"][0]["loc"] == ["body", "start"]
    for path in ("/v1/jobs/nope", "/v1/jobs/nope/events"):
        assert httpx.get(server.url + path, timeout=10).status_code == 422
    for path in (f"/v1/jobs/{'a' * 32}", f"/v1/jobs/{'a' * 32}/events"):
        missing = httpx.get(server.url + path, timeout=10)
        assert missing.status_code == 404 and missing.headers["content-type"] == "application/problem+json"


def test_retention_by_count_and_age(tmp_path):
    store = JobStore(str(tmp_path / "jobs.sqlite"), StoreLimits(max_jobs=3, max_age=3600.0))
    ids = [store.create(b"{}") for _ in range(3)]
    with pytest.raises(JobStoreFull):  # all three queued: nothing may go
        store.create(b"{}")
    for _ in ids:
        claimed = store.claim()
        store.finish(claimed.id, "succeeded", b"x")
    newest = store.create(b"{}")  # the oldest finished one made room
    assert store.state(ids[0]) is None and store.state(ids[1]) is not None
    assert store.state(newest).status == "queued"
    old = JobStore(str(tmp_path / "jobs.sqlite"), StoreLimits(max_jobs=3, max_age=1e-3))
    time.sleep(0.01)
    old.prune()
    assert old.state(ids[1]) is None and old.state(ids[2]) is None  # finished and too old
    assert old.state(newest) is not None  # queued jobs are never pruned


def _changes(store: JobStore, job_id: str, after: int = 0) -> list[tuple[str, str, int]]:
    return [(e.status, e.stage, e.tasks_done) for e in store.events(job_id, after)]


def test_the_store_records_each_task_end_once_and_in_order(tmp_path):
    store = JobStore(str(tmp_path / "jobs.sqlite"), StoreLimits(max_jobs=10, max_age=3600.0))
    job_id, other = store.create(b"{}"), store.create(b"{}")
    assert store.events(job_id, 0) == []  # queued: nothing changed yet
    assert store.claim().id == job_id
    count = 20
    for done in range(1, count + 1):  # in immediate succession, as the worker may send them
        store.report(job_id, Report("planning", done, count, 10 * done, 0.9 * done / count))
        store.report(job_id, Report("planning", done, count, 10 * done + 5, 0.9 * done / count))
        store.report(job_id, None)  # a step-only report and a heartbeat: no event
    store.report(job_id, Report("timing", count, count, 300, 0.9))
    store.finish(job_id, "succeeded", b"x")
    events = store.events(job_id, 0)
    assert _changes(store, job_id) == [
        ("running", "planning", 0),
        *(("running", "planning", done) for done in range(1, count + 1)),
        ("running", "timing", count),
        ("succeeded", "done", count),
    ]
    numbers = [e.number for e in events]
    assert numbers == sorted(set(numbers))
    assert (events[1].task_count, events[1].steps, events[1].progress) == (count, 10, 0.9 / count)
    assert events[-1].progress == 1.0
    assert store.events(job_id, numbers[4]) == events[5:] and store.events(job_id, numbers[-1]) == []
    assert store.events(other, 0) == []  # another job's events are its own


def test_the_store_records_cancels_and_requeues_and_prunes_events_with_their_job(tmp_path):
    database = str(tmp_path / "jobs.sqlite")
    store = JobStore(database, StoreLimits(max_jobs=10, max_age=3600.0))
    queued, running = store.create(b"{}"), store.create(b"{}")
    store.cancel(queued)
    assert _changes(store, queued) == [("cancelled", "done", 0)]
    store.cancel(queued)  # a finished job is left as it is
    assert len(store.events(queued, 0)) == 1
    assert store.claim().id == running
    store.report(running, Report("planning", 1, 3, 50, 0.3))
    assert store.requeue() == 1  # at shutdown: back to the queue
    assert _changes(store, running) == [
        ("running", "planning", 0), ("running", "planning", 1), ("queued", "queued", 0),
    ]
    assert store.claim().id == running
    store.cancel(running)  # flagged only: the process running it stops it
    assert _changes(store, running)[-1] == ("running", "planning", 0)
    store.requeue()  # flagged for cancelling: cancelled instead
    assert _changes(store, running)[-1] == ("cancelled", "done", 0)
    old = JobStore(database, StoreLimits(max_jobs=10, max_age=1e-3))
    time.sleep(0.01)
    old.prune()
    assert old.state(queued) is None and old.events(queued, 0) == [] and old.events(running, 0) == []


def test_running_jobs_of_a_stopped_process_are_requeued(tmp_path):
    database = str(tmp_path / "jobs.sqlite")
    limits = StoreLimits(max_jobs=10, max_age=3600.0)
    dead, alive = JobStore(database, limits), JobStore(database, limits)
    job_id = dead.create(b"{}")
    assert dead.claim().id == job_id and alive.claim() is None  # claimed once only
    assert alive.requeue(stale_after=60.0) == 0  # its heartbeat is fresh
    time.sleep(0.02)
    assert alive.requeue(stale_after=0.01) == 1
    assert alive.claim().id == job_id
    assert dead.report(job_id, None)  # the first process, if it comes back, is told to stop


def test_an_event_stream_outlives_the_body_timeout():
    # The stream waits for the client to leave after its (empty) body: that wait is not the
    # body's, so TANDEM_BODY_TIMEOUT does not cut it.
    with LiveServer(TANDEM_BODY_TIMEOUT="1", **SLOW) as live:  # the plan: 2.15 s at least
        job_id = _create(live.url, long_plan())
        events = _events(live.url, job_id)
        assert events[-1][0] == "done" and events[-1][1]["status"] == "succeeded", events[-3:]
        assert events[-1][2] > 1.5  # longer than the body timeout
        assert "unhandled error" not in live.output()


def test_the_runner_outlives_a_store_locked_past_its_busy_timeout(tmp_path):
    """Another connection holds the store's write lock longer than the 5 s busy timeout (a
    backup, a second server on the file): /readyz turns 503 naming the store, a new job is a
    503 problem (not a 500), and once the lock is gone the runner plans again."""
    import sqlite3

    database = tmp_path / "jobs.sqlite"
    with LiveServer(TANDEM_JOBS_DB=str(database)) as live:
        holder = sqlite3.connect(database, isolation_level=None, timeout=30)
        holder.execute("BEGIN EXCLUSIVE")
        try:
            give_up = time.monotonic() + 120
            while (ready := httpx.get(live.url + "/readyz", timeout=10)).status_code == 200:
                assert time.monotonic() < give_up, "the runner never met the lock"
                time.sleep(0.1)
            assert ready.status_code == 503 and "jobs' store" in ready.json()["detail"], ready.text
            refused = httpx.post(live.url + "/v1/jobs", json=example("square_two_ur5"), timeout=60)
            assert refused.status_code == 503, refused.text
            assert refused.headers["content-type"] == "application/problem+json"
            assert "store" in refused.json()["detail"] and refused.headers["retry-after"]
        finally:
            holder.execute("ROLLBACK")
            holder.close()
        give_up = time.monotonic() + 120
        while httpx.get(live.url + "/readyz", timeout=10).status_code != 200:
            assert time.monotonic() < give_up, "never ready again"
            time.sleep(0.1)
        planned = _wait(live.url, _create(live.url, example("square_two_ur5")), timeout=120)
        assert planned["status"] == "succeeded", planned
        assert "database is locked" in live.output() and "Traceback" not in live.output()


def test_readers_of_a_large_result_that_never_read_hold_slices_not_copies(tmp_path):
    """Twenty connections ask for a job's result (megabytes of JSON) and stop reading after
    its first bytes: the server streams it inflated slice by slice as each client reads, so
    its peak memory grows by what each reader holds (a slice, its inflated bytes, the
    connection's buffer: about 1 MB here), not by a copy of the result each (each GET used to
    inflate its own, and join another: two results per reader)."""
    import socket

    from live import rss_kib

    readers = 20
    with LiveServer(TANDEM_JOBS_DB=str(tmp_path / "jobs.sqlite"), TANDEM_RESULT_READERS=str(readers)) as live:
        body = {**example("screw_nut_bolt"), "timing": {"sample_period": 0.001}}
        job = _wait(live.url, _create(live.url, body), timeout=240)
        assert job["status"] == "succeeded", job
        size = len(json.dumps(job["result"]))
        host, port = live.url.removeprefix("http://").split(":")
        before = rss_kib(live.process.pid)
        connections = []
        try:
            for _ in range(readers):
                connection = socket.create_connection((host, int(port)), timeout=60)
                connection.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
                connection.sendall(f"GET /v1/jobs/{job['id']} HTTP/1.1\r\nHost: x\r\n\r\n".encode())
                assert connection.recv(16).startswith(b"HTTP/1.1 200"), "no answer"
                connections.append(connection)
            growth = (rss_kib(live.process.pid) - before) * 1024
            # One reader more than TANDEM_RESULT_READERS: 503, once the server counts all 20.
            deadline = time.monotonic() + 30
            while True:
                with httpx.stream("GET", f"{live.url}/v1/jobs/{job['id']}", timeout=10) as more:
                    if more.status_code == 503 or time.monotonic() > deadline:
                        break
                time.sleep(0.05)
            assert more.status_code == 503 and more.headers["retry-after"], more.status_code
        finally:
            for connection in connections:
                connection.close()
        print(f"\n[figure] {readers} stalled readers of a {size / 1e6:.1f} MB result: the server's "
              f"peak RSS grew {growth / 1e6:.1f} MB")
        assert size > 5e6, size  # a result large enough to tell slices from copies
        assert growth < readers * size / 4, (growth, size)  # a copy each was 2 results each
        assert httpx.get(live.url + "/healthz", timeout=10).status_code == 200
