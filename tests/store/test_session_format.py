"""The session format's rules beyond the JSON Schema: RFC 3339 times, bounded metadata, unknown fields accepted
and kept everywhere, and observation ids unique within an environment across sessions and files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from ltmem.cli import main
from ltmem.commands.shipped import Ingestor
from ltmem.errors import InputError
from ltmem.ingestion.ingestor import load_all
from ltmem.ingestion.session_files import MAX_METADATA_BYTES, session_from_document
from ltmem.store.sqlite import SqliteStore


def doc(index: int, prefix: str | None = None) -> dict[str, Any]:
    p = prefix or f"S{index}"
    return {
        "schema": "ltmem.session/v1",
        "environment": "room",
        "session": {"index": index, "id": f"S{index}"},
        "observations": [
            {"id": f"{p}/mug", "label": "mug", "centroid": [0.0, 0.0, 0.8]},
            {"id": f"{p}/chair", "label": "chair", "centroid": [2.0, 1.0, 0.0]},
        ],
    }


def write(folder: Path, name: str, d: dict[str, Any]) -> Path:
    path = folder / name
    path.write_text(json.dumps(d), encoding="utf-8")
    return path


@pytest.mark.parametrize(
    "when",
    ["2026-03-04T10:00:00Z", "2026-03-04t10:00:00.25z", "2026-03-04T10:00:00+02:00", "2026-03-04T10:00:00-05:30"],
)
def test_rfc3339_times_are_accepted(when: str) -> None:
    d = doc(1)
    d["session"]["recorded_at"] = when
    assert session_from_document(d).session.session.recorded_at == when


@pytest.mark.parametrize(
    "when", ["not a date", "2026-03-04", "2026-03-04 10:00:00Z", "2026-03-04T10:00:00", "2026-02-30T10:00:00Z", "1"]
)
def test_other_times_are_refused_naming_the_field(when: str) -> None:
    d = doc(1)
    d["session"]["recorded_at"] = when
    with pytest.raises(InputError, match="RFC 3339") as exc:
        session_from_document(d, "s1.json")
    assert exc.value.field == "session.recorded_at" and exc.value.file == "s1.json"


def test_metadata_is_capped_at_16_kib_as_json() -> None:
    d = doc(1)
    d["session"]["metadata"] = {"note": "x" * (MAX_METADATA_BYTES - len('{"note":""}'))}
    session_from_document(d)  # exactly at the cap
    d["session"]["metadata"]["note"] += "x"
    with pytest.raises(InputError, match="more than the 16384 allowed") as exc:
        session_from_document(d)
    assert exc.value.field == "session.metadata"


def test_unknown_fields_are_accepted_and_kept_everywhere(tmp_path: Path) -> None:
    d = doc(1)
    d["producer"] = {"name": "slam-x", "version": 3}
    d["session"]["operator"] = "robot-7"
    d["coverage"] = {"boxes": [[-5, -5, -5, 5, 5, 5]], "sensor": "lidar"}
    d["observations"][0]["mask_area_px"] = 1234
    path = write(tmp_path, "s1.json", d)
    with SqliteStore(tmp_path / "mem") as store:
        Ingestor(store).ingest(load_all([path]))
        stored = store.stored_documents("room")[0][0]
    assert stored["producer"] == {"name": "slam-x", "version": 3} and stored["session"]["operator"] == "robot-7"
    assert stored["coverage"]["sensor"] == "lidar" and stored["observations"][0]["mask_area_px"] == 1234


@pytest.fixture
def room(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A memory of session 1, with the files in the working folder (named relatively, as a user would)."""
    monkeypatch.chdir(tmp_path)
    write(tmp_path, "s1.json", doc(1))
    assert main(["ingest", "--memory", "mem", "s1.json"]) == 0
    return tmp_path


def _export() -> str:
    with SqliteStore(Path("mem"), read_only=True) as store:
        return store.export().model_dump_json()


def test_an_observation_id_already_in_memory_is_refused_naming_both_files(
    room: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = _export()
    write(room, "s2.json", doc(2, prefix="S1"))  # session 2 reuses session 1's ids
    capsys.readouterr()
    assert main(["ingest", "--memory", "mem", "s2.json"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("ltmem ingest: error: s2.json: field 'observations[0].id': observation id 'S1/mug'")
    assert f"already in memory, from {room / 's1.json'} (session 1)" in err
    assert _export() == before


def test_two_new_files_sharing_an_id_are_refused_naming_both(room: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = _export()
    write(room, "s2.json", doc(2))
    write(room, "s3.json", doc(3, prefix="S2"))
    capsys.readouterr()
    assert main(["ingest", "--memory", "mem", "s2.json", "s3.json"]) == 1
    err = capsys.readouterr().err
    assert "s3.json: field 'observations[0].id': observation id 'S2/mug' is also in s2.json (session 2)" in err
    assert _export() == before


def test_replacing_a_session_may_keep_its_own_ids(room: Path) -> None:
    d = doc(1)
    d["observations"][0]["centroid"] = [0.1, 0.0, 0.8]
    write(room, "s1-fixed.json", d)
    assert main(["ingest", "--memory", "mem", "--replace", "s1-fixed.json"]) == 0


def test_errors_name_a_file_as_the_user_gave_it(room: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = doc(2)
    d["observations"][0]["image"] = "frames/none.png"
    write(room, "s2.json", d)
    capsys.readouterr()
    assert main(["ingest", "--memory", "mem", "s2.json"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("ltmem ingest: error: s2.json: field 'observations[0].image': image 'frames/none.png'"), err
    assert str(room) not in err
