"""The scene simulator: reproducible, valid files, and ground truth that matches what was observed."""

from __future__ import annotations

import json
import math
import re
from collections import Counter
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest

from ltmem.cli import main
from ltmem.errors import InputError
from ltmem.evals.catalog import MIN_MOVE_M, position_sigma_m
from ltmem.evals.groundtruth import observed, placements_by_object
from ltmem.evals.qa import QA_TYPES, TEMPLATES
from ltmem.evals.simulate import SimulationResult, apply_misalignment, simulate, write_simulation
from ltmem.ingestion.session_files import validate_document
from ltmem.schemas import load_schema

LAB_TYPES = [t for t in QA_TYPES if t not in ("busiest_session", "quietest_session")]
SEEDS = range(6)


@pytest.fixture(scope="module")
def lab() -> SimulationResult:
    return simulate(0)


@pytest.fixture(scope="module")
def labs() -> list[SimulationResult]:
    # The scripting rules without the default's hidden changes (those are dated to the next session that can see
    # them, tested with the stress options below): every change is then visible where it happens.
    return [simulate(seed, unobserved_changes=False, change_in_misaligned=False) for seed in SEEDS]


@pytest.fixture(scope="module")
def parking() -> SimulationResult:
    return simulate(0, scene="parking")


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*.json"))}


def _observed_objects(result: SimulationResult, index: int) -> list[str]:
    doc = result.sessions[index - 1]
    return [result.ground_truth["observations"][o["id"]] for o in doc["observations"]]


def test_the_same_seed_writes_identical_files_and_another_seed_different_ones(tmp_path: Path) -> None:
    write_simulation(simulate(5), tmp_path / "a")
    write_simulation(simulate(5), tmp_path / "b")
    write_simulation(simulate(6), tmp_path / "c")
    a, b, c = (_files(tmp_path / x) for x in "abc")
    assert a == b
    assert set(a) == set(c) and a != c
    assert sorted(a)[-1] == "sessions/lab-sim-s10.json" and "ground_truth.json" in a


def test_every_session_document_validates_against_the_session_schema(
    labs: list[SimulationResult], parking: SimulationResult
) -> None:
    for result in [*labs, parking]:
        for doc in result.sessions:
            session = validate_document(doc, f"{doc['environment']}-S{doc['session']['index']}")
            assert session.observations, "every session observes something"
            times = [d["session"]["recorded_at"] for d in result.sessions]
        assert times == sorted(times) and len(set(times)) == len(times)


def test_the_ground_truth_validates_against_its_schema(labs: list[SimulationResult], parking: SimulationResult) -> None:
    validator = jsonschema.Draft202012Validator(load_schema("groundtruth.v1"))
    for result in [*labs, parking]:
        errors = [e.message for e in validator.iter_errors(result.ground_truth)]
        assert errors == []
    broken = json.loads(json.dumps(labs[0].ground_truth))
    broken["qa"][0]["answer"] = {"session": "three"}
    assert list(validator.iter_errors(broken))


def test_observation_ids_do_not_reveal_the_object(lab: SimulationResult) -> None:
    gt = lab.ground_truth
    assert set(gt["observations"]) == {o["id"] for d in lab.sessions for o in d["observations"]}
    for doc in lab.sessions:
        ids = [o["id"] for o in doc["observations"]]
        assert ids == [f"S{doc['session']['index']}/o{k}" for k in range(len(ids))]
    orders = [_observed_objects(lab, s.index) for s in lab.scene.sessions]
    assert len({tuple(sorted(o)) for o in orders}) < len({tuple(o) for o in orders}), "order is shuffled per session"


def test_events_are_exactly_the_state_changes_of_the_placements(labs: list[SimulationResult]) -> None:
    for result in labs:
        scene, gt = result.scene, result.ground_truth
        cls = {o.id: o.volatility_class for o in scene.objects}
        misaligned = set(gt["misaligned_sessions"])
        seen: dict[str, list[Any]] = {}
        expected: set[tuple[str, int, str]] = set()
        for s in scene.sessions:
            if s.index in misaligned:
                continue
            now = placements_by_object(s)
            for o in scene.objects:
                pos = now[o.id].position if o.id in now else None
                history = seen.setdefault(o.id, [])
                if pos is not None and not any(p is not None for p in history):
                    expected.add((o.id, s.index, "APPEAR"))
                elif history and history[-1] is not None and pos is None:
                    expected.add((o.id, s.index, "DISAPPEAR"))
                elif history and history[-1] is None and pos is not None:
                    expected.add((o.id, s.index, "REAPPEAR"))
                elif history and pos is not None and history[-1] != pos:
                    expected.add((o.id, s.index, "MOVE"))
                history.append(pos)
        assert {(e["object"], e["session"], e["type"]) for e in gt["events"]} == expected
        for e in gt["events"]:
            assert e["session"] not in misaligned
            if e["type"] == "MOVE":
                assert cls[e["object"]] != "static"
                assert math.dist(e["position"], e["previous_position"]) >= MIN_MOVE_M[cls[e["object"]]] - 1e-3


def test_default_lab_scenes_script_every_event_type_and_late_appearances(labs: list[SimulationResult]) -> None:
    for result in labs:
        types = Counter(e["type"] for e in result.ground_truth["events"])
        assert {"APPEAR", "MOVE", "DISAPPEAR", "REAPPEAR"} <= set(types)
        assert any(e["type"] == "APPEAR" and e["session"] > 1 for e in result.ground_truth["events"])
        classes = {o.volatility_class for o in result.scene.objects}
        assert classes == {"static", "semi-static", "volatile"}


def test_semi_static_objects_move_once_or_twice_and_static_ones_never(labs: list[SimulationResult]) -> None:
    semi: list[int] = []
    for result in labs:
        moves = Counter(e["object"] for e in result.ground_truth["events"] if e["type"] == "MOVE")
        for o in result.scene.objects:
            if o.volatility_class == "static":
                assert moves[o.id] == 0
            elif o.volatility_class == "semi-static":
                assert moves[o.id] <= 2
                semi.append(moves[o.id])
    # a move scheduled for the last session may find no feasible place and lapse, rarely
    assert sum(1 for n in semi if n >= 1) >= 0.9 * len(semi)


def test_misaligned_sessions_repeat_the_previous_placements_through_an_offset(labs: list[SimulationResult]) -> None:
    for result in labs:
        gt = result.ground_truth
        assert len(gt["misaligned_sessions"]) == 1 and gt["misaligned_sessions"][0] >= 3
        for index in gt["misaligned_sessions"]:
            session, before = result.scene.sessions[index - 1], result.scene.sessions[index - 2]
            assert session.misalignment is not None
            assert session.placements == before.placements
            assert not [e for e in gt["events"] if e["session"] == index]
            t = session.misalignment.translation_m
            assert 0.5 <= math.hypot(t[0], t[1]) <= 0.81
            shift = session.misalignment
            offsets = [math.dist(apply_misalignment(shift, p.position), p.position) for p in before.placements]
            assert min(offsets) > 0.3
            # what the session reports is, on average, that far off the truth
            truth = placements_by_object(session)
            doc = result.sessions[index - 1]
            error = [math.dist(o["centroid"], truth[gt["observations"][o["id"]]].position) for o in doc["observations"]]
            assert float(np.median(error)) > 0.3


def test_objects_outside_the_coverage_produce_no_observation(labs: list[SimulationResult]) -> None:
    partial = 0
    for result in labs:
        for s in result.scene.sessions:
            seen = Counter(_observed_objects(result, s.index))
            for p in s.placements:
                assert seen[p.object_id] == (1 if observed(s, p.position) else 0)
            assert sum(seen.values()) == sum(1 for p in s.placements if observed(s, p.position))
            doc = result.sessions[s.index - 1]
            assert [tuple(b) for b in doc["coverage"]["boxes"]] == [tuple(b) for b in s.coverage]
            hidden = [p for p in s.placements if not observed(s, p.position)]
            partial += bool(hidden)
            assert s.index > 1 or not hidden, "session 1 observes everything"
    assert partial >= 3, "some sessions leave objects unobserved"


def test_no_change_is_scripted_where_the_session_could_not_see_it(labs: list[SimulationResult]) -> None:
    for result in labs:
        for e in result.ground_truth["events"]:
            session = result.scene.sessions[e["session"] - 1]
            for key in ("position", "previous_position"):
                if e[key] is not None:
                    assert observed(session, tuple(e[key])), (e, key)


def test_twins_share_a_label_and_a_look_and_stay_two_metres_apart(labs: list[SimulationResult]) -> None:
    for result in labs:
        by_label: dict[str, list[Any]] = {}
        for o in result.scene.objects:
            by_label.setdefault(o.label, []).append(o)
        twins = [
            group
            for group in by_label.values()
            if len(group) == 2 and float(np.dot(group[0].appearance, group[1].appearance)) > 0.98
        ]
        assert len(twins) == 1
        a, b = twins[0]
        for s in result.scene.sessions:
            now = placements_by_object(s)
            if a.id in now and b.id in now:
                assert math.dist(now[a.id].position[:2], now[b.id].position[:2]) >= 2.0


def test_appearance_follows_the_cosine_design(lab: SimulationResult) -> None:
    objects = {o.id: np.asarray(o.appearance) for o in lab.scene.objects}
    truth = lab.ground_truth["observations"]
    cos = [
        float(np.dot(o["embedding"], objects[truth[o["id"]]]) / np.linalg.norm(o["embedding"]))
        for d in lab.sessions
        for o in d["observations"]
    ]
    assert 0.93 <= float(np.mean(cos)) <= 0.97
    labels = Counter(o.label for o in lab.scene.objects)
    shared = [
        float(np.dot(objects[a.id], objects[b.id]))
        for a in lab.scene.objects
        for b in lab.scene.objects
        if a.id < b.id and a.label == b.label
    ]
    assert any(0.5 <= c <= 0.85 for c in shared), "two different objects of one label"
    assert max(labels.values()) == 2


def test_position_noise_grows_with_object_size(labs: list[SimulationResult]) -> None:
    small: list[float] = []
    large: list[float] = []
    for result in labs:
        objects = {o.id: o for o in result.scene.objects}
        for s, doc in zip(result.scene.sessions, result.sessions, strict=True):
            if s.misalignment is not None:
                continue
            truth = placements_by_object(s)
            for o in doc["observations"]:
                oid = result.ground_truth["observations"][o["id"]]
                err = math.dist(o["centroid"][:2], truth[oid].position[:2])
                size = max(objects[oid].size_m)
                (large if size >= 1.5 else small if size < 0.5 else []).append(err)
    assert float(np.median(small)) < 0.06
    assert float(np.median(large)) > 2.5 * float(np.median(small))


def test_noise_zero_observes_the_true_positions_exactly() -> None:
    result = simulate(2, noise=0.0, misaligned=0)
    for s, doc in zip(result.scene.sessions, result.sessions, strict=True):
        truth = placements_by_object(s)
        for o in doc["observations"]:
            oid = result.ground_truth["observations"][o["id"]]
            assert o["centroid"] == pytest.approx(truth[oid].position, abs=1e-4)


def test_qa_covers_every_lab_type_with_answers_in_the_right_shape(labs: list[SimulationResult]) -> None:
    counts: Counter[str] = Counter()
    for result in labs:
        qa = result.ground_truth["qa"]
        assert len(qa) >= 40
        assert len({q["id"] for q in qa}) == len(qa)
        counts.update(q["type"] for q in qa)
        for q in qa:
            _check_answer_shape(q["type"], q["answer"], result.ground_truth["sessions"])
            for alt in q.get("accept", []):
                _check_answer_shape(q["type"], alt, result.ground_truth["sessions"])
    assert set(LAB_TYPES) <= set(counts)


def _check_answer_shape(qtype: str, answer: dict[str, Any], sessions: int) -> None:
    def vec(v: Any) -> bool:
        return isinstance(v, list) and len(v) == 3 and all(isinstance(x, float | int) for x in v)

    if qtype in ("first_appearance", "last_move", "last_seen", "busiest_session", "quietest_session"):
        assert set(answer) == {"session"} and (answer["session"] is None or 1 <= answer["session"] <= sessions)
    elif qtype == "event_at":
        assert set(answer) == {"session", "event", "from", "to"}
        assert answer["event"] in ("APPEAR", "DISAPPEAR", "MOVE", "NONE", "REAPPEAR")
        assert all(answer[k] is None or vec(answer[k]) for k in ("from", "to"))
        if answer["event"] in ("MOVE", "REAPPEAR"):
            assert vec(answer["from"]) and vec(answer["to"])
    elif qtype in ("moved_at", "present_at", "reappeared_at", "stayed_at", "same_location", "landmark"):
        assert set(answer) == {"value"} and isinstance(answer["value"], bool)
    elif "candidates" in answer:  # a shared label: one answer per object
        assert qtype in ("move_count", "current_location") and len(answer["candidates"]) >= 2
        for each in answer["candidates"]:
            _check_answer_shape(qtype, each, sessions)
    elif qtype == "move_count":
        assert set(answer) == {"count"} and isinstance(answer["count"], int)
    elif qtype in ("most_moved", "most_stable"):
        assert set(answer) == {"object", "track_id", "count"} and answer["track_id"] is None
    elif qtype == "current_location":
        assert set(answer) == {"position", "as_of_session"} and vec(answer["position"])
    elif qtype == "trajectory":
        rows = answer["positions"]
        assert [r["session"] for r in rows] == list(range(1, sessions + 1))
        assert all(r["present"] == (r["position"] is not None) for r in rows)
    elif qtype == "session_diff":
        assert set(answer) == {"session_from", "session_to", "total", "changes"}
        assert 1 <= answer["session_from"] < answer["session_to"] <= sessions
        assert answer["total"] == sum(len(v) for v in answer["changes"].values())
        assert set(answer["changes"]) <= {"APPEAR", "DISAPPEAR", "MOVE", "REAPPEAR"}
        assert all(
            answer["session_from"] < c["session"] <= answer["session_to"] for v in answer["changes"].values() for c in v
        )
    elif qtype == "inventory":
        assert set(answer) == {"as_of_session", "count"} and answer["as_of_session"] == sessions
    elif qtype == "disappearance":
        assert set(answer) == {"sessions", "reappeared", "present_now"} and isinstance(answer["present_now"], bool)
    elif qtype == "stable_set":
        assert set(answer) == {"moves", "objects"} and answer["objects"]
    elif qtype == "present_during":
        assert set(answer) == {"session_from", "session_to", "value"}
        assert answer["session_from"] < answer["session_to"] and isinstance(answer["value"], bool)
    elif qtype == "missing_set":
        assert set(answer) == {"objects"}
        rows = answer["objects"]
        assert all(set(o) == {"object", "track_id", "session"} and 1 < o["session"] <= sessions for o in rows)
    elif qtype == "sessions":
        assert set(answer) == {"count", "held"} and answer["count"] == sessions
        assert all(1 < k <= sessions for k in answer["held"])  # the first session is never misaligned
    else:
        raise AssertionError(qtype)


def test_qa_answers_agree_with_the_ground_truth(labs: list[SimulationResult]) -> None:
    for result in labs:
        gt = result.ground_truth
        label_of = {o["id"]: o["label"] for o in gt["objects"]}
        unique = {label for label, n in Counter(label_of.values()).items() if n == 1}
        events = {(label_of[e["object"]], e["session"]): e["type"] for e in gt["events"]}
        moves = Counter(label_of[e["object"]] for e in gt["events"] if e["type"] == "MOVE")
        object_moves = Counter(e["object"] for e in gt["events"] if e["type"] == "MOVE")
        for q in gt["qa"]:
            named = [label for label in unique if f"the {label}" in q["question"]]
            if "candidates" in q["answer"]:  # a label several objects share, answered per object
                shared = [label for label in set(label_of.values()) - unique if f"the {label}" in q["question"]]
                assert shared and len(q["answer"]["candidates"]) == Counter(label_of.values())[max(shared, key=len)]
                continue
            aggregate = ("most_moved", "most_stable", "session_diff", "inventory", "stable_set", "missing_set")
            aggregate += ("sessions",)
            if q["type"] not in aggregate:
                assert named, f"asks about an object with a unique label: {q['question']}"
            held = set(_sessions_in(q["question"])) & set(gt["misaligned_sessions"])
            if held:  # a held session: nothing is dated to it, but presence is known
                assert q["type"] in ("moved_at", "present_at"), q["question"]
                assert q["type"] == "present_at" or q["answer"] == {"value": False}
                continue
            if q["type"] == "moved_at":
                label, t = max(named, key=len), _sessions_in(q["question"])[0]
                assert q["answer"]["value"] == (events.get((label, t)) == "MOVE")
            if q["type"] == "move_count":
                assert q["answer"]["count"] == moves[max(named, key=len)]
            if q["type"] == "missing_set":  # gone: the latest presence event is a DISAPPEAR
                latest: dict[str, dict[str, Any]] = {}
                for e in gt["events"]:
                    if e["type"] in ("APPEAR", "DISAPPEAR", "REAPPEAR"):
                        latest[e["object"]] = e
                gone = sorted((label_of[o], e["session"]) for o, e in latest.items() if e["type"] == "DISAPPEAR")
                assert sorted((o["object"], o["session"]) for o in q["answer"]["objects"]) == gone
            if q["type"] == "sessions":  # the misaligned sessions are the ones to hold
                assert q["answer"] == {"count": gt["sessions"], "held": sorted(gt["misaligned_sessions"])}
            if q["type"] == "last_seen":
                label = max(named, key=len)
                oid = next(o for o, lab in label_of.items() if lab == label)
                seen = [t for t, p in enumerate(_positions(gt, oid), start=1) if p is not None]
                assert q["answer"]["session"] is not None and q["answer"]["session"] <= max(seen)
            if q["type"] == "most_moved":
                top = object_moves.most_common(1)[0][1]
                leaders = {label_of[o] for o, n in object_moves.items() if n == top}
                assert q["answer"]["count"] == top and q["answer"]["object"] in leaders
                assert set(q.get("tied", [q["answer"]["object"]])) == leaders  # a tie names every leader


def test_answers_with_positions_concern_only_objects_located_within_the_tolerance(
    labs: list[SimulationResult],
) -> None:
    for result in labs:
        labels = {o.label: o for o in result.scene.objects}
        asked = 0
        for q in result.ground_truth["qa"]:
            if q["type"] in ("current_location", "trajectory") or (
                q["type"] == "event_at" and (q["answer"]["from"] or q["answer"]["to"])
            ):
                named = [o for label, o in labels.items() if f"the {label}" in q["question"]]
                obj = max(named, key=lambda o: len(o.label))
                assert position_sigma_m(obj.size_m) <= 0.1, q["question"]
                asked += 1
        assert asked >= 8


def _positions(gt: dict[str, Any], oid: str) -> list[Any]:
    return next(o["positions"] for o in gt["objects"] if o["id"] == oid)


def _sessions_in(question: str) -> list[int]:
    return [int(n) for n in re.findall(r"(?:Session |S)(\d+)", question)]


def test_parking_occupancy_varies_with_day_and_time_and_has_one_busiest_and_one_quietest(
    parking: SimulationResult,
) -> None:
    gt = parking.ground_truth
    assert gt["environment"] == "parking" and gt["misaligned_sessions"] == []
    counts = [len(s.placements) for s in parking.scene.sessions]
    assert max(counts) - min(counts) >= 8
    assert {o["label"] for o in gt["objects"]} == {"car"}
    assert sorted(counts).count(max(counts)) == 1 and sorted(counts).count(min(counts)) == 1
    answers = {q["type"]: q["answer"]["session"] for q in gt["qa"]}
    assert counts[answers["busiest_session"] - 1] == max(counts)
    assert counts[answers["quietest_session"] - 1] == min(counts)
    assert {q["question"] for q in gt["qa"]} == set(TEMPLATES["busiest_session"] + TEMPLATES["quietest_session"])
    weekday_morning = [
        n
        for n, s in zip(counts, parking.scene.sessions, strict=True)
        if s.metadata["weekday"] not in ("Sat", "Sun") and s.metadata["time_of_day"] == "morning"
    ]
    evening = [n for n, s in zip(counts, parking.scene.sessions, strict=True) if s.metadata["time_of_day"] == "evening"]
    if weekday_morning and evening:
        assert max(weekday_morning) > min(evening)


def test_parameters_change_the_difficulty() -> None:
    easy = simulate(4, misaligned=0, twins=0, occlusion=0.0, objects=8, sessions=6)
    assert len(easy.scene.objects) == 8 and len(easy.sessions) == 6
    assert easy.ground_truth["misaligned_sessions"] == []
    assert all(len(s.coverage) == 1 for s in easy.scene.sessions)
    hard = simulate(4, misaligned=2, twins=2, objects=16, sessions=12)
    assert len(hard.ground_truth["misaligned_sessions"]) == 2
    assert len(hard.scene.objects) == 16
    assert len(hard.sessions[0]["observations"][0]["embedding"]) == 32
    assert len(simulate(4, embedding_dim=64).sessions[0]["observations"][0]["embedding"]) == 64


@pytest.mark.parametrize(
    "kwargs",
    [{"scene": "office"}, {"sessions": 0}, {"noise": -1.0}, {"sessions": 2}, {"objects": 2}, {"twins": 9}],
)
def test_impossible_parameters_raise_a_clear_input_error(kwargs: dict[str, Any]) -> None:
    with pytest.raises(InputError):
        simulate(1, **kwargs)


def test_cli_writes_the_files_and_prints_a_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--seed", "3", "--out", str(tmp_path / "run"), "--sessions", "8"]) == 0
    out = capsys.readouterr().out
    assert "8 sessions" in out and "events:" in out and "QA:" in out
    files = sorted(p.name for p in (tmp_path / "run" / "sessions").iterdir())
    assert files == [f"lab-sim-s{i:02d}.json" for i in range(1, 9)]
    gt = json.loads((tmp_path / "run" / "ground_truth.json").read_text())
    assert gt["schema"] == "ltmem.groundtruth/v1" and gt["sessions"] == 8
    # a shorter run replacing the same folder leaves no stale session files behind
    assert main(["simulate", "--seed", "3", "--out", str(tmp_path / "run"), "--sessions", "5", "--force"]) == 0
    assert len(list((tmp_path / "run" / "sessions").iterdir())) == 5


def test_cli_parking_scene_and_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--seed", "1", "--out", str(tmp_path / "p"), "--scene", "parking"]) == 0
    assert (tmp_path / "p" / "sessions" / "parking-s01.json").is_file()
    assert main(["simulate", "--seed", "1", "--out", str(tmp_path / "x"), "--sessions", "2"]) == 1
    assert "misaligned" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["simulate", "--seed", "1", "--out", str(tmp_path / "y"), "--noise", "-2"])


def test_cli_render_without_a_renderer_fails_clearly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "ltmem.evals.render", None)
    assert main(["simulate", "--seed", "1", "--out", str(tmp_path / "r"), "--render"]) == 1
    assert "ltmem.evals.render" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_simulate_is_listed_in_the_cli_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "simulate" in capsys.readouterr().out


def test_cli_render_hands_the_scene_to_the_renderer(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys
    import types

    calls: list[tuple[Any, Path, int]] = []
    fake = types.ModuleType("ltmem.evals.render")
    fake.render_scene = lambda scene, out, seed: calls.append((scene, out, seed))  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "ltmem.evals.render", fake)
    assert main(["simulate", "--seed", "9", "--out", str(tmp_path / "r"), "--render", "--sessions", "4"]) == 0
    ((scene, out, seed),) = calls
    assert seed == 9 and out == tmp_path / "r" / "recordings"
    assert scene.environment == "lab-sim" and len(scene.sessions) == 4


def test_a_single_session_parking_lot_asks_no_busiest_or_quietest_question() -> None:
    assert simulate(1, scene="parking", sessions=1).ground_truth["qa"] == []


# -- stress options (ltmem eval --stress) --------------------------------------------------------------------------


def _embeddings(result: SimulationResult) -> list[tuple[str, int, np.ndarray]]:
    """(object, session, unit embedding) per observation."""
    truth = result.ground_truth["observations"]
    return [
        (truth[o["id"]], d["session"]["index"], np.asarray(o["embedding"]) / np.linalg.norm(o["embedding"]))
        for d in result.sessions
        for o in d["observations"]
    ]


def _pair_cosines(results: list[SimulationResult]) -> dict[str, list[float]]:
    """Cosines between observations of different sessions: same object, other object of its label, other label."""
    out: dict[str, list[float]] = {"same": [], "label": [], "other": []}
    for result in results:
        labels = {o.id: o.label for o in result.scene.objects}
        rows = _embeddings(result)
        for i, (a, s, e) in enumerate(rows):
            for b, t, f in rows[i + 1 :]:
                if s != t:
                    kind = "same" if a == b else "label" if labels[a] == labels[b] else "other"
                    out[kind].append(float(e @ f))
    return out


def test_stress_options_at_their_defaults_leave_the_output_unchanged() -> None:
    explicit = simulate(
        3,
        appearance_cos=None,
        embedder="default",
        label_variants=0.0,
        misalign_shift_m=None,
        misalign_yaw_deg=None,
        move_range_m=None,
        unobserved_changes=True,
        change_in_misaligned=True,
        twins_mixed=False,
    )
    plain = simulate(3)
    assert explicit.sessions == plain.sessions and explicit.ground_truth == plain.ground_truth


@pytest.mark.parametrize("target", [0.5, 0.8, 0.95])
def test_appearance_cos_sets_the_same_objects_cosine_across_sessions(target: float) -> None:
    cos = _pair_cosines([simulate(seed, appearance_cos=target) for seed in (1, 2)])
    assert float(np.mean(cos["same"])) == pytest.approx(target, abs=0.03)


def test_appearance_and_label_options_keep_the_scene_and_change_only_what_they_say() -> None:
    base = simulate(4)
    for kwargs in ({"appearance_cos": 0.6}, {"label_variants": 0.2}, {"embedder": "clip-like"}):
        varied = simulate(4, **kwargs)
        assert varied.ground_truth["events"] == base.ground_truth["events"]
        for d, e in zip(base.sessions, varied.sessions, strict=True):
            assert [o["centroid"] for o in d["observations"]] == [o["centroid"] for o in e["observations"]]
            changed = {k for a, b in zip(d["observations"], e["observations"], strict=True) for k in a if a[k] != b[k]}
            assert changed <= {"embedding", "label"}


def test_the_clip_like_embedder_keeps_twins_identical() -> None:
    result = simulate(1, embedder="clip-like", twins=2)
    objects = result.scene.objects
    same_label = [
        float(np.dot(a.appearance, b.appearance))
        for a in objects
        for b in objects
        if a.id < b.id and a.label == b.label
    ]
    twins = [c for c in same_label if c > 0.98]
    assert len(twins) == 2 and min(twins) == pytest.approx(0.995, abs=1e-3)


def test_the_clip_like_embedder_makes_appearance_nearly_uninformative() -> None:
    cos = _pair_cosines([simulate(seed, embedder="clip-like", objects=16, twins=0) for seed in (1, 2)])
    assert 0.68 <= float(np.mean(cos["other"])) <= 0.8, "different classes share most of their direction"
    assert 0.74 <= float(np.mean(cos["label"])) <= 0.88, "different objects of one class, higher still"
    same = cos["same"]
    assert float(np.percentile(same, 5)) < 0.7 and float(np.percentile(same, 95)) > 0.92, "the light spreads it"
    assert float(np.mean(same)) - float(np.mean(cos["label"])) < 0.1
    default = _pair_cosines([simulate(1, objects=16, twins=0)])
    assert float(np.mean(default["other"])) < 0.1


def test_label_variants_replace_labels_at_the_rate_with_realistic_variants() -> None:
    from ltmem.evals.label_variants import KIND_WEIGHTS, variants

    for rate in (0.05, 0.2):
        replaced = total = 0
        for seed in (1, 2, 3):
            result = simulate(seed, label_variants=rate)
            labels = {o.id: o.label for o in result.scene.objects}
            assert [o["label"] for o in result.ground_truth["objects"]] == [o.label for o in result.scene.objects]
            for d in result.sessions:
                for o in d["observations"]:
                    canonical = labels[result.ground_truth["observations"][o["id"]]]
                    total += 1
                    if o["label"] != canonical:
                        replaced += 1
                        assert any(o["label"] in variants(canonical, k) for k in KIND_WEIGHTS), o["label"]
        assert replaced / total == pytest.approx(rate, abs=0.04)
    named = ("sofa", "fridge", "trash bin", "white board", "backpack", "mug")
    synonyms = {v for label in named for kind in ("synonym", "spacing") for v in variants(label, kind)}  # type: ignore[arg-type]
    assert {"couch", "refrigerator", "trash can", "whiteboard", "rucksack", "cup"} <= synonyms
    assert variants("fridge", "case")[0] == "FRIDGE" and variants("shelf", "plural") == ("shelves",)


def _misaligned_offsets(result: SimulationResult) -> list[tuple[Any, list[tuple[float, float]]]]:
    """Per misaligned session: (misalignment, [(distance of the true position to the room's centre, offset)])."""
    room = result.scene.room_size_m
    out = []
    for index in result.ground_truth["misaligned_sessions"]:
        session = result.scene.sessions[index - 1]
        truth = placements_by_object(session)
        rows = []
        for o in result.sessions[index - 1]["observations"]:
            p = truth[result.ground_truth["observations"][o["id"]]].position
            rows.append((math.dist(p[:2], (room[0] / 2, room[1] / 2)), math.dist(o["centroid"], p)))
        out.append((session.misalignment, rows))
    return out


def test_yaw_misalignment_rotates_about_the_room_centre_by_the_expected_amounts() -> None:
    result = simulate(5, noise=0.0, misaligned=2, misalign_yaw_deg=6.0)
    offsets = _misaligned_offsets(result)
    assert len(offsets) == 2, "two misaligned sessions in one run"
    for m, rows in offsets:
        assert abs(math.degrees(m.yaw_rad)) == pytest.approx(6.0)
        for r, d in rows:
            assert d == pytest.approx(2 * r * math.sin(math.radians(3.0)), abs=2e-3)  # a chord of angle 6 degrees
    assert max(d for _, rows in offsets for _, d in rows) > 0.3


def test_shift_misalignment_offsets_every_observation_by_the_shift() -> None:
    for shift, yaw in ((1.5, None), (0.3, 15.0)):
        result = simulate(5, noise=0.0, misalign_shift_m=shift, misalign_yaw_deg=yaw)
        ((m, rows),) = _misaligned_offsets(result)
        if yaw is None:
            assert m.yaw_rad == 0.0
            assert all(d == pytest.approx(shift, abs=2e-3) for _, d in rows)
        else:
            chord = [2 * r * math.sin(math.radians(yaw / 2)) for r, _ in rows]
            assert all(abs(d - c) <= shift + 2e-3 for (_, d), c in zip(rows, chord, strict=True))


def test_move_range_draws_every_scripted_move_from_the_range() -> None:
    distances = []
    for seed in (1, 2, 3):
        for e in simulate(seed, move_range_m=(0.3, 0.6)).ground_truth["events"]:
            if e["type"] == "MOVE":
                distances.append(math.dist(e["position"], e["previous_position"]))
    assert len(distances) >= 20
    assert all(0.3 - 1e-3 <= d <= 0.6 + 1e-3 for d in distances)


def _regular(result: SimulationResult) -> list[Any]:
    return [s for s in result.scene.sessions if s.misalignment is None]


def test_unobserved_changes_are_dated_to_the_first_session_that_observes_them() -> None:
    hidden = 0
    for seed in range(1, 6):
        result = simulate(seed, unobserved_changes=True, occlusion=2.0)
        sessions = _regular(result)
        for e in result.ground_truth["events"]:
            if e["type"] not in ("MOVE", "DISAPPEAR"):
                continue
            state = [(p.position if (p := placements_by_object(s).get(e["object"])) else None) for s in sessions]
            k = next(i for i, s in enumerate(sessions) if s.index == e["session"])
            start = k  # the regular session in which the object really changed
            while start > 0 and state[start - 1] == state[k]:
                start -= 1
            if start == k:
                continue
            hidden += 1
            place = tuple(e["position"] if e["type"] == "MOVE" else e["previous_position"])
            assert all(not observed(sessions[i], place) for i in range(start, k)), e
            assert observed(sessions[k], place), e
    assert hidden >= 5, "the option scripts changes where the robot could not see them"


def test_a_change_inside_a_misaligned_session_is_expected_in_the_next_regular_session() -> None:
    for seed in (1, 2, 3):
        result = simulate(seed, change_in_misaligned=True, misaligned=2)
        gt = result.ground_truth
        for index in gt["misaligned_sessions"]:
            before = placements_by_object(result.scene.sessions[index - 2])
            during = placements_by_object(result.scene.sessions[index - 1])
            (moved,) = [o for o in during if during[o].position != before[o].position]
            events = [e for e in gt["events"] if e["object"] == moved and e["session"] == index + 1]
            assert [e["type"] for e in events] in (["MOVE"], ["DISAPPEAR"]), events
            assert events[0]["previous_position"] == list(before[moved].position)


def test_mixed_twins_are_one_static_and_one_volatile_twin() -> None:
    for seed in (1, 2):
        result = simulate(seed, twins_mixed=True, twins=2)
        objects = {o.id: o for o in result.scene.objects}
        pairs = [
            (a, b)
            for a in objects.values()
            for b in objects.values()
            if a.id < b.id and a.label == b.label and float(np.dot(a.appearance, b.appearance)) > 0.98
        ]
        assert len(pairs) == 2
        for a, b in pairs:
            assert {a.volatility_class, b.volatility_class} == {"static", "volatile"}
            static = a if a.volatility_class == "static" else b
            assert not [e for e in result.ground_truth["events"] if e["object"] == static.id and e["type"] != "APPEAR"]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"appearance_cos": 0.0},
        {"appearance_cos": 1.2},
        {"embedder": "dino"},
        {"label_variants": 1.5},
        {"misalign_shift_m": -1.0},
        {"move_range_m": (1.0, 0.5)},
        {"scene": "parking", "label_variants": 0.1},
    ],
)
def test_impossible_stress_options_raise_a_clear_input_error(kwargs: dict[str, Any]) -> None:
    with pytest.raises(InputError):
        simulate(1, **kwargs)


def test_cli_stress_options_reach_the_simulator(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = [
        "--misaligned",
        "2",
        "--misalign-yaw",
        "6",
        "--misalign-shift",
        "0.5",
        "--move-range",
        "0.3",
        "1.2",
        "--embedder",
        "clip-like",
        "--label-variants",
        "0.1",
        "--appearance-cos",
        "0.8",
        "--unobserved-changes",
        "--change-in-misaligned",
        "--twins-mixed",
    ]
    assert main(["simulate", "--seed", "2", "--out", str(tmp_path / "s"), *args]) == 0
    assert "misaligned sessions: " in capsys.readouterr().out
    written = _files(tmp_path / "s")
    expected = simulate(
        2,
        misaligned=2,
        misalign_yaw_deg=6.0,
        misalign_shift_m=0.5,
        move_range_m=(0.3, 1.2),
        embedder="clip-like",
        label_variants=0.1,
        appearance_cos=0.8,
        unobserved_changes=True,
        change_in_misaligned=True,
        twins_mixed=True,
    )
    write_simulation(expected, tmp_path / "lib")
    assert written == _files(tmp_path / "lib")
    with pytest.raises(SystemExit):
        main(["simulate", "--seed", "1", "--out", str(tmp_path / "x"), "--label-variants", "2"])


def test_every_stress_option_of_simulate_is_documented_in_the_readme() -> None:
    from ltmem.cli import build_parser

    readme = (Path(__file__).resolve().parents[2] / "docs" / "simulation.md").read_text(encoding="utf-8")
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    simulate_parser = sub.choices["simulate"]  # type: ignore[index]
    group = next(g for g in simulate_parser._action_groups if g.title and g.title.startswith("stress options"))
    flags = [a.option_strings[0] for a in group._group_actions]
    assert len(flags) == 10
    for flag in flags:
        assert f"`{flag}" in readme, flag


def test_the_cli_offers_exactly_the_simulators_embedders_and_axes() -> None:
    from ltmem.commands.simulate import EMBEDDERS as CLI_EMBEDDERS
    from ltmem.commands.simulate import UP_AXES as CLI_UP_AXES
    from ltmem.evals.variations import EMBEDDERS, UP_AXES

    assert CLI_EMBEDDERS == EMBEDDERS
    assert CLI_UP_AXES == UP_AXES


def test_a_y_up_scene_is_the_same_scene_in_permuted_axes() -> None:
    z_up, y_up = simulate(4, misalign_yaw_deg=6.0), simulate(4, misalign_yaw_deg=6.0, up_axis="y")
    assert y_up.ground_truth["events"] == [
        {**e, **{k: None if e[k] is None else [e[k][1], e[k][2], e[k][0]] for k in ("position", "previous_position")}}
        for e in z_up.ground_truth["events"]
    ]
    for a, b in zip(z_up.sessions, y_up.sessions, strict=True):
        for oa, ob in zip(a["observations"], b["observations"], strict=True):
            # x, y, z -> (y, z, x): the height is now the second coordinate.
            assert ob["centroid"] == [oa["centroid"][1], oa["centroid"][2], oa["centroid"][0]]
            assert ob["extent"] == [oa["extent"][1], oa["extent"][2], oa["extent"][0]]
            assert ob["embedding"] == oa["embedding"] and ob["label"] == oa["label"]
        for ba, bb in zip(a["coverage"]["boxes"], b["coverage"]["boxes"], strict=True):
            assert bb == [ba[1], ba[2], ba[0], ba[4], ba[5], ba[3]]
    validate_document(y_up.sessions[0], "y-up session")
    with pytest.raises(InputError, match="up axis"):
        simulate(1, up_axis="w")
