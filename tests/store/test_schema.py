"""Schema versions: named migrations recorded in the database, applied in order, never downgraded."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from ltmem.errors import StoreError
from ltmem.store import schema
from ltmem.store.sqlite import DB_NAME, SqliteStore


def test_an_older_memory_is_migrated_forward_on_open(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(schema, "MIGRATIONS", schema.MIGRATIONS[:1])
    monkeypatch.setattr(schema, "SCHEMA_VERSION", 1)
    SqliteStore(tmp_path).close()
    conn = sqlite3.connect(tmp_path / DB_NAME)
    assert conn.execute("SELECT MAX(version) FROM schema_migrations").fetchone()[0] == 1
    conn.close()
    monkeypatch.undo()
    SqliteStore(tmp_path).close()
    conn = sqlite3.connect(tmp_path / DB_NAME)
    rows = conn.execute("SELECT version, name FROM schema_migrations ORDER BY version").fetchall()
    assert rows == [(i + 1, name) for i, (name, _) in enumerate(schema.MIGRATIONS)]
    assert conn.execute("SELECT COUNT(*) FROM indexed_vectors").fetchone()[0] == 0


def test_a_memory_from_a_newer_ltmem_is_refused(tmp_path: Path) -> None:
    SqliteStore(tmp_path).close()
    conn = sqlite3.connect(tmp_path / DB_NAME)
    conn.execute("INSERT INTO schema_migrations VALUES (99, 'future', 'later')")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match="schema version 99"):
        SqliteStore(tmp_path)


def test_a_reader_names_an_older_memory_and_the_command_that_upgrades_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    from ltmem.cli import main

    doc = {
        "schema": "ltmem.session/v1",
        "environment": "room",
        "session": {"index": 1},
        "observations": [{"id": "a", "label": "mug", "centroid": [1, 2, 0.5]}],
    }
    (tmp_path / "s1.json").write_text(json.dumps(doc))
    mem = tmp_path / "mem"
    assert main(["ingest", "--memory", str(mem), str(tmp_path / "s1.json")]) == 0
    conn = sqlite3.connect(mem / DB_NAME)  # as the ltmem before the last migration left it
    conn.execute("ALTER TABLE tracks DROP COLUMN aliases_json")
    conn.execute("DELETE FROM schema_migrations WHERE version = ?", (schema.SCHEMA_VERSION,))
    conn.commit()
    conn.close()
    capsys.readouterr()
    assert main(["ask", "--memory", str(mem), "Where is the mug?"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert f"schema version {len(schema.MIGRATIONS) - 1}" in err and f"ltmem reindex --memory {mem}" in err
    assert main(["reindex", "--memory", str(mem)]) == 0  # upgrades in place, keeping the session
    capsys.readouterr()
    assert main(["ask", "--memory", str(mem), "--json", "Where is the mug?"]) == 0
    assert json.loads(capsys.readouterr().out)["answer"]["position"] == [1.0, 2.0, 0.5]


def test_an_older_memory_counts_each_tracks_looks_from_its_observations(tmp_path: Path) -> None:
    # The looks of a track's running appearance (what the calibration's scale needs) were not stored before
    # migration 6: the upgrade counts the observations that matched or founded a track with an appearance.
    import json

    from ltmem.cli import main

    def session(k: int, observations: list[dict[str, object]]) -> Path:
        doc = {"schema": "ltmem.session/v1", "environment": "room", "session": {"index": k}}
        path = tmp_path / f"s{k}.json"
        path.write_text(json.dumps({**doc, "observations": observations}))
        return path

    mug = {"label": "mug", "centroid": [1, 2, 0.5], "embedding": [1.0, 0.0, 0.0]}
    lamp = {"label": "lamp", "centroid": [4, 0, 1.0]}  # no embedding: no appearance, no looks
    paths = [session(k, [{**mug, "id": f"m{k}"}, {**lamp, "id": f"l{k}"}]) for k in (1, 2, 3)]
    mem = tmp_path / "mem"
    assert main(["ingest", "--memory", str(mem), *map(str, paths)]) == 0
    conn = sqlite3.connect(mem / DB_NAME)
    written = dict(conn.execute("SELECT label, looks FROM tracks").fetchall())
    assert written == {"mug": 3, "lamp": 0}
    conn.execute("ALTER TABLE tracks DROP COLUMN looks")  # as the ltmem before migration 6 left it
    conn.execute("ALTER TABLE tracks DROP COLUMN aliases_json")
    conn.execute("DELETE FROM schema_migrations WHERE version >= 6")
    conn.commit()
    conn.close()
    assert schema.MIGRATIONS[5][0] == "appearance-looks"
    assert main(["reindex", "--memory", str(mem)]) == 0
    conn = sqlite3.connect(mem / DB_NAME)
    assert dict(conn.execute("SELECT label, looks FROM tracks").fetchall()) == written
    conn.close()
