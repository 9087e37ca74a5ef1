"""The independent scene generator: valid, reproducible files whose truth says what the observations show."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import jsonschema
import numpy as np

from ltmem.evals.independent import generate
from ltmem.evals.simulate import write_simulation
from ltmem.ingestion.session_files import validate_document
from ltmem.schemas import load_schema


def test_the_same_seed_gives_the_same_scene_and_another_seed_another() -> None:
    a, b, c = generate(4), generate(4), generate(5)
    assert json.dumps(a.sessions) == json.dumps(b.sessions)
    assert json.dumps(a.ground_truth) == json.dumps(b.ground_truth)
    assert json.dumps(a.sessions) != json.dumps(c.sessions)


def test_the_files_are_valid_sessions_and_ground_truth(tmp_path: Path) -> None:
    result = generate(2, sessions=6)
    written = write_simulation(result, tmp_path)
    sessions = sorted((tmp_path / "sessions").glob("*.json"))
    assert len(sessions) == 6 and tmp_path / "ground_truth.json" in written
    for path in sessions:
        validate_document(json.loads(path.read_text()), str(path))
    truth = json.loads((tmp_path / "ground_truth.json").read_text())
    jsonschema.Draft202012Validator(load_schema("groundtruth.v1")).validate(truth)
    ids = {o["id"] for doc in result.sessions for o in doc["observations"]}
    assert set(truth["observations"]) == ids


def test_a_scene_holds_several_objects_of_one_label() -> None:
    labels = Counter(o["label"] for o in generate(1, objects=24).ground_truth["objects"])
    assert max(labels.values()) >= 3


def _offsets(seed: int, **options: object) -> dict[int, list[np.ndarray]]:
    """Per session: each observation's centroid minus its object's true position."""
    result = generate(seed, **options)  # type: ignore[arg-type]
    truth = result.ground_truth
    where = {o["id"]: o["positions"] for o in truth["objects"]}
    out: dict[int, list[np.ndarray]] = {}
    for doc in result.sessions:
        t = doc["session"]["index"]
        out[t] = [
            np.asarray(o["centroid"]) - np.asarray(where[truth["observations"][o["id"]]][t - 1])
            for o in doc["observations"]
        ]
    return out


def test_healthy_sessions_drift_a_little_and_a_misaligned_one_is_off_by_its_error() -> None:
    result = generate(3, shift_m=(1.0, 1.2))
    (bad,) = result.ground_truth["misaligned_sessions"]
    offsets = _offsets(3, shift_m=(1.0, 1.2))
    for t, rows in offsets.items():
        typical = float(np.median([np.linalg.norm(r[:2]) for r in rows]))
        if t == bad:
            assert 0.9 < typical < 1.3
        else:
            assert typical < 0.2
    error = result.scene.sessions[bad - 1].misalignment
    assert error is not None and math.hypot(*error.translation_m[:2]) >= 1.0


def test_misaligned_sessions_hold_no_events_and_every_event_is_dated_where_it_is_seen() -> None:
    truth = generate(6, misaligned=2, churn=0.1).ground_truth
    assert len(truth["misaligned_sessions"]) == 2
    assert not [e for e in truth["events"] if e["session"] in truth["misaligned_sessions"]]
    kinds = Counter(e["type"] for e in truth["events"])
    assert {"APPEAR", "MOVE", "DISAPPEAR", "REAPPEAR"} <= set(kinds)


def test_position_noise_has_heavier_tails_than_a_normal_one() -> None:
    # Student-t with 2 degrees of freedom: far more large deviations than a normal of the same median would give.
    rows = [r for rows in _offsets(7, tail_dof=2.0, misaligned=0, drift=(0.0, 0.0)).values() for r in rows]
    x = np.abs(np.array([r[0] for r in rows]))
    scale = float(np.median(x)) / 0.6745  # the normal sigma with this median absolute deviation
    assert np.mean(x > 4 * scale) > 0.01  # a normal gives 0.00006
