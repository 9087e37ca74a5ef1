"""A damaged `ltmem.sqlite` (not a database, truncated, a page overwritten) is one line naming the file and what to
do, for every command that reads it and over MCP; `ltmem check` finds damage and broken invariants."""

from __future__ import annotations

import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import anyio
import pytest

from ltmem.cli import main
from ltmem.server.app import build_server, call_local


@pytest.fixture(scope="module")
def intact(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    """A memory of 3 sessions, and the 4th session's file (not yet ingested)."""
    from ltmem.commands.shipped import Ingestor
    from ltmem.evals.simulate import simulate, write_simulation
    from ltmem.ingestion.ingestor import load_all
    from ltmem.store.sqlite import SqliteStore

    root = tmp_path_factory.mktemp("damaged")
    written = write_simulation(simulate(3, sessions=4, misaligned=0), root)
    files = sorted(p for p in written if p.parent.name == "sessions")
    with SqliteStore(root / "mem") as store:
        Ingestor(store).ingest(load_all(files[:3]))
    return root / "mem", files[3:]


def _damage(mem: Path, how: str) -> None:
    db = mem / "ltmem.sqlite"
    data = db.read_bytes()
    if how == "not a database":
        db.write_bytes(bytes(range(256)) * 16)
    elif how == "truncated":
        db.write_bytes(data[: len(data) // 2])
    else:  # the event log's root page overwritten: the file opens, reading events fails later
        conn = sqlite3.connect(db)
        page = conn.execute("PRAGMA page_size").fetchone()[0]
        root = conn.execute("SELECT rootpage FROM sqlite_master WHERE name = 'events'").fetchone()[0]
        conn.close()
        start = (root - 1) * page
        db.write_bytes(data[:start] + b"\xff" * page + data[start + page :])


@pytest.fixture(params=["not a database", "truncated", "page overwritten"])
def damaged(request: pytest.FixtureRequest, intact: tuple[Path, list[Path]], tmp_path: Path) -> tuple[Path, list[Path]]:
    mem = tmp_path / f"mem-{request.param.replace(' ', '-')}"
    shutil.copytree(intact[0], mem)
    for extra in mem.glob("ltmem.sqlite-*"):
        extra.unlink()
    _damage(mem, request.param)
    return mem, intact[1]


def test_every_reading_command_says_the_file_is_damaged_in_one_line(
    damaged: tuple[Path, list[Path]], capsys: pytest.CaptureFixture[str]
) -> None:
    mem, sessions = damaged
    m = str(mem)
    commands = [
        ["export", "--memory", m],
        ["ask", "--memory", m, "Which object moved most frequently?"],
        ["tool", "list_events", "--memory", m],
        ["ingest", "--memory", m, str(sessions[0])],
        ["check", "--memory", m],
    ]
    if "page" not in mem.name:  # reindex reads the tracks alone, which a damaged event log leaves readable
        commands.append(["reindex", "--memory", m])
    for argv in commands:
        assert main(argv) == 1, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err, err
        assert f"{mem / 'ltmem.sqlite'} is damaged" in err and "restore it from a backup" in err, err


def test_serve_refuses_a_damaged_memory_or_reports_it_per_call(damaged: tuple[Path, list[Path]]) -> None:
    mem, _ = damaged
    run = subprocess.run(
        [sys.executable, "-m", "ltmem", "serve", "--memory", str(mem), "--no-preload"],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "Traceback" not in run.stderr
    if run.returncode:
        assert "is damaged" in run.stderr
    result = anyio.run(call_local, build_server(mem), "list_events", {}) if not run.returncode else None
    if result is not None:  # the store opened: the call that reads the damaged page is an error
        assert result.is_error and "is damaged" in result.message


def test_check_passes_a_sound_memory_and_lists_broken_invariants(
    intact: tuple[Path, list[Path]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["check", "--memory", str(intact[0])]) == 0
    assert "ok (" in capsys.readouterr().out
    mem = tmp_path / "mem"
    shutil.copytree(intact[0], mem)
    conn = sqlite3.connect(mem / "ltmem.sqlite")
    conn.execute("DELETE FROM tracks WHERE track_id = 'T0001'")
    conn.commit()
    conn.close()
    assert main(["check", "--memory", str(mem)]) == 1
    out = capsys.readouterr()
    assert "problem: events name tracks that exist" in out.out
    assert out.err.startswith(f"ltmem check: error: {mem / 'ltmem.sqlite'} is damaged (")


def test_check_notes_a_vector_index_behind_the_memory_without_calling_it_a_problem(
    intact: tuple[Path, list[Path]], tmp_path: Path
) -> None:
    from ltmem.store.check import CheckReport, check_store
    from ltmem.store.sqlite import SqliteStore

    mem = tmp_path / "mem"
    shutil.copytree(intact[0], mem)

    def check_indexed_up_to(session: int) -> CheckReport:
        conn = sqlite3.connect(mem / "ltmem.sqlite")
        conn.execute("UPDATE environments SET indexed_session = ?", (session,))
        conn.commit()
        conn.close()
        with SqliteStore(mem, read_only=True) as store:
            return check_store(store)

    assert check_indexed_up_to(3).notes == []  # the index holds every session
    report = check_indexed_up_to(1)
    with SqliteStore(mem, read_only=True) as store:
        (env,) = store.environments()
    assert report.problems == []
    assert report.notes == [
        f"{env}: the vector index holds sessions up to 1 of 3; the next ingest (or `ltmem reindex`) rebuilds it"
    ]
