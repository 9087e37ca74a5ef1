"""A scene written y up is remembered as the same scene written z up: the memory learns its vertical axis."""

from __future__ import annotations

from pathlib import Path

import pytest

from ltmem.config import AlignmentConfig, Config
from ltmem.evals import scoring
from ltmem.evals.simulate import simulate, write_simulation
from ltmem.ingestion.session_files import session_from_document
from ltmem.memory.engine import process_session
from ltmem.memory.state import EnvironmentState


def test_a_y_up_scene_is_remembered_as_its_z_up_self(tmp_path: Path) -> None:
    runs = {}
    for up in ("z", "y"):
        write_simulation(simulate(2, misalign_yaw_deg=6.0, up_axis=up), tmp_path / up)
        scenario = scoring.load_scenario(tmp_path / up)
        runs[up] = scoring.run_method(scenario, "full", tmp_path / f"mem-{up}", use_chroma=False, questions=False)
    z, y = runs["z"], runs["y"]
    misaligned = set(simulate(2, misalign_yaw_deg=6.0).ground_truth["misaligned_sessions"])
    held = {up: {s["index"] for s in run.export["sessions"] if s["held"]} for up, run in runs.items()}
    # The yaw turns about y in the y-up frame and is held there as it is in the z-up one.
    assert held["y"] == held["z"] == misaligned
    assert y.events.f1 == z.events.f1
    assert [(e["type"], e["session"]) for e in y.export["events"]] == [
        (e["type"], e["session"]) for e in z.export["events"]
    ]


def test_a_y_up_session_realigned_lands_where_its_z_up_self_does() -> None:
    # --realign undoes the correction in the frame's own axes: the corrected y-up session is the z-up one permuted.
    config = Config(alignment=AlignmentConfig(realign=True))
    places = {}
    for up in ("z", "y"):
        sim = simulate(2, misalign_yaw_deg=6.0, up_axis=up)
        bad = sim.ground_truth["misaligned_sessions"][0]
        state = EnvironmentState(sim.sessions[0]["environment"])
        for doc in sim.sessions:
            out = process_session(state, session_from_document(doc).session, config=config)
            state = out.state
            if doc["session"]["index"] == bad:
                assert out.record.integrity is not None and out.record.integrity["status"] == "realigned"
        places[up] = {t.label + t.track_id: t.position for t in state.tracks.values()}
    assert places["y"].keys() == places["z"].keys()
    for key, p in places["z"].items():
        assert places["y"][key] == pytest.approx([p[1], p[2], p[0]], abs=1e-6)
