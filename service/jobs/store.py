"""Jobs and their results in SQLite, through SQLAlchemy Core (the one place that knows the
table). Every server process may open the same file: a job is claimed by one atomic UPDATE,
its progress and heartbeat are written by the process that runs it, and readers (GET, the
event stream) see them whichever process they reach. Each change of a job's status, stage or
tasks done is also recorded in `job_events`, in the transaction that makes it: the event
stream sends those, so none is lost between two of its reads.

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
    ColumnElement,
    Float,
    Integer,
    LargeBinary,
    MetaData,
    Select,
    String,
    Table,
    Text,
    create_engine,
    delete,
    event,
    func,
    insert,
    literal,
    or_,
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
# One row per change of a job's (status, stage, tasks_done), numbered in the order written
# (AUTOINCREMENT: a number is never reused, even after its job is pruned).
job_events = Table(
    "job_events",
    metadata,
    Column("number", Integer, primary_key=True, autoincrement=True),
    Column("job_id", String(32), nullable=False, index=True),
    Column("status", String(16), nullable=False),
    Column("stage", String(16), nullable=False),
    Column("tasks_done", Integer, nullable=False),
    Column("task_count", Integer, nullable=False),
    Column("steps", Integer, nullable=False),
    Column("progress", Float, nullable=False),
    sqlite_autoincrement=True,
)
EVENT_FIELDS = ("status", "stage", "tasks_done", "task_count", "steps", "progress")
EVENTS_PAGE = 1000  # events read at most per call of JobStore.events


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
class JobEvent:
    """A recorded change of a job: its number (increasing in the order written) and the
    job's progress fields then."""

    number: int
    status: str
    stage: str
    tasks_done: int
    task_count: int
    steps: int
    progress: float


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


def _record(db, *where: ColumnElement[bool]) -> None:
    """An event for each job matching where, with its stored fields (call it in the
    transaction that changed them)."""
    db.execute(
        insert(job_events).from_select(
            ["job_id", *EVENT_FIELDS],
            select(jobs.c.id, *(jobs.c[name] for name in EVENT_FIELDS)).where(*where),
        )
    )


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
        too_old = select(jobs.c.id).where(finished, jobs.c.finished < time.time() - self.max_age)
        self._delete(db, too_old)
        excess = (
            db.execute(select(func.count()).select_from(jobs)).scalar_one()
            - self.max_jobs
            + room_for
        )
        if excess > 0:
            oldest = (
                select(jobs.c.id)
                .where(finished)
                .order_by(jobs.c.finished, jobs.c.id)  # the same rows for both deletes
                .limit(excess)
            )
            self._delete(db, oldest)

    @staticmethod
    def _delete(db, ids: Select) -> None:
        """The jobs whose ids the select gives, with their events (one transaction: the
        select gives the same ids twice)."""
        db.execute(delete(job_events).where(job_events.c.job_id.in_(ids.scalar_subquery())))
        db.execute(delete(jobs).where(jobs.c.id.in_(ids.scalar_subquery())))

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

    def events(self, job_id: str, after: int = 0) -> list[JobEvent]:
        """The job's events numbered above after, in order: at most EVENTS_PAGE of them (ask
        again from the last one's number for more)."""
        query = (
            select(job_events.c.number, *(job_events.c[name] for name in EVENT_FIELDS))
            .where(job_events.c.job_id == job_id, job_events.c.number > after)
            .order_by(job_events.c.number)
            .limit(EVENTS_PAGE)
        )
        with self._lock, self.engine.connect() as db:
            rows = db.execute(query).all()
        return [JobEvent(**row._mapping) for row in rows]

    def request(self, job_id: str) -> bytes | None:
        with self._lock, self.engine.connect() as db:
            blob = db.execute(select(jobs.c.request).where(jobs.c.id == job_id)).scalar()
        return None if blob is None else zlib.decompress(blob)

    def result(self, job_id: str) -> bytes | None:
        """The stored trajectory JSON, decompressed."""
        with self._lock, self.engine.connect() as db:
            blob = db.execute(select(jobs.c.result).where(jobs.c.id == job_id)).scalar()
        return None if blob is None else zlib.decompress(blob)

    def result_size(self, job_id: str) -> int | None:
        """The stored (compressed) result's length in bytes; None without one."""
        with self._lock, self.engine.connect() as db:
            query = select(func.length(jobs.c.result)).where(jobs.c.id == job_id)
            return db.execute(query).scalar()

    def result_slice(self, job_id: str, start: int, size: int) -> bytes:
        """`size` bytes of the stored (compressed) result from `start`: a reader holds one
        slice at a time, whatever the result's size."""
        with self._lock, self.engine.connect() as db:
            piece = func.substr(jobs.c.result, start + 1, size)  # SQL counts from 1
            return bytes(db.execute(select(piece).where(jobs.c.id == job_id)).scalar() or b"")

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
            if row is not None:
                _record(db, jobs.c.id == row.id)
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
            if report is not None:  # a new task or stage (not a heartbeat, not steps only)
                self._record_report(db, job_id, report)
            cancel = db.execute(
                update(jobs)
                .where(jobs.c.id == job_id, jobs.c.owner == self.owner)
                .values(**values)
                .returning(jobs.c.cancel_requested)
            ).scalar()
        return cancel is None or bool(cancel)  # gone (pruned, requeued elsewhere): stop

    def _record_report(self, db, job_id: str, report: Report) -> None:
        """An event with the report's fields if its stage or tasks done differ from the
        stored ones (written before the update, which then stores them)."""
        reported = {name: getattr(report, name) for name in EVENT_FIELDS if name != "status"}
        changed = or_(jobs.c.stage != report.stage, jobs.c.tasks_done != report.tasks_done)
        db.execute(
            insert(job_events).from_select(
                ["job_id", "status", *reported],
                select(
                    jobs.c.id, jobs.c.status, *(literal(value) for value in reported.values())
                ).where(jobs.c.id == job_id, jobs.c.owner == self.owner, changed),
            )
        )

    def finish(
        self, job_id: str, status: str, result: bytes | None = None, problem: str | None = None
    ) -> None:
        """result: the trajectory JSON, already compressed (the worker does it)."""
        with self._lock, self.engine.begin() as db:
            finished = db.execute(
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
            ).rowcount
            if finished:
                _record(db, jobs.c.id == job_id)

    def cancel(self, job_id: str) -> JobState | None:
        """A queued job is cancelled now; a running one is flagged for the process running
        it; a finished one is left as it is."""
        with self._lock, self.engine.begin() as db:
            cancelled = db.execute(
                update(jobs)
                .where(jobs.c.id == job_id, jobs.c.status == "queued")
                .values(status="cancelled", stage="done", finished=time.time())
            ).rowcount
            if cancelled:
                _record(db, jobs.c.id == job_id)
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
            cancel = (
                update(jobs)
                .where(*running, jobs.c.cancel_requested)
                .values(status="cancelled", stage="done", finished=time.time())
            )
            cancelled = db.execute(cancel.returning(jobs.c.id)).scalars().all()
            back = (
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
            )
            moved = db.execute(back.returning(jobs.c.id)).scalars().all()
            if cancelled or moved:  # the jobs just cancelled or queued again
                _record(db, jobs.c.id.in_([*cancelled, *moved]))
        return len(moved)

    def close(self) -> None:
        self.engine.dispose()
