"""Replaying the authors' published Lab-L memory reproduces the paper's own facts."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ltmem.commands.shipped import Ingestor
from ltmem.evals.ltmem_demo import sessions_from_memory
from ltmem.ingestion.session_files import session_from_document
from ltmem.memory.engine import process_session
from ltmem.memory.integrity import RigidCorrection
from ltmem.memory.state import EnvironmentState
from ltmem.store.sqlite import SqliteStore
from ltmem.store.vectors import ChromaIndex


def replay(demo: Path, env: str, mem: Path) -> dict:  # type: ignore[type-arg]
    docs = [session_from_document(d) for d in sessions_from_memory(env, demo)]
    with SqliteStore(mem) as store:
        Ingestor(store, index=ChromaIndex(mem)).ingest(docs)
        return store.export().model_dump(mode="json")


def test_lab_l_replay_reproduces_the_papers_facts(demo_data: Path, tmp_path: Path) -> None:
    ex = replay(demo_data, "lab-l", tmp_path / "mem")
    by_label = {t["label"]: t for t in ex["tracks"]}
    assert len(by_label) == len(ex["tracks"]) == 10, "each real object keeps one identity"
    appear = {
        t["label"]: min(e["session"] for e in ex["events"] if e["track_id"] == t["track_id"] and e["type"] == "APPEAR")
        for t in ex["tracks"]
    }
    assert appear["scissor"] == 3
    assert all(s == 1 for label, s in appear.items() if label != "scissor")
    most = max(ex["tracks"], key=lambda t: t["move_count"])
    assert most["label"] == "brown basket"
    assert most["move_count"] >= 4
    assert sorted(t["move_count"] for t in ex["tracks"])[-2] < most["move_count"]
    least = sorted(ex["tracks"], key=lambda t: t["volatility"])[:3]
    assert "printer" in {t["label"] for t in least}
    assert not any(s["held"] for s in ex["sessions"]), "the paper's SLAM alignment held no session"


def test_lab_s_robot_dog_moves_at_sessions_6_and_9(demo_data: Path, tmp_path: Path) -> None:
    ex = replay(demo_data, "lab-s", tmp_path / "mem")
    dog = next(t for t in ex["tracks"] if t["label"] == "robot dog")
    moves = [e["session"] for e in ex["events"] if e["track_id"] == dog["track_id"] and e["type"] == "MOVE"]
    assert moves == [6, 9]


def test_a_session_of_the_real_labs_turned_about_their_vertical_is_held(demo_data: Path) -> None:
    # The labs' frame is y up (their places spread 0.4-0.8 m in y, metres in x and z). A 15 degree yaw error about y,
    # applied to one session at a time, must be held; fitted about z, 3 of 16 were.
    turn = RigidCorrection(math.radians(15.0), (0.0, 0.0, 0.0), up_axis=1)
    for env in ("lab-s", "lab-l"):
        for bad in (4, 8):
            state = EnvironmentState(env)
            for doc in sessions_from_memory(env, demo_data):
                if doc["session"]["index"] == bad:
                    for o in doc["observations"]:
                        o["centroid"] = [float(v) for v in turn.apply(np.array([o["centroid"]]))[0]]
                out = process_session(state, session_from_document(doc).session)
                state = out.state
                if doc["session"]["index"] == bad:
                    assert out.record.held, (env, bad, out.record.integrity)
                    assert out.record.integrity["up_axis"] == "y"
                    assert abs(out.record.integrity["yaw_deg"]) == pytest.approx(15.0, abs=3.0)
                    break
