"""A full disk and a read-only memory: `ltmem` stops with one clear line, nothing is half-written (the memory
holds whole sessions, exactly the uninterrupted run's first k), and once space is back a re-run completes.
The real cases use a small tmpfs (root only); SQLite's max_page_count gives a full disk anywhere."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from reliability._helpers import PYTHON, check_consistent, child_env, clear_chroma_cache, reference_exports

from ltmem.cli import main
from ltmem.commands.shipped import Ingestor
from ltmem.errors import StoreError
from ltmem.evals.simulate import simulate, write_simulation
from ltmem.ingestion.ingestor import load_all
from ltmem.store.sqlite import SqliteStore
from ltmem.store.vectors import ChromaIndex

SESSIONS = 8


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[Path], list[str]]:
    out = tmp_path_factory.mktemp("scene")
    write_simulation(simulate(77, sessions=SESSIONS), out)
    files = sorted((out / "sessions").glob("*.json"))
    reference = reference_exports(files, out / "reference")
    clear_chroma_cache()
    return files, reference


def ltmem(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([PYTHON, "-m", "ltmem", *args], capture_output=True, text=True, env=child_env(), timeout=120)


def in_process(*args: str) -> subprocess.CompletedProcess[str]:
    """The same CLI in this process (no Python start-up); for commands that never open the Chroma index here."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(args))
    return subprocess.CompletedProcess(list(args), rc, out.getvalue(), err.getvalue())


def export(mem: Path) -> str:
    run = in_process("export", "--memory", str(mem))
    assert run.returncode == 0, run.stderr
    return run.stdout.rstrip("\n")


def one_error_line(run: subprocess.CompletedProcess[str], command: str) -> str:
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 1 and len(lines) == 1 and lines[0].startswith(f"ltmem {command}: error: "), run.stderr
    return lines[0]


@pytest.fixture
def tmpfs(tmp_path: Path) -> Iterator[Path]:
    """A 4 MB tmpfs of our own; skipped where mounting is not allowed (not root, no CAP_SYS_ADMIN)."""
    mount = tmp_path / "fs"
    mount.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root; the max_page_count test covers a full disk")
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mount)], capture_output=True)
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {made.stderr.decode().strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True, timeout=60)


def fill(mount: Path, leave_bytes: int) -> Path:
    """Fill the file system up to `leave_bytes` of free space."""
    filler = mount / "filler"
    st = os.statvfs(mount)
    free = st.f_bavail * st.f_frsize
    with filler.open("wb") as f:
        f.write(b"\0" * max(0, free - leave_bytes))
    return filler


# Free space left for the ingest: fails opening the store, at a SQLite commit after 1 session, writing the
# Chroma index after a commit, and at a later commit (measured on a 4 MB tmpfs; other sizes only shift where).
@pytest.mark.parametrize("free_kib", [96, 480, 640, 800])
def test_a_full_disk_stops_ingest_with_one_line_and_whole_sessions_then_a_rerun_completes(
    tmpfs: Path, scene: tuple[list[Path], list[str]], free_kib: int
) -> None:
    files, reference = scene
    mem = tmpfs / "mem"
    filler = fill(tmpfs, free_kib * 1024)
    run = ltmem("ingest", "-q", "--memory", str(mem), *map(str, files))
    if run.returncode == 0:  # enough space on this machine after all: then it must simply be complete
        assert export(mem) == reference[-1]
        return
    line = one_error_line(run, "ingest")
    assert "full" in line or "No space" in line or "vector index" in line, line
    filler.unlink()  # space is back
    k = check_consistent(mem)
    if k:
        assert export(mem) == reference[k]
    run = ltmem("ingest", "-q", "--memory", str(mem), *map(str, files))
    assert run.returncode == 0, run.stderr
    assert export(mem) == reference[-1]


def test_a_read_only_memory_still_exports_and_refuses_writes_with_one_line(
    tmpfs: Path, scene: tuple[list[Path], list[str]]
) -> None:
    files, reference = scene
    mem = tmpfs / "mem"
    assert ltmem("ingest", "-q", "--memory", str(mem), *map(str, files[:-1])).returncode == 0
    subprocess.run(["mount", "-o", "remount,ro", str(tmpfs)], check=True, timeout=60)
    try:
        assert export(mem) == reference[-2]
        tool = ltmem("tool", "list_sessions", "--memory", str(mem), "--compact")
        assert tool.returncode == 0 and '"index": 7' in tool.stdout, tool.stderr
        for args in (("ingest", "-q", "--memory", str(mem), *map(str, files)), ("reindex", "--memory", str(mem))):
            assert "read-only" in one_error_line(in_process(*args), args[0])
        assert "Read-only file system" in one_error_line(
            in_process("ingest", "--memory", str(tmpfs / "new"), str(files[0])), "ingest"
        )
        out = tmpfs / "export.json"
        assert "Read-only file system" in one_error_line(
            in_process("export", "--memory", str(mem), "--out", str(out)), "export"
        )
        assert not out.exists() and not list(tmpfs.glob(".export.json.*"))
        assert export(mem) == reference[-2]
    finally:
        subprocess.run(["mount", "-o", "remount,rw", str(tmpfs)], check=True, timeout=60)
    assert ltmem("ingest", "-q", "--memory", str(mem), *map(str, files)).returncode == 0
    assert export(mem) == reference[-1]


def test_sqlite_max_page_count_full_disk_is_a_store_error_and_leaves_whole_sessions(
    tmp_path: Path, scene: tuple[list[Path], list[str]]
) -> None:
    files, reference = scene
    mem = tmp_path / "mem"
    with SqliteStore(mem) as store:
        ingestor = Ingestor(store, index=ChromaIndex(mem))
        ingestor.ingest(load_all(files[:3]))
        pages = store.conn.execute("PRAGMA page_count").fetchone()[0]
        store.conn.execute(f"PRAGMA max_page_count = {pages + 3}")
        with pytest.raises(StoreError, match="database or disk is full"):
            ingestor.ingest(load_all(files))
        k = len(store.sessions("lab-sim"))
        assert 3 <= k < SESSIONS
        assert store.export().model_dump_json(by_alias=True, indent=1) == reference[k]
        store.conn.execute("PRAGMA max_page_count = 1073741823")
        ingestor.ingest(load_all(files))
        assert store.export().model_dump_json(by_alias=True, indent=1) == reference[-1]
    assert check_consistent(mem) == SESSIONS
