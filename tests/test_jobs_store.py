"""The job store on both of its databases, SQLite and a real PostgreSQL server the tests start
(tests/postgres.py): the migrations build exactly the tables the code reads, an older store
is upgraded with its jobs, claims are atomic across processes (FOR UPDATE SKIP LOCKED), the
byte budgets keep the newest finished jobs, changes are announced (LISTEN/NOTIFY); and two
service processes on one PostgreSQL share their jobs, a SIGKILLed one's job finishing on
the other."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import threading
import time
import zlib
from pathlib import Path

import httpx
import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import create_engine, inspect

from live import READY_WITHIN, LiveServer
from planning import example, long_plan
from test_jobs import _wait
from postgres import postgres_server_fixture  # noqa: F401
from service.jobs.store import ANYONE, Caller, JobStore, QuotaExceeded, Report, StoreLimits
from service.jobs.tables import metadata

DATA = Path(__file__).parent / "data"


@pytest.fixture(params=["sqlite", "postgresql"])
def database(request, tmp_path) -> str:
    """A new, empty store's TANDEM_JOBS_DB on each database."""
    if request.param == "sqlite":
        return str(tmp_path / "jobs.sqlite")
    return request.getfixturevalue("postgres_server").new_database()


def _url(database: str) -> str:
    return database if "://" in database else f"sqlite:///{database}"


def test_the_migrations_build_the_tables_the_store_reads(database):
    JobStore(database).close()
    engine = create_engine(_url(database))
    with engine.connect() as connection:
        differences = compare_metadata(MigrationContext.configure(connection), metadata)
        assert differences == [], differences
        assert set(inspect(connection).get_table_names()) == {"jobs", "job_events", "alembic_version"}
    JobStore(database).close()  # a second start migrates nothing
    engine.dispose()


def test_the_head_revision_the_store_knows_is_the_migrations_newest():
    from alembic.config import Config
    from alembic.script import ScriptDirectory

    from service.jobs.database import HEAD_REVISION, MIGRATIONS

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    assert ScriptDirectory.from_config(config).get_current_head() == HEAD_REVISION


def test_a_store_from_before_the_migrations_is_upgraded_with_its_jobs(tmp_path):
    path = tmp_path / "jobs.sqlite"
    with sqlite3.connect(path) as old:
        old.executescript("\n".join(
            line for line in (DATA / "jobs_store_before_migrations.sql").read_text().splitlines()
            if not line.startswith("--")))
    (job_id, request, result), = sqlite3.connect(path).execute("SELECT id, request, result FROM jobs")
    store = JobStore(str(path), StoreLimits(max_age=1e12))
    state = store.state(job_id)
    assert state.status == "succeeded" and store.request(job_id) == zlib.decompress(request)
    assert [event.status for event in store.events(job_id)] == ["running", "succeeded"]
    assert store.state(job_id, Caller(None)) is not None  # made before keys: no key's
    assert store.state(job_id, Caller("0123456789abcdef")) is None
    (held,) = sqlite3.connect(path).execute("SELECT stored_bytes FROM jobs").fetchone()
    assert held == len(request) + len(result)


def test_claims_are_atomic_across_processes(database):
    """Two stores (two connection pools: two processes' worth) claim from one queue at once,
    from four threads: every job is claimed exactly once."""
    first, second = JobStore(database), JobStore(database)
    created = {first.create(b"{}") for _ in range(40)}
    claimed: list[str] = []
    lock = threading.Lock()

    def claim_all(store: JobStore) -> None:
        while (job := store.claim()) is not None:
            with lock:
                claimed.append(job.id)

    threads = [threading.Thread(target=claim_all, args=(store,)) for store in (first, second, first, second)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=120)
    assert sorted(claimed) == sorted(created)  # each once: no job twice, none left
    for job_id in created:
        assert [e.status for e in first.events(job_id)] == ["running"]


def _job(store: JobStore, caller: Caller, size: int) -> str:
    """A finished job of the caller's whose request and result hold `size` bytes each and a
    little more (random bytes: compression keeps their size)."""
    job_id = store.create(os.urandom(size), caller)
    assert store.claim().id == job_id
    store.finish(job_id, "succeeded", os.urandom(size))
    return job_id


def test_the_byte_budgets_keep_the_newest_finished_jobs(database):
    size, a, b = 10_000, Caller("aaaaaaaaaaaaaaaa"), Caller("bbbbbbbbbbbbbbbb")
    # A key's quota (5 sizes: two jobs of 2 sizes): its own oldest finished job goes.
    store = JobStore(database, StoreLimits(max_bytes=100 * size, key_bytes=5 * size))
    of_a = [_job(store, a, size) for _ in range(3)]
    assert [store.state(j) is not None for j in of_a] == [False, True, True]
    # One job over its key's quota once finished is kept (the key's older ones make room)...
    big = _job(store, a, 3 * size)
    assert store.state(big) is not None and all(store.state(j) is None for j in of_a)
    # ...but a request over the quota is refused, naming the setting, and nothing is pruned.
    with pytest.raises(QuotaExceeded, match="TANDEM_JOBS_BYTES_PER_KEY"):
        store.create(os.urandom(6 * size), a)
    assert store.state(big) is not None
    store.close()
    # The store's budget (5 sizes): the oldest finished job goes, whoever's it is.
    store = JobStore(database, StoreLimits(max_bytes=5 * size, key_bytes=100 * size))
    kept = [_job(store, a, size), _job(store, b, size), _job(store, b, size)]
    assert [store.state(j, ANYONE) is not None for j in kept] == [False, True, True]
    assert store.state(big) is None


def test_the_store_announces_changes_on_postgresql(postgres_server):
    store = JobStore(postgres_server.new_database())
    changed, queued = [], threading.Event()
    stop = store.listen(changed.append, queued.set)
    try:
        deadline = time.monotonic() + READY_WITHIN
        while not queued.is_set() and time.monotonic() < deadline:  # listening (it says so once)
            time.sleep(0.01)
        queued.clear()
        job_id = store.create(b"{}")
        assert queued.wait(READY_WITHIN)
        assert store.claim().id == job_id
        store.report(job_id, Report("planning", 1, 2, 10, 0.45))
        store.finish(job_id, "succeeded", b"")
        while len(changed) < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert changed == [job_id] * 3  # claimed, a task done, finished
    finally:
        stop()
        store.close()


def test_two_service_processes_on_one_postgresql_share_jobs(postgres_server):
    """One: created on A, run by A. Two: created on A while A's one job slot is busy, run and
    read on B. Then A is killed (SIGKILL) while it runs the first: B requeues it (its
    heartbeat stops) and plans it to the end. Each lasts by its steps (the step pause)."""
    env = {"TANDEM_JOBS_DB": postgres_server.new_database(), "TANDEM_TEST_STEP_PAUSE": "0.003",
           "TANDEM_JOB_DEADLINE": "600"}
    with LiveServer(**env) as a:
        first = httpx.post(a.url + "/v1/jobs", json=long_plan(), timeout=60).json()["id"]
        _wait(a.url, first, ("running",), timeout=300)  # A is the only process: A runs it
        with LiveServer(**env) as b:
            second = httpx.post(a.url + "/v1/jobs", json=example("square_two_ur5"), timeout=60).json()["id"]
            done = _wait(b.url, second, timeout=300)
            assert done["status"] == "succeeded" and done["result"]["points"]
            assert _wait(b.url, first, ("running",), timeout=300)["status"] == "running"  # still on A
            a.process.send_signal(signal.SIGKILL)
            a.process.wait(timeout=30)
            finished = _wait(b.url, first, timeout=300)
            assert finished["status"] == "succeeded", json.dumps(finished)[:400]
            events = [e for e in _stream_statuses(b.url, first)]
            assert events.count(("queued", "queued")) == 1 and events[-1] == ("succeeded", "done")


def _stream_statuses(url: str, job_id: str) -> list[tuple[str, str]]:
    """The (status, stage) of each recorded event of the job, from its event stream."""
    statuses, event, last_id = [], None, None
    with httpx.stream("GET", f"{url}/v1/jobs/{job_id}/events", timeout=60) as stream:
        for line in stream.iter_lines():
            if line.startswith("event: "):
                event = line[len("event: "):]
            elif line.startswith("id: "):
                last_id = line
            elif line.startswith("data: ") and event == "progress" and last_id:
                data = json.loads(line[len("data: "):])
                statuses.append((data["status"], data["stage"]))
                last_id = None
    return statuses
