"""The tests' PostgreSQL (tests/postgres.py) is a real server: it answers SQL, runs as a user
other than root, and gives each caller a database of its own."""

from __future__ import annotations

import os

import psycopg
import sqlalchemy as sa
from postgres import PostgresServer, postgres_server_fixture  # noqa: F401


def test_it_is_a_real_server(postgres_server: PostgresServer):
    with postgres_server.connect() as conn:
        (version,) = conn.execute("SHOW server_version").fetchone()
        assert version[0].isdigit()
        (data_dir,) = conn.execute("SELECT current_setting('data_directory')").fetchone()
        (user,) = conn.execute("SELECT current_user").fetchone()
    assert user == "tandem"
    if os.geteuid() == 0:  # PostgreSQL runs as no root; the data dir is its account's
        assert os.stat(data_dir).st_uid != 0
    else:
        assert os.stat(data_dir).st_uid == os.geteuid()


def test_each_new_database_is_its_own(postgres_server: PostgresServer):
    first, second = postgres_server.new_database(), postgres_server.new_database()
    assert first != second
    assert first.startswith(f"postgresql+psycopg://tandem@127.0.0.1:{postgres_server.port}/")
    names = [url.rsplit("/", 1)[1] for url in (first, second)]
    with postgres_server.connect() as conn:
        listed = {row[0] for row in conn.execute("SELECT datname FROM pg_database")}
    assert set(names) <= listed
    # Through SQLAlchemy, as the job store connects: a table in one is not in the other.
    engines = [sa.create_engine(url) for url in (first, second)]
    try:
        with engines[0].begin() as conn:
            conn.execute(sa.text("CREATE TABLE only_here (x integer)"))
            conn.execute(sa.text("INSERT INTO only_here VALUES (1)"))
        with engines[0].connect() as conn:
            assert conn.execute(sa.text("SELECT current_database()")).scalar() == names[0]
            assert conn.execute(sa.text("SELECT x FROM only_here")).scalar() == 1
        with engines[1].connect() as conn:
            assert conn.execute(sa.text("SELECT current_database()")).scalar() == names[1]
            assert not sa.inspect(conn).has_table("only_here")
    finally:
        for engine in engines:
            engine.dispose()


def test_it_stops_and_leaves_nothing_behind():
    server = PostgresServer().start()
    base = server.base
    with server.connect() as conn:
        assert conn.execute("SELECT 1").fetchone() == (1,)
    server.stop()
    assert not base.exists()
    try:
        psycopg.connect(server.conninfo("postgres"), connect_timeout=2)
    except psycopg.OperationalError:
        pass
    else:
        raise AssertionError("the stopped server still answers")
