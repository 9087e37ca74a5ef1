"""A read-only store reuses its session list between calls, and still sees a session another process commits."""

from __future__ import annotations

import json
from pathlib import Path

from support.scenes import obs, session_doc
from support.scripted import ingest

from ltmem.store.sqlite import SqliteStore


def _write(folder: Path, index: int) -> Path:
    path = folder / f"s{index}.json"
    path.write_text(json.dumps(session_doc(index, [obs(f"S{index}/mug", "mug", (0.0, 0.0, 0.8))])))
    return path


def test_a_reader_sees_each_committed_session_and_reuses_an_unchanged_list(tmp_path: Path) -> None:
    mem = ingest([_write(tmp_path, 1)], tmp_path / "mem")
    with SqliteStore(mem, read_only=True) as reader:
        first = reader.sessions("room")
        again = reader.sessions("room")
        assert [s.index for s in first] == [1] and again == first
        assert again[0] is first[0]  # reused, not read again
        again.clear()  # a caller's list is its own
        assert len(reader.sessions("room")) == 1
        ingest([_write(tmp_path, 2)], mem)  # another connection commits
        assert [s.index for s in reader.sessions("room")] == [1, 2]
        with reader.snapshot():
            assert [s.index for s in reader.sessions("room")] == [1, 2]
