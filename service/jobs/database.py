"""Where the job store lives (TANDEM_JOBS_DB) and bringing its tables up to date.

A file name is a SQLite file (the embedded default); a URL is taken as SQLAlchemy writes
it: `sqlite:///path` or `postgresql+psycopg://user:password@host/database`, which several
server processes and replicas share. At every start the tables are migrated (Alembic,
service/jobs/migrations) under a lock, so that processes starting together migrate once."""

from __future__ import annotations

import fcntl
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import create_engine, event, inspect, text
from sqlalchemy.engine import URL, Connection, Engine, make_url
from sqlalchemy.exc import ArgumentError
from sqlalchemy.pool import StaticPool

MIGRATIONS = Path(__file__).with_name("migrations")
FIRST_REVISION = "0001"  # the tables as stores made before the migrations kept them
HEAD_REVISION = "0002"  # the newest migration's (tests/test_jobs_store.py checks it is)
MIGRATION_LOCK = 7_301_947  # PostgreSQL advisory lock held while migrating
BUSY_TIMEOUT_MS = 5000  # SQLite: how long a writer waits for another process's


def store_url(target: str) -> URL:
    """TANDEM_JOBS_DB as a SQLAlchemy URL; ValueError saying what is accepted."""
    if target == ":memory:":
        return make_url("sqlite://")
    if "://" not in target:
        return URL.create("sqlite", database=str(Path(target).expanduser()))
    try:
        url = make_url(target)
    except ArgumentError:
        raise ValueError("not a SQLAlchemy URL") from None
    if url.get_backend_name() == "postgresql":
        if url.drivername == "postgresql":
            url = url.set(drivername="postgresql+psycopg")  # the driver installed
        if url.get_driver_name() != "psycopg":
            raise ValueError("PostgreSQL is reached through psycopg: postgresql+psycopg://")
        return url
    if url.get_backend_name() != "sqlite":
        raise ValueError("the store is SQLite (a file, sqlite:///) or postgresql+psycopg://")
    return url


def is_postgresql(engine: Engine) -> bool:
    return engine.dialect.name == "postgresql"


def open_engine(url: URL) -> Engine:
    if url.get_backend_name() == "postgresql":
        # pre_ping: a connection the server dropped (a restart, a failover) is replaced.
        return create_engine(url, pool_pre_ping=True, pool_size=4, max_overflow=8)
    database = url.database or ":memory:"
    memory = database == ":memory:"
    if memory:  # one connection shared by every thread (tests)
        engine = create_engine(url, poolclass=StaticPool, connect_args={"check_same_thread": False})
    else:
        Path(database).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url)

    @event.listens_for(engine, "connect")
    def _pragmas(connection, _record) -> None:
        cursor = connection.cursor()
        cursor.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")  # several processes write
        if not memory:
            cursor.execute("PRAGMA journal_mode = WAL")  # readers never wait for the writer
            cursor.execute("PRAGMA synchronous = NORMAL")
        cursor.close()

    return engine


@contextmanager
def _migration_lock(engine: Engine, connection: Connection):
    """One process migrates at a time: an advisory lock (PostgreSQL) or a lock file beside
    the SQLite file."""
    if is_postgresql(engine):
        connection.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": MIGRATION_LOCK})
        yield
        return
    database = engine.url.database
    if not database or database == ":memory:":
        yield
        return
    with open(f"{database}.migrating", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _revision(engine: Engine) -> str | None:
    """The store's revision, as Alembic recorded it (None: none recorded)."""
    with engine.connect() as connection:
        if not inspect(connection).has_table("alembic_version"):
            return None
        return connection.execute(text("SELECT version_num FROM alembic_version")).scalar()


def migrate(engine: Engine) -> None:
    """The tables at the newest revision: created in a new store, migrated in an older one
    (a store from before the migrations is taken as their first revision). A store already
    at the newest costs one query (Alembic is imported only to migrate)."""
    if _revision(engine) == HEAD_REVISION:
        return
    from alembic import command
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    with engine.begin() as connection, _migration_lock(engine, connection):
        config.attributes["connection"] = connection
        tables = set(inspect(connection).get_table_names())
        if "jobs" in tables and "alembic_version" not in tables:
            command.stamp(config, FIRST_REVISION)
        command.upgrade(config, "head")
