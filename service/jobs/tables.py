"""The job store's tables (SQLAlchemy Core): what the code reads and writes. The migrations
(migrations/versions) build the same tables step by step; tests/test_jobs_store.py checks
that the two agree on SQLite and PostgreSQL."""

from __future__ import annotations

from sqlalchemy import (
    Boolean,
    Column,
    Float,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Table,
    Text,
)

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
    Column("owner", String(128)),  # the process running the job
    Column("cancel_requested", Boolean, nullable=False, default=False),
    Column("stage", String(16), nullable=False, default="queued"),
    Column("tasks_done", Integer, nullable=False, default=0),
    Column("task_count", Integer, nullable=False, default=0),
    Column("steps", Integer, nullable=False, default=0),
    Column("progress", Float, nullable=False, default=0.0),
    Column("request", LargeBinary, nullable=False),
    Column("result", LargeBinary),
    Column("problem", Text),
    # The id of the key that created the job (never the key; None: no keys are set).
    Column("key_id", String(32)),
    # Bytes the job holds in the store: its compressed request and result.
    Column("stored_bytes", Integer, nullable=False, server_default="0"),
    Index("ix_jobs_key_id_created", "key_id", "created"),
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
