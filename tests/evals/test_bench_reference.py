"""The tools benchmark's pieces that can be checked without running it: the reference server's scene, its
install when node is missing, and a peak-memory figure that is the measured process's own."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from ltmem.evals import reference_server
from ltmem.evals.bench_reference import measured_run


def test_the_reference_scene_is_one_entity_per_object_and_one_observation_per_sighting() -> None:
    trajectory = {
        "track_id": "T0004",
        "label": "brown basket",
        "points": [
            {"session": 1, "present": True, "position": [1.0, 2.0, 0.5], "event": "APPEAR"},
            {"session": 2, "present": True, "position": [1.0, 2.0, 0.5], "event": "NONE"},
            {"session": 3, "present": False, "event": "DISAPPEAR"},
            {"session": 4, "present": True, "position": [3.25, 2.0, 0.5], "event": "REAPPEAR"},
        ],
    }
    (entity,) = reference_server.entities([trajectory])
    assert entity == {
        "name": "brown basket (T0004)",
        "entityType": "object",
        "observations": [
            "session 1: APPEAR, at (1.00, 2.00, 0.50)",
            "session 2: at (1.00, 2.00, 0.50)",
            "session 4: REAPPEAR, at (3.25, 2.00, 0.50)",
        ],
    }


def test_without_node_the_reference_column_is_skipped_with_a_reason(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # neither node nor npm
    with pytest.raises(reference_server.Unavailable, match="node and npm are not on PATH"):
        reference_server.install(tmp_path)
    assert not (tmp_path / "npm").exists()


def test_a_peak_memory_figure_is_the_child_s_own_not_the_benchmark_s() -> None:
    ballast = bytearray(400 * 1024 * 1024)  # this process: well over 400 MB resident
    for i in range(0, len(ballast), 4096):
        ballast[i] = 1
    wall, rss_mb, code = measured_run([sys.executable, "-c", "import sys; sys.exit(3)"], {})
    assert code == 3 and wall > 0
    assert rss_mb < 100, rss_mb
    del ballast


def test_the_scene_cache_removes_only_an_unfinished_build_of_its_own(tmp_path: Path) -> None:
    from ltmem.errors import InputError
    from ltmem.evals.bench_reference import scene_memory
    from ltmem.store.schema import SCHEMA_VERSION

    folder = tmp_path / f"lab-12-seed1-schema{SCHEMA_VERSION}"
    folder.mkdir()
    (folder / "notes.txt").write_text("a user's file")
    with pytest.raises(InputError, match="did not write"):
        scene_memory(tmp_path, 12)
    assert (folder / "notes.txt").read_text() == "a user's file"
