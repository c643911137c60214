"""A real PostgreSQL server for the tests (never a mock): initdb into a temp dir, `postgres` on a
free loopback port, stopped (fast shutdown) and removed at the end. Bounded waits throughout.

The server's binaries: TANDEM_POSTGRES_BIN (make test sets it from scripts/postgresql.sh), else
what scripts/postgresql.sh prints, so a plain `pytest` works too. PostgreSQL refuses to run as
root: as root, initdb and postgres run as the `postgres` user (`nobody` where there is none)
and the temp dir is theirs.

A test file takes the session's server with

    from postgres import postgres_server_fixture  # noqa: F401

and takes an argument `postgres_server`: a PostgresServer, with `new_database()` (a fresh, empty
database of its own; returns its SQLAlchemy URL, postgresql+psycopg://tandem@127.0.0.1:<port>/<db>,
for TANDEM_JOBS_DB), `url(database)`, `connect(database)` (a psycopg connection), `conninfo()`
and `port`. The files that import the fixture share one server per test process (each
pytest-xdist worker starts its own). `with PostgresServer() as server:` starts one apart.
"""

from __future__ import annotations

import atexit
import os
import pwd
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import psycopg
import pytest
from psycopg import sql

ROOT = Path(__file__).resolve().parent.parent
USER = "tandem"  # the superuser initdb makes (trust authentication, no password)
# s a started server may take to accept a connection, on a machine busy with the rest of the
# test pass and a stress load (a bound on a condition, not a duration)
READY_WITHIN = 120.0
STOP_WITHIN = 60.0
# What postgres writes when another process took the free port first: start again on another.
PORT_TAKEN = ("could not bind", "Address already in use", "could not create any TCP/IP sockets")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def postgres_bin() -> Path:
    """The directory holding postgres and initdb (see the module's docstring)."""
    given = os.environ.get("TANDEM_POSTGRES_BIN")
    if not given:
        found = subprocess.run(
            [str(ROOT / "scripts" / "postgresql.sh")], capture_output=True, text=True, timeout=900
        )
        if found.returncode != 0:
            raise RuntimeError(f"scripts/postgresql.sh found no PostgreSQL: {found.stderr.strip()}")
        given = found.stdout.strip()
    bin_dir = Path(given)
    for tool in ("initdb", "postgres"):
        if not os.access(bin_dir / tool, os.X_OK):
            raise RuntimeError(f"{bin_dir} has no {tool} (TANDEM_POSTGRES_BIN)")
    return bin_dir


def server_account() -> pwd.struct_passwd | None:
    """The account initdb and postgres run as: None (this process's own) unless this is root."""
    if os.geteuid() != 0:
        return None
    for name in ("postgres", "nobody"):
        try:
            return pwd.getpwnam(name)
        except KeyError:
            continue
    raise RuntimeError("running as root, with no `postgres` (nor `nobody`) user to run postgres as")


def tail(path: Path, lines: int = 30) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"


class PostgresServer:
    """One PostgreSQL server in a temp dir: `with PostgresServer() as server:` or start()/stop()."""

    def __init__(self, bin_dir: Path | None = None) -> None:
        self.bin_dir = bin_dir or postgres_bin()
        self.account = server_account()
        self.base = Path(tempfile.mkdtemp(prefix="tandem-pg-"))
        self.data_dir = self.base / "data"
        self.log_path = self.base / "postgres.log"
        self.port = 0
        self.process: subprocess.Popen | None = None

    # The child's identity: the server account's uid, gid and no supplementary groups (root's
    # would follow otherwise); nothing to change when this process is not root.
    def _as_server(self) -> dict:
        if self.account is None:
            return {}
        return {"user": self.account.pw_uid, "group": self.account.pw_gid, "extra_groups": []}

    def _env(self) -> dict[str, str]:
        # The caller's PG* settings (PGDATA, PGPORT, ...) must not redirect the tools.
        env = {k: v for k, v in os.environ.items() if not k.startswith("PG")}
        env["LC_ALL"] = "C"
        if self.account is not None:
            env.update(HOME=str(self.base), USER=self.account.pw_name, LOGNAME=self.account.pw_name)
        return env

    def start(self) -> PostgresServer:
        try:
            if self.account is not None:
                os.chown(self.base, self.account.pw_uid, self.account.pw_gid)
            self._initdb()
            for attempt in range(3):
                try:
                    self._start_postgres()
                    break
                except _PortTaken:
                    if attempt == 2:
                        log_tail = tail(self.log_path)
                        raise RuntimeError(f"postgres found no free port:\n{log_tail}") from None
        except BaseException:
            self.stop()
            raise
        atexit.register(self.stop)  # a process that dies past its fixtures still stops it
        return self

    def _initdb(self) -> None:
        cmd = [str(self.bin_dir / "initdb"), "-D", str(self.data_dir), "-A", "trust", "-U", USER,
               "--no-sync", "-E", "UTF8", "--locale=C"]  # fmt: skip
        done = subprocess.run(cmd, cwd=self.base, env=self._env(), capture_output=True, text=True,
                              timeout=READY_WITHIN, **self._as_server())  # fmt: skip
        if done.returncode != 0:
            raise RuntimeError(f"initdb exited {done.returncode}:\n{done.stdout}{done.stderr}")

    def _start_postgres(self) -> None:
        self.port = free_port()
        cmd = [str(self.bin_dir / "postgres"), "-D", str(self.data_dir), "-h", "127.0.0.1",
               "-p", str(self.port), "-k", str(self.base), "-c", "fsync=off",
               "-c", "synchronous_commit=off", "-c", "full_page_writes=off",
               "-c", "max_connections=200"]  # fmt: skip
        with open(self.log_path, "wb") as log:  # a fresh log per try: its words are its own
            self.process = subprocess.Popen(
                cmd, cwd=self.base, env=self._env(), stdin=subprocess.DEVNULL, stdout=log,
                stderr=subprocess.STDOUT, **self._as_server(),
            )  # fmt: skip
        deadline = time.monotonic() + READY_WITHIN
        while True:
            if self.process.poll() is not None:
                log_tail = tail(self.log_path)
                self.process = None
                if any(words in log_tail for words in PORT_TAKEN):
                    raise _PortTaken
                raise RuntimeError(f"postgres exited before it was ready:\n{log_tail}")
            try:
                with self.connect("postgres", connect_timeout=2) as conn:
                    conn.execute("SELECT 1").fetchone()
                    (served_from,) = conn.execute("SHOW data_directory").fetchone()
                # Another worker's server, started on the same port in the meantime, answers
                # too: ready means this one answers.
                if Path(served_from).resolve() == self.data_dir.resolve():
                    return
            except psycopg.OperationalError as exc:
                if time.monotonic() > deadline:
                    raise RuntimeError(
                        f"postgres took no connection in {READY_WITHIN:.0f} s ({exc}):\n"
                        f"{tail(self.log_path)}"
                    ) from exc
            try:  # the pause between tries ends at once should postgres exit
                self.process.wait(timeout=0.1)
            except subprocess.TimeoutExpired:
                pass

    def conninfo(self, database: str) -> str:
        """The libpq connection string (plain psycopg)."""
        return f"host=127.0.0.1 port={self.port} user={USER} dbname={database}"

    def url(self, database: str) -> str:
        """The SQLAlchemy URL (TANDEM_JOBS_DB) of one of the server's databases."""
        return f"postgresql+psycopg://{USER}@127.0.0.1:{self.port}/{database}"

    def connect(self, database: str = "postgres", **kwargs) -> psycopg.Connection:
        return psycopg.connect(self.conninfo(database), **kwargs)

    def new_database(self, prefix: str = "test") -> str:
        """CREATE DATABASE with a name no other call gives; its URL."""
        name = f"{prefix}_{uuid.uuid4().hex[:16]}"
        with self.connect("postgres", autocommit=True) as conn:
            conn.execute(sql.SQL("CREATE DATABASE {}").format(sql.Identifier(name)))
        return self.url(name)

    def stop(self) -> None:
        """Fast shutdown (SIGINT: open sessions are ended, nothing waits for clients), then the
        temp dir goes. Safe to call twice."""
        atexit.unregister(self.stop)
        process, self.process = self.process, None
        if process is not None and process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=STOP_WITHIN)
            except subprocess.TimeoutExpired:
                process.kill()  # the postmaster's children follow it out
                process.wait(timeout=10)
        shutil.rmtree(self.base, ignore_errors=True)

    def __enter__(self) -> PostgresServer:
        return self.start()

    def __exit__(self, *_exc) -> None:
        self.stop()


class _PortTaken(Exception):
    pass


# One server per test process, however many files import the fixture (pytest makes one
# session fixture per importing module): the first user starts it, the last one stops it.
_shared: PostgresServer | None = None
_users = 0


# Named apart from the fixture so that a test's `postgres_server` argument does not shadow the
# import (pyflakes' F811).
@pytest.fixture(scope="session", name="postgres_server")
def postgres_server_fixture() -> Iterator[PostgresServer]:
    global _shared, _users
    if _shared is None:
        _shared = PostgresServer().start()
    _users += 1
    try:
        yield _shared
    finally:
        _users -= 1
        if _users == 0:
            _shared.stop()
            _shared = None
