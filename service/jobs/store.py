"""Jobs and their results in the store (SQLite, or PostgreSQL shared by replicas), through
SQLAlchemy Core (the one place that reads and writes the tables). Every server process may
open the same store: a job is claimed atomically (one UPDATE; on PostgreSQL its row taken
FOR UPDATE SKIP LOCKED), its progress and heartbeat are written by the process that runs it,
and readers (GET, the event stream) see them whichever process they reach. Each change of a
job's status, stage or tasks done is also recorded in `job_events`, in the transaction that
makes it: the event stream sends those, so none is lost between two of its reads. On
PostgreSQL each such change is also announced (NOTIFY), which wakes the streams at once.

A job belongs to the key that created it (its id, `Caller`): another key neither sees nor
cancels it, an admin key sees all. The store is bounded in jobs and in bytes, in all and per
key; finished jobs make room, oldest first.

Requests and results are stored zlib-compressed: trajectory JSON is mostly digits."""

from __future__ import annotations

import logging
import os
import threading
import time
import uuid
import zlib
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass

from sqlalchemy import (
    ColumnElement,
    Select,
    and_,
    delete,
    func,
    insert,
    literal,
    or_,
    select,
    text,
    true,
    update,
)

from . import COMPRESSION
from .database import is_postgresql, migrate, open_engine, store_url
from .tables import EVENT_FIELDS, STATE_COLUMNS, job_events, jobs

FINISHED = ("succeeded", "failed", "cancelled")
EVENTS_PAGE = 1000  # events read at most per call of JobStore.events
LIST_PAGE = 100  # jobs listed at most per page
CREATE_LOCK = 7_301_948  # PostgreSQL advisory lock: one creation at a time (the budgets hold)
JOBS_CHANNEL = "tandem_jobs"  # NOTIFY payload: a job id whose state changed
QUEUE_CHANNEL = "tandem_queue"  # NOTIFY: a job was queued
log = logging.getLogger("tandem.jobs")


@dataclass(frozen=True)
class Caller:
    """Who asks: the id of the key the request carried (None: the service has no keys), and
    whether it is an admin key (which sees every job)."""

    key_id: str | None = None
    admin: bool = False

    def owns(self) -> ColumnElement[bool]:
        """The jobs this caller may see."""
        if self.admin:
            return true()
        return of_key(self.key_id)


def of_key(key_id: str | None) -> ColumnElement[bool]:
    """The jobs made with this key (None: without keys)."""
    return jobs.c.key_id.is_(None) if key_id is None else jobs.c.key_id == key_id


ANYONE = Caller(admin=True)  # the service's own reads (the runner, tests)


@dataclass(frozen=True)
class StoreLimits:
    """TANDEM_JOBS_MAX, _MAX_AGE, _MAX_BYTES, _PER_KEY, _BYTES_PER_KEY."""

    max_jobs: int = 1000
    max_age: float = 7 * 24 * 3600.0
    max_bytes: int = 1 << 30
    key_jobs: int = 100  # queued or running jobs of one key
    key_bytes: int = 256 << 20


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
    """The store cannot take the job: every stored job, or every stored byte of its budget, is
    queued or running, and no finished one can make room (503)."""


class QuotaExceeded(RuntimeError):
    """The caller's key holds its quota of queued and running jobs, or of stored bytes (429)."""


def _record(db, *where: ColumnElement[bool]) -> None:
    """An event for each job matching where, with its stored fields (call it in the
    transaction that changed them)."""
    db.execute(
        insert(job_events).from_select(
            ["job_id", *EVENT_FIELDS],
            select(jobs.c.id, *(jobs.c[name] for name in EVENT_FIELDS)).where(*where),
        )
    )


def _state(row) -> JobState:
    fields = row._mapping
    return JobState(**{name: fields[name] for name in JobState.__dataclass_fields__})


CURSOR = r"^[0-9]{1,12}(\.[0-9]{1,20})?_[0-9a-f]{32}$"  # <created>_<id>: a place in the order


def _cursor(state: JobState) -> str:
    return f"{state.created!r}_{state.id}"


def read_cursor(cursor: str) -> tuple[float, str]:
    """A listing's cursor (CURSOR) as (created, id): the place after which the next page
    starts, whether or not that job is still stored."""
    created, _, job_id = cursor.partition("_")
    return float(created), job_id


class JobStore:
    def __init__(self, target: str, limits: StoreLimits = StoreLimits()):
        """target: TANDEM_JOBS_DB (a SQLite file, ':memory:', or a SQLAlchemy URL)."""
        self.limits = limits
        self.engine = open_engine(store_url(target))
        self.postgresql = is_postgresql(self.engine)
        # SQLite: one operation at a time in this process (':memory:' is one shared
        # connection; other processes are SQLite's to order). PostgreSQL orders them itself.
        self._lock = nullcontext() if self.postgresql else threading.Lock()
        migrate(self.engine)
        self.owner = f"{os.uname().nodename}:{os.getpid()}:{uuid.uuid4().hex[:8]}"

    def _notify(self, db, channel: str, payload: str = "") -> None:
        """Announced when the transaction commits (PostgreSQL; SQLite's readers poll)."""
        if self.postgresql:
            db.execute(select(func.pg_notify(channel, payload)))

    def create(self, request: bytes, caller: Caller = Caller()) -> str:
        """A queued job for the raw request body, the caller's; QuotaExceeded or JobStoreFull
        when retention cannot make room within the caller's or the store's budget."""
        job_id = uuid.uuid4().hex
        blob = zlib.compress(request, COMPRESSION)
        with self._lock, self.engine.begin() as db:
            if self.postgresql:  # creations one at a time: the counts below stay true
                db.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": CREATE_LOCK})
            self._make_room(db, caller, len(blob))
            db.execute(
                insert(jobs).values(
                    id=job_id,
                    status="queued",
                    created=time.time(),
                    request=blob,
                    key_id=caller.key_id,
                    stored_bytes=len(blob),
                )
            )
            self._notify(db, QUEUE_CHANNEL)
        return job_id

    def _make_room(self, db, caller: Caller, size: int) -> None:
        """Retention (self._prune), then room for one more job of `size` bytes: in the
        caller's quota (its own finished jobs go first) and in the store's budget."""
        limits, own = self.limits, of_key(caller.key_id)
        self._prune(db, room_for=1, room_bytes=size)
        self._prune_bytes(db, limits.key_bytes, size, own)
        held = db.execute(
            select(func.count(), func.coalesce(func.sum(jobs.c.stored_bytes), 0)).where(
                own, jobs.c.status.not_in(FINISHED)
            )
        ).one()
        if held[0] >= limits.key_jobs:
            raise QuotaExceeded(
                f"this key has {held[0]} jobs queued or running; its quota is {limits.key_jobs} "
                "(TANDEM_JOBS_PER_KEY)"
            )
        kept = db.execute(
            select(func.coalesce(func.sum(jobs.c.stored_bytes), 0)).where(own)
        ).scalar_one()
        if kept + size > limits.key_bytes:
            raise QuotaExceeded(
                f"this key's queued and running jobs hold {held[1]} bytes; with this one "
                f"({size} bytes compressed) they pass its quota of {limits.key_bytes} "
                "(TANDEM_JOBS_BYTES_PER_KEY)"
            )
        count, stored = db.execute(
            select(func.count(), func.coalesce(func.sum(jobs.c.stored_bytes), 0))
        ).one()
        if count >= limits.max_jobs:
            raise JobStoreFull(f"{count} jobs queued or running (TANDEM_JOBS_MAX)")
        if stored + size > limits.max_bytes:
            raise JobStoreFull(
                f"the queued and running jobs hold {stored} bytes; with this one ({size} "
                f"bytes) they pass the store's budget of {limits.max_bytes} "
                "(TANDEM_JOBS_MAX_BYTES)"
            )

    def _prune(self, db, room_for: int = 0, room_bytes: int = 0) -> None:
        """Retention: finished jobs older than max_age go, then the oldest finished ones
        until at most max_jobs - room_for are left, holding at most max_bytes - room_bytes."""
        limits, finished = self.limits, jobs.c.status.in_(FINISHED)
        too_old = select(jobs.c.id).where(finished, jobs.c.finished < time.time() - limits.max_age)
        self._delete(db, too_old)
        excess = (
            db.execute(select(func.count()).select_from(jobs)).scalar_one()
            - limits.max_jobs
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
        self._prune_bytes(db, limits.max_bytes, room_bytes)

    def _prune_bytes(self, db, budget: int, room: int, *where: ColumnElement[bool]) -> None:
        """The oldest finished jobs (among those matching where) go until those matching
        where hold at most budget - room bytes."""
        finished = jobs.c.status.in_(FINISHED)
        unfinished = db.execute(
            select(func.coalesce(func.sum(jobs.c.stored_bytes), 0)).where(~finished, *where)
        ).scalar_one()
        allowance = budget - room - unfinished
        newer = func.sum(jobs.c.stored_bytes).over(
            order_by=(jobs.c.finished.desc(), jobs.c.id.desc())
        )  # the bytes of each finished job and of those finished after it
        ranked = select(jobs.c.id, newer.label("kept")).where(finished, *where).subquery()
        self._delete(db, select(ranked.c.id).where(ranked.c.kept > allowance))

    @staticmethod
    def _delete(db, ids: Select) -> None:
        """The jobs whose ids the select gives, with their events (one transaction: the
        select gives the same ids twice)."""
        db.execute(delete(job_events).where(job_events.c.job_id.in_(ids.scalar_subquery())))
        db.execute(delete(jobs).where(jobs.c.id.in_(ids.scalar_subquery())))

    def prune(self) -> None:
        with self._lock, self.engine.begin() as db:
            self._prune(db)

    def state(self, job_id: str, caller: Caller = ANYONE) -> JobState | None:
        """The job's state; None when there is none, or it is not the caller's."""
        query = select(*STATE_COLUMNS).where(jobs.c.id == job_id, caller.owns())
        with self._lock, self.engine.connect() as db:
            row = db.execute(query).one_or_none()
        return None if row is None else _state(row)

    def listed(
        self, caller: Caller, after: tuple[float, str] | None = None, limit: int = LIST_PAGE
    ) -> tuple[list[JobState], str | None]:
        """The caller's jobs, newest first, from after the cursor's job: at most `limit`, and
        the cursor of the next page (None: this is the last)."""
        query = select(*STATE_COLUMNS).where(caller.owns())
        if after is not None:
            created, job_id = after
            query = query.where(
                or_(jobs.c.created < created, and_(jobs.c.created == created, jobs.c.id < job_id))
            )
        query = query.order_by(jobs.c.created.desc(), jobs.c.id.desc()).limit(limit + 1)
        with self._lock, self.engine.connect() as db:
            states = [_state(row) for row in db.execute(query)]
        more = len(states) > limit
        return states[:limit], _cursor(states[limit - 1]) if more else None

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

    def request(self, job_id: str, caller: Caller = ANYONE) -> bytes | None:
        query = select(jobs.c.request).where(jobs.c.id == job_id, caller.owns())
        with self._lock, self.engine.connect() as db:
            blob = db.execute(query).scalar()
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
            .with_for_update(skip_locked=True)  # PostgreSQL: another process takes the next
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
                self._notify(db, JOBS_CHANNEL, row.id)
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
                if self.postgresql:  # the job's events numbered in the order they commit
                    db.execute(select(jobs.c.id).where(jobs.c.id == job_id).with_for_update())
                if self._record_report(db, job_id, report):
                    self._notify(db, JOBS_CHANNEL, job_id)
            cancel = db.execute(
                update(jobs)
                .where(jobs.c.id == job_id, jobs.c.owner == self.owner)
                .values(**values)
                .returning(jobs.c.cancel_requested)
            ).scalar()
        return cancel is None or bool(cancel)  # gone (pruned, requeued elsewhere): stop

    def _record_report(self, db, job_id: str, report: Report) -> bool:
        """An event with the report's fields if its stage or tasks done differ from the
        stored ones (written before the update, which then stores them); True if written."""
        reported = {name: getattr(report, name) for name in EVENT_FIELDS if name != "status"}
        changed = or_(jobs.c.stage != report.stage, jobs.c.tasks_done != report.tasks_done)
        written = db.execute(
            insert(job_events).from_select(
                ["job_id", "status", *reported],
                select(
                    jobs.c.id, jobs.c.status, *(literal(value) for value in reported.values())
                ).where(jobs.c.id == job_id, jobs.c.owner == self.owner, changed),
            )
        )
        return bool(written.rowcount)

    def finish(
        self, job_id: str, status: str, result: bytes | None = None, problem: str | None = None
    ) -> None:
        """result: the trajectory JSON, already compressed (the worker does it). Older
        finished jobs (of its key, then of the store) make room for it."""
        held = func.length(jobs.c.request) + (len(result) if result else 0)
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
                    stored_bytes=held,
                )
                .returning(jobs.c.key_id)
            ).one_or_none()
            if finished:
                _record(db, jobs.c.id == job_id)
                self._notify(db, JOBS_CHANNEL, job_id)
                others = jobs.c.id != job_id  # the job just finished stays, whatever its size
                own = of_key(finished.key_id)
                self._prune_bytes(db, self.limits.key_bytes, 0, own, others)
                self._prune_bytes(db, self.limits.max_bytes, 0, others)

    def cancel(self, job_id: str, caller: Caller = ANYONE) -> JobState | None:
        """A queued job is cancelled now; a running one is flagged for the process running
        it; a finished one is left as it is. None when the job is not the caller's."""
        mine = (jobs.c.id == job_id, caller.owns())
        with self._lock, self.engine.begin() as db:
            cancelled = db.execute(
                update(jobs)
                .where(*mine, jobs.c.status == "queued")
                .values(status="cancelled", stage="done", finished=time.time())
            ).rowcount
            if cancelled:
                _record(db, jobs.c.id == job_id)
                self._notify(db, JOBS_CHANNEL, job_id)
            db.execute(
                update(jobs).where(*mine, jobs.c.status == "running").values(cancel_requested=True)
            )
        return self.state(job_id, caller)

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
                for job_id in (*cancelled, *moved):
                    self._notify(db, JOBS_CHANNEL, job_id)
            if moved:
                self._notify(db, QUEUE_CHANNEL)
        return len(moved)

    def close(self) -> None:
        self.engine.dispose()

    def listen(
        self, on_job: Callable[[str], None], on_queued: Callable[[], None]
    ) -> Callable[[], None] | None:
        """PostgreSQL: a thread LISTENing for the store's announcements, calling on_job(job
        id) for a job that changed and on_queued() for a job queued (also after each
        reconnection: what came meanwhile); returns what stops it. None on SQLite."""
        if not self.postgresql:
            return None
        stopped = threading.Event()
        thread = threading.Thread(
            target=self._listen, args=(stopped, on_job, on_queued), daemon=True, name="listen"
        )
        thread.start()
        return stopped.set

    def _listen(self, stopped: threading.Event, on_job, on_queued) -> None:
        import psycopg

        conninfo = self.engine.url.set(drivername="postgresql").render_as_string(False)
        while not stopped.is_set():
            try:
                with psycopg.connect(conninfo, autocommit=True, connect_timeout=10) as connection:
                    connection.execute(f"LISTEN {JOBS_CHANNEL}")
                    connection.execute(f"LISTEN {QUEUE_CHANNEL}")
                    on_queued()
                    while not stopped.is_set():
                        for note in connection.notifies(timeout=1.0):
                            if note.channel == JOBS_CHANNEL:
                                on_job(note.payload)
                            else:
                                on_queued()
            except psycopg.Error as error:
                if stopped.is_set():
                    return
                log.warning("the store's announcements are lost for now: %s", error)
                stopped.wait(1.0)
