"""`ltmem reindex` with a broken embedded `chroma/` folder moves it aside (never deletes it), rebuilds the index
from SQLite and says so; the memory then ingests as before."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from ltmem.cli import main
from ltmem.store.sqlite import SqliteStore
from ltmem.store.vectors import ChromaIndex


def test_a_broken_index_is_moved_aside_and_rebuilt(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from support.memories import simulated_memory

    built, _ = simulated_memory(tmp_path / "built", seed=5, sessions=3, misaligned=0)
    mem = tmp_path / "mem"  # a copy: chromadb caches the clients of folders this process opened
    shutil.copytree(built, mem)
    broken = (mem / "chroma" / "chroma.sqlite3").read_bytes()[:100] + b"\x00garbage" * 500
    (mem / "chroma" / "chroma.sqlite3").write_bytes(broken)

    assert main(["reindex", "--memory", str(mem)]) == 0
    out = capsys.readouterr()
    aside = [p for p in mem.iterdir() if p.name.startswith("chroma.broken-")]
    assert len(aside) == 1 and (aside[0] / "chroma.sqlite3").read_bytes() == broken  # kept, not deleted
    assert f"moved {mem / 'chroma'} aside to {aside[0]}; rebuilding it from SQLite" in out.err
    assert "Traceback" not in out.err and "lab-sim:" in out.out
    with SqliteStore(mem, read_only=True) as store:
        expected = len(store.appearances("lab-sim"))
    assert ChromaIndex(mem).count("lab-sim") == expected > 0
