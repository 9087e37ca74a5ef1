"""What the reasoning layer learns and decides reaches the user: the ingest line, the export, the session tools.

Real SQLite store and Chroma collection, through the CLI as a user runs it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from support.scenes import look, obs, session_doc

from ltmem.cli import main

NAMES = ["fridge", "sofa", "printer", "shelf", "desk", "cabinet"]
PLACES = {n: (1.0 + k, 1.0 + (k % 3) * 1.5, 0.5) for k, n in enumerate(NAMES)}


def frame_error(p: tuple[float, float, float], yaw_deg: float, shift: tuple[float, float]) -> tuple[float, ...]:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return (c * p[0] - s * p[1] + shift[0], s * p[0] + c * p[1] + shift[1], p[2])


def scene() -> list[dict]:
    docs = []
    for k in range(1, 5):
        rows = []
        for i, n in enumerate(NAMES):
            at = PLACES[n] if k != 3 else frame_error(PLACES[n], 5.0, (0.8, -0.4))
            label = "FRIDGE" if (n == "fridge" and k == 2) else n
            rows.append(obs(f"{k}/{n}", label, at, look(10 + i, like=look(40 + i), cos=0.98)))
        docs.append(session_doc(k, rows))
    return docs


def write(folder: Path, docs: list[dict]) -> list[str]:
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for d in docs:
        p = folder / f"s{d['session']['index']:02d}.json"
        p.write_text(json.dumps(d))
        out.append(str(p))
    return out


@pytest.fixture
def ingested(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[Path, str]:
    mem = tmp_path / "mem"
    assert main(["ingest", "--memory", str(mem), *write(tmp_path / "in", scene())]) == 0
    return mem, capsys.readouterr().out


def test_the_ingest_line_states_each_sessions_integrity(ingested: tuple[Path, str]) -> None:
    _, out = ingested
    lines = out.splitlines()
    assert "integrity: unverifiable (first session of the environment)" in lines[0]
    assert "integrity: verified (6 anchors" in lines[1]
    assert "integrity: held (alignment failure: shift" in lines[2] and "yaw 5.0 deg" in lines[2]
    assert "integrity: verified" in lines[3]


def test_a_label_variant_joins_its_track_and_is_recorded(ingested: tuple[Path, str], capsys) -> None:  # type: ignore[no-untyped-def]
    mem, _ = ingested
    assert main(["export", "--memory", str(mem)]) == 0
    doc = json.loads(capsys.readouterr().out)
    fridge = [t for t in doc["tracks"] if t["label"] == "fridge"]
    assert len(doc["tracks"]) == 6 and len(fridge) == 1  # "FRIDGE" started no track of its own
    assert fridge[0]["label_variants"] == ["FRIDGE"]
    assert {e["type"] for e in doc["events"]} <= {"APPEAR", "NONE", "ALIGNMENT_FAILURE"}  # nothing DISAPPEARed
    held = [s for s in doc["sessions"] if s["held"]]
    assert [s["index"] for s in held] == [3] and held[0]["integrity"]["status"] == "held"
    assert held[0]["integrity"]["yaw_deg"] == pytest.approx(5.0, abs=0.3)
    (cal,) = doc["calibration"]
    assert cal["environment"] == "room" and cal["appearance"]["positives"] > 0
    assert 0.0 <= cal["appearance"]["informativeness"] <= 1.0
    # The reading relabelling asks (appearance against objects of other labels only), trusted in this room.
    across = cal["across_labels"]
    assert across["auc"] > 0.5 and across["informativeness"] > max(0.5, cal["appearance"]["informativeness"])


def test_session_tools_show_the_integrity_outcome(ingested: tuple[Path, str], capsys) -> None:  # type: ignore[no-untyped-def]
    mem, _ = ingested
    assert main(["tool", "list_sessions", "--memory", str(mem)]) == 0
    sessions = json.loads(capsys.readouterr().out)["sessions"]
    assert [s["integrity"]["status"] for s in sessions] == ["unverifiable", "verified", "held", "verified"]
    assert "shift_m" in sessions[2]["integrity"] and "shift_m" not in sessions[1]["integrity"]
    assert main(["tool", "session_stats", "--memory", str(mem)]) == 0
    stats = json.loads(capsys.readouterr().out)["sessions"]
    assert stats[2]["integrity"]["status"] == "held" and stats[2]["held"] is True


def test_realign_corrects_the_session_instead_of_holding_it(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    mem = tmp_path / "mem"
    assert main(["ingest", "--realign", "--memory", str(mem), *write(tmp_path / "in", scene())]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "integrity: realigned (corrected: shift" in lines[2]
    assert main(["export", "--memory", str(mem)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert not any(s["held"] for s in doc["sessions"])
    assert doc["sessions"][2]["integrity"]["status"] == "realigned"
    types = {e["type"] for e in doc["events"] if e["session"] == 3}
    assert types == {"NONE"}  # corrected, every object is where it was


def test_the_query_side_names_objects_by_the_same_label_compatibility(ingested: tuple[Path, str], capsys) -> None:  # type: ignore[no-untyped-def]
    mem, _ = ingested
    assert main(["tool", "get_live", "--memory", str(mem), "--args", '{"object": "refrigerator"}']) == 0
    (obj,) = json.loads(capsys.readouterr().out)["objects"]
    assert obj["label"] == "fridge"  # a synonym, as re-identification would take it
    assert main(["tool", "get_live", "--memory", str(mem), "--args", '{"object": "couch"}']) == 0
    assert [o["label"] for o in json.loads(capsys.readouterr().out)["objects"]] == ["sofa"]
