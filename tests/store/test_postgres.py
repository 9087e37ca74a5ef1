"""PostgreSQL beside SQLite: the same sessions export byte for byte alike, `ltmem migrate` copies a memory both
ways and never overwrites one, the query tools answer alike, writers of one environment take turns while readers
are never blocked, and no password reaches a message."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import anyio
import psycopg
import pytest
from support.postgres import PostgresServer
from support.scenes import obs, session_doc
from support.scripted import shared_scripted_memory

from ltmem.cli import main
from ltmem.errors import ConflictError, InputError, StoreError
from ltmem.evals.simulate import simulate, write_simulation
from ltmem.server.app import build_server, call_local
from ltmem.store import schema
from ltmem.store.location import PgLocation, parse_location
from ltmem.store.opening import open_store
from ltmem.store.postgres import environment_lock_key

SEED = 11
QUERIES: list[tuple[str, dict[str, Any]]] = [  # over the scripted lab (support.scripted)
    ("get_live", {}),
    ("list_events", {"limit": 100}),
    ("get_trajectory", {"object": "blue tote bag"}),
    ("volatility_rank", {"top_n": 10, "order": "least"}),
    ("find_objects", {"query": "refrigerator"}),
    ("session_stats", {}),
    ("memory_summary", {}),
    ("answer_query", {"type": "moved_at", "object": "scissors", "sessions": [4]}),
]


def scene(tmp_path: Path, sessions: int = 8) -> list[str]:
    result = simulate(SEED, sessions=sessions)
    write_simulation(result, tmp_path / "scene")
    return sorted(str(p) for p in (tmp_path / "scene" / "sessions").glob("*.json"))


def exported(memory: str | Path, out: Path) -> bytes:
    assert main(["export", "--memory", str(memory), "--out", str(out)]) == 0
    return out.read_bytes()


def test_the_same_sessions_give_byte_identical_exports_on_sqlite_and_postgresql(tmp_path: Path, pg_url: str) -> None:
    files = scene(tmp_path)
    assert main(["ingest", "-q", "--memory", str(tmp_path / "mem"), *files]) == 0
    assert main(["ingest", "-q", "--memory", pg_url, *files]) == 0
    sqlite_export = exported(tmp_path / "mem", tmp_path / "sqlite.json")
    assert len(json.loads(sqlite_export)["sessions"]) == len(files)
    assert exported(pg_url, tmp_path / "pg.json") == sqlite_export
    assert main(["check", "--memory", pg_url]) == 0  # the store's invariants hold on PostgreSQL too
    with psycopg.connect(pg_url, autocommit=True) as conn:
        conn.execute("DELETE FROM observations WHERE session = 2")
    assert main(["check", "--memory", pg_url]) == 1  # and are checked there


def test_migrate_copies_a_memory_to_postgresql_and_back_with_identical_exports(
    tmp_path: Path, pg_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    files = scene(tmp_path)
    source, back = tmp_path / "mem", tmp_path / "back"
    assert main(["ingest", "-q", "--memory", str(source), *files[:-2]]) == 0
    assert main(["migrate", "--from", str(source), "--to", pg_url]) == 0
    out = capsys.readouterr().out
    assert "exports identical" in out and "password" not in out
    assert main(["migrate", "--from", pg_url, "--to", str(back)]) == 0
    original = exported(source, tmp_path / "a.json")
    assert exported(pg_url, tmp_path / "b.json") == original
    assert exported(back, tmp_path / "c.json") == original
    # both copies go on as the original does: the last sessions land alike (the folder rebuilds its index first)
    for memory in (source, pg_url, back):
        assert main(["ingest", "-q", "--memory", str(memory), *files]) == 0
    final = exported(source, tmp_path / "d.json")
    assert exported(pg_url, tmp_path / "e.json") == final
    assert exported(back, tmp_path / "f.json") == final


def test_migrate_refuses_a_target_that_holds_data_and_changes_nothing(tmp_path: Path, pg_url: str) -> None:
    files = scene(tmp_path, sessions=3)
    one, two = tmp_path / "one", tmp_path / "two"
    assert main(["ingest", "-q", "--memory", str(one), *files[:1]]) == 0
    assert main(["ingest", "-q", "--memory", str(two), *files]) == 0
    assert main(["ingest", "-q", "--memory", pg_url, *files]) == 0
    before = {m: exported(m, tmp_path / "x.json") for m in (two, pg_url)}
    for target in (two, pg_url):
        with open_store(one, read_only=True) as src, open_store(target) as dst, pytest.raises(ConflictError):
            from ltmem.store.copy import copy_memory

            copy_memory(src, dst)
        assert main(["migrate", "--from", str(one), "--to", str(target)]) == 1
        assert exported(target, tmp_path / "y.json") == before[target]


def test_the_query_tools_answer_alike_on_both_backends(tmp_path: Path, pg_url: str) -> None:
    folder = shared_scripted_memory(with_parking=False)
    assert main(["migrate", "--from", str(folder), "--to", pg_url]) == 0

    async def answers(memory: Any) -> dict[str, Any]:
        out = {}
        with anyio.fail_after(120):
            for name, arguments in QUERIES:
                result = await call_local(build_server(memory), name, arguments)
                assert not result.is_error, result.message
                out[name] = result.data
        return out

    assert anyio.run(answers, parse_location(pg_url)) == anyio.run(answers, folder)


def test_writers_of_one_environment_take_turns_and_readers_are_not_blocked(tmp_path: Path, pg_url: str) -> None:
    files = scene(tmp_path, sessions=3)
    assert main(["ingest", "-q", "--memory", pg_url, *files[:2]]) == 0
    probe = psycopg.connect(pg_url, autocommit=True, options="-c statement_timeout=20000")
    try:
        with pytest.raises(RuntimeError, match="roll back"):
            with open_store(pg_url) as writer, writer.transaction("lab-sim") as conn:
                conn.execute("UPDATE environments SET last_session = 99 WHERE name = ?", ("lab-sim",))
                conn.execute("DELETE FROM observations WHERE environment = ?", ("lab-sim",))
                taken = probe.execute(
                    "SELECT pg_try_advisory_lock(%s), pg_try_advisory_lock(%s)",
                    (environment_lock_key("lab-sim"), environment_lock_key("another-room")),
                ).fetchone()
                assert taken == (False, True)  # this environment's writers wait; another environment's go ahead
                probe.execute("SELECT pg_advisory_unlock_all()")
                # another connection reads the committed memory at once (a block would hit statement_timeout)
                with open_store(pg_url, read_only=True) as reader:
                    assert reader.index_status("lab-sim")[0] == 2
                    assert len(reader.observations("lab-sim")) > 0
                raise RuntimeError("roll back")
    finally:
        probe.close()
    with open_store(pg_url, read_only=True) as reader:
        assert reader.index_status("lab-sim")[0] == 2  # rolled back: nothing of it was written


def test_a_read_only_store_cannot_write_and_a_missing_memory_is_one_line(pg_url: str) -> None:
    with pytest.raises(Exception, match="no LT-Mem memory"):
        open_store(pg_url, read_only=True)
    open_store(pg_url).close()  # creates the tables
    with open_store(pg_url, read_only=True) as reader:
        with pytest.raises(StoreError, match="read-only"):
            with reader.transaction("x"):
                pass
        with pytest.raises(StoreError, match="read-only"):
            reader.conn.execute("INSERT INTO calibration VALUES ('x', '[]')")


def test_a_reader_whose_connection_the_server_dropped_reconnects(pg_url: str) -> None:
    open_store(pg_url).close()
    with open_store(pg_url, read_only=True) as reader, psycopg.connect(pg_url, autocommit=True) as admin:

        def drop_connection() -> int:
            pid = int(reader.conn.execute("SELECT pg_backend_pid()").fetchone()[0])
            assert admin.execute("SELECT pg_terminate_backend(%s, 10000)", (pid,)).fetchone()[0]
            return pid

        dropped = drop_connection()
        assert reader.environments() == []  # a plain read
        dropped_again = drop_connection()
        assert dropped_again != dropped
        assert reader.export().sessions == []  # a snapshot
        assert reader.conn.execute("SELECT pg_backend_pid()").fetchone()[0] != dropped_again


def test_postgresql_holds_the_same_named_migrations_and_refuses_a_newer_memory(pg_url: str) -> None:
    with open_store(pg_url) as store:
        rows = store.conn.execute("SELECT version, name FROM schema_migrations ORDER BY version").fetchall()
        assert rows == [(i + 1, name) for i, (name, _) in enumerate(schema.MIGRATIONS)]
        store.conn.execute("INSERT INTO schema_migrations VALUES (99, 'future', 'later')")
    with pytest.raises(StoreError, match="schema version 99"):
        open_store(pg_url)
    with pytest.raises(StoreError, match="schema version 99"):
        open_store(pg_url, read_only=True)


def test_no_password_appears_in_an_error(tmp_path: Path, postgres_server: PostgresServer, pg_url: str) -> None:
    wrong = "not-the-password-4711"
    session_file = tmp_path / "s1.json"
    session_file.write_text(json.dumps(session_doc(1, [obs("1/a", "mug", (0, 0, 0))])), encoding="utf-8")
    bad_password = postgres_server.url("postgres", password=wrong)
    no_database = postgres_server.url("no_such_database")
    cases = [
        (["export", "--memory", bad_password], wrong),
        (["ingest", "--memory", bad_password, str(session_file)], wrong),
        (["export", "--memory", no_database], postgres_server.password),
        (["tool", "memory_summary", "--memory", no_database], postgres_server.password),
        (["export", "--memory", f"postgresql://ltmem:{wrong}@127.0.0.1:notaport/db"], wrong),
    ]
    for argv, secret in cases:
        proc = subprocess.run(
            [sys.executable, "-m", "ltmem", *argv], capture_output=True, text=True, timeout=120, cwd=tmp_path
        )
        assert proc.returncode == 1, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"ltmem {argv[0]}: error: "), proc.stderr
        assert secret not in proc.stderr + proc.stdout, proc.stderr
    assert postgres_server.password not in repr(parse_location(pg_url)) + str(parse_location(pg_url))
    with pytest.raises(InputError) as err:
        parse_location(f"postgresql://ltmem:{wrong}@host/db?sslmode=nonsense=1&x")
    assert wrong not in str(err.value)
    assert isinstance(parse_location(pg_url), PgLocation) and isinstance(parse_location("mem"), Path)
