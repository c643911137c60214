"""Jobs and their results in SQLite, through SQLAlchemy Core (the one place that knows the
table). Every server process may open the same file: a job is claimed by one atomic UPDATE,
its progress and heartbeat are written by the process that runs it, and readers (GET, the
event stream) see them whichever process they reach.

Requests and results are stored zlib-compressed: trajectory JSON is mostly digits."""

from __future__ import annotations

import os
import threading
import time
import uuid
import zlib
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import (
    Boolean,
    Column,
    Float,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Table,
    Text,
    create_engine,
    delete,
    event,
    func,
    insert,
    select,
    update,
)
from sqlalchemy.engine import Engine
from sqlalchemy.pool import StaticPool

from . import COMPRESSION

FINISHED = ("succeeded", "failed", "cancelled")

metadata = MetaData()
jobs = Table(
    "jobs",
    metadata,
    Column("id", String(32), primary_key=True),
    Column("status", String(16), nullable=False, index=True),
    Column("created", Float, nullable=False, index=True),
    Column("started", Float),
    Column("finished", Float),
    Column("heartbeat", Float),
    Column("owner", String(128)),
    Column("cancel_requested", Boolean, nullable=False, default=False),
    Column("stage", String(16), nullable=False, default="queued"),
    Column("tasks_done", Integer, nullable=False, default=0),
    Column("task_count", Integer, nullable=False, default=0),
    Column("steps", Integer, nullable=False, default=0),
    Column("progress", Float, nullable=False, default=0.0),
    Column("request", LargeBinary, nullable=False),
    Column("result", LargeBinary),
    Column("problem", Text),
)
# What GET and the event stream read: everything but the two blobs.
STATE_COLUMNS = [c for c in jobs.c if c.name not in ("request", "result")]


@dataclass(frozen=True)
class JobState:
    id: str
    status: str
    created: float
    started: float | None
    finished: float | None
    stage: str
    tasks_done: int
    task_count: int
    steps: int
    progress: float
    problem: str | None

    @property
    def done(self) -> bool:
        return self.status in FINISHED


@dataclass(frozen=True)
class Claimed:
    id: str
    request: bytes


@dataclass(frozen=True)
class Report:
    stage: str
    tasks_done: int
    task_count: int
    steps: int
    progress: float


class JobStoreFull(RuntimeError):
    """Every stored job is queued or running: no finished one can make room."""


def _engine(path: str) -> Engine:
    if path == ":memory:":  # one connection shared by every thread (tests)
        engine = create_engine(
            "sqlite://", poolclass=StaticPool, connect_args={"check_same_thread": False}
        )
    else:
        Path(path).expanduser().parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(f"sqlite:///{Path(path).expanduser()}")

    @event.listens_for(engine, "connect")
    def _pragmas(connection, _record) -> None:
        cursor = connection.cursor()
        cursor.execute("PRAGMA busy_timeout = 5000")  # several processes may write
        if path != ":memory:":
            cursor.execute("PRAGMA journal_mode = WAL")  # readers never wait for the writer
            cursor.execute("PRAGMA synchronous = NORMAL")
        cursor.close()

    return engine


class JobStore:
    def __init__(self, path: str, max_jobs: int, max_age: float):
        self.path, self.max_jobs, self.max_age = path, max_jobs, max_age
        self.engine = _engine(path)
        # One operation at a time in this process (':memory:' is one shared connection;
        # other processes are SQLite's to order).
        self._lock = threading.Lock()
        metadata.create_all(self.engine)
        self.owner = f"{os.uname().nodename}:{os.getpid()}:{uuid.uuid4().hex[:8]}"

    def create(self, request: bytes) -> str:
        """A queued job for the raw request body; JobStoreFull when retention cannot make
        room."""
        job_id = uuid.uuid4().hex
        with self._lock, self.engine.begin() as db:
            self._prune(db, room_for=1)
            stored = db.execute(select(func.count()).select_from(jobs)).scalar_one()
            if stored >= self.max_jobs:
                raise JobStoreFull(f"{stored} jobs queued or running (TANDEM_JOBS_MAX)")
            db.execute(
                insert(jobs).values(
                    id=job_id,
                    status="queued",
                    created=time.time(),
                    request=zlib.compress(request, COMPRESSION),
                )
            )
        return job_id

    def _prune(self, db, room_for: int = 0) -> None:
        """Retention: finished jobs older than max_age go, then the oldest finished ones
        until max_jobs - room_for are left."""
        finished = jobs.c.status.in_(FINISHED)
        db.execute(delete(jobs).where(finished, jobs.c.finished < time.time() - self.max_age))
        excess = (
            db.execute(select(func.count()).select_from(jobs)).scalar_one()
            - self.max_jobs
            + room_for
        )
        if excess > 0:
            oldest = select(jobs.c.id).where(finished).order_by(jobs.c.finished).limit(excess)
            db.execute(delete(jobs).where(jobs.c.id.in_(oldest.scalar_subquery())))

    def prune(self) -> None:
        with self._lock, self.engine.begin() as db:
            self._prune(db)

    def state(self, job_id: str) -> JobState | None:
        with self._lock, self.engine.connect() as db:
            row = db.execute(select(*STATE_COLUMNS).where(jobs.c.id == job_id)).one_or_none()
        if row is None:
            return None
        fields = row._mapping
        return JobState(**{name: fields[name] for name in JobState.__dataclass_fields__})

    def request(self, job_id: str) -> bytes | None:
        with self._lock, self.engine.connect() as db:
            blob = db.execute(select(jobs.c.request).where(jobs.c.id == job_id)).scalar()
        return None if blob is None else zlib.decompress(blob)

    def result(self, job_id: str) -> bytes | None:
        """The stored trajectory JSON, decompressed."""
        with self._lock, self.engine.connect() as db:
            blob = db.execute(select(jobs.c.result).where(jobs.c.id == job_id)).scalar()
        return None if blob is None else zlib.decompress(blob)

    def claim(self) -> Claimed | None:
        """The oldest queued job, now running here (one atomic UPDATE: no other process
        gets it)."""
        now = time.time()
        oldest = (
            select(jobs.c.id)
            .where(jobs.c.status == "queued")
            .order_by(jobs.c.created)
            .limit(1)
            .scalar_subquery()
        )
        with self._lock, self.engine.begin() as db:
            row = db.execute(
                update(jobs)
                .where(jobs.c.id == oldest, jobs.c.status == "queued")
                .values(
                    status="running", stage="planning", owner=self.owner, started=now, heartbeat=now
                )
                .returning(jobs.c.id, jobs.c.request)
            ).one_or_none()
        return None if row is None else Claimed(row.id, zlib.decompress(row.request))

    def report(self, job_id: str, report: Report | None) -> bool:
        """Progress (or only a heartbeat) from the process running the job; True when the job
        is to be cancelled."""
        values: dict = {"heartbeat": time.time()}
        if report is not None:
            values.update(
                stage=report.stage,
                tasks_done=report.tasks_done,
                task_count=report.task_count,
                steps=report.steps,
                progress=report.progress,
            )
        with self._lock, self.engine.begin() as db:
            cancel = db.execute(
                update(jobs)
                .where(jobs.c.id == job_id, jobs.c.owner == self.owner)
                .values(**values)
                .returning(jobs.c.cancel_requested)
            ).scalar()
        return cancel is None or bool(cancel)  # gone (pruned, requeued elsewhere): stop

    def finish(
        self, job_id: str, status: str, result: bytes | None = None, problem: str | None = None
    ) -> None:
        """result: the trajectory JSON, already compressed (the worker does it)."""
        with self._lock, self.engine.begin() as db:
            db.execute(
                update(jobs)
                .where(jobs.c.id == job_id, jobs.c.owner == self.owner)
                .values(
                    status=status,
                    stage="done",
                    progress=1.0 if status == "succeeded" else jobs.c.progress,
                    finished=time.time(),
                    result=result,
                    problem=problem,
                )
            )

    def cancel(self, job_id: str) -> JobState | None:
        """A queued job is cancelled now; a running one is flagged for the process running
        it; a finished one is left as it is."""
        with self._lock, self.engine.begin() as db:
            db.execute(
                update(jobs)
                .where(jobs.c.id == job_id, jobs.c.status == "queued")
                .values(status="cancelled", stage="done", finished=time.time())
            )
            db.execute(
                update(jobs)
                .where(jobs.c.id == job_id, jobs.c.status == "running")
                .values(cancel_requested=True)
            )
        return self.state(job_id)

    def requeue(self, stale_after: float | None = None) -> int:
        """Running jobs back in the queue: this process's own (stale_after None, at shutdown),
        or anyone's whose heartbeat is older than stale_after s (a process that died). A job
        flagged for cancelling is cancelled instead."""
        if stale_after is None:
            running = (jobs.c.status == "running", jobs.c.owner == self.owner)
        else:
            running = (jobs.c.status == "running", jobs.c.heartbeat < time.time() - stale_after)
        with self._lock, self.engine.begin() as db:
            db.execute(
                update(jobs)
                .where(*running, jobs.c.cancel_requested)
                .values(status="cancelled", stage="done", finished=time.time())
            )
            moved = db.execute(
                update(jobs)
                .where(*running)
                .values(
                    status="queued",
                    stage="queued",
                    owner=None,
                    started=None,
                    heartbeat=None,
                    tasks_done=0,
                    steps=0,
                    progress=0.0,
                )
            ).rowcount
        return moved

    def close(self) -> None:
        self.engine.dispose()
