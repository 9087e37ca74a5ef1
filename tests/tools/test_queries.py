"""The query tools over a fake store with a scripted scene: exact results, compact output, clear errors."""

from __future__ import annotations

import pytest
from support.fake_store import lab_store

from ltmem.errors import AmbiguousError, InputError, NotFoundError
from ltmem.memory import queries as q
from ltmem.tools import registry
from ltmem.tools.memory import Memory


@pytest.fixture(scope="module")
def memory() -> Memory:
    return Memory(lab_store(with_parking=True))


def call(memory: Memory, name: str, **args: object) -> dict:
    args.setdefault("environment", "lab")
    return registry.compact(registry.get(name)(memory, args))


def test_get_live_resolves_a_label_and_reports_live_state(memory: Memory) -> None:
    res = call(memory, "get_live", object="robot dog")
    assert res["as_of_session"] == 10
    (obj,) = res["objects"]
    assert obj == {
        "track_id": "T0001",
        "label": "robot dog",
        "status": "present",
        "position": [3.0, 3.0, 0.0],
        "last_seen_session": 10,
        "volatility": 0.45,
        "stability": "semi-static",
        "move_count": 2,
        "change_count": 3,
    }


def test_get_live_as_of_session_answers_where_it_was_then(memory: Memory) -> None:
    assert call(memory, "get_live", object="T0001", as_of_session=7)["objects"][0]["position"] == [2.0, 1.0, 0.0]
    gone = call(memory, "get_live", object="vacuum cleaner", as_of_session=9)["objects"][0]
    assert gone["status"] == "absent"
    assert call(memory, "get_live", object="scissors", as_of_session=2)["objects"] == []


def test_get_live_pages_all_objects(memory: Memory) -> None:
    first = call(memory, "get_live", limit=4)
    assert [o["track_id"] for o in first["objects"]] == ["T0001", "T0002", "T0003", "T0004"]
    second = call(memory, "get_live", limit=4, cursor=first["next_cursor"])
    third = call(memory, "get_live", limit=4, cursor=second["next_cursor"])
    assert len(third["objects"]) == 2 and "next_cursor" not in third


def test_list_events_pages_with_next_cursor_until_the_end(memory: Memory) -> None:
    seen: list[int] = []
    cursor = None
    for _ in range(100):
        page = call(memory, "list_events", limit=7, cursor=cursor)
        seen += [e["id"] for e in page["events"]]
        cursor = page.get("next_cursor")
        if cursor is None:
            break
    assert seen == sorted(seen) and len(seen) == len(set(seen)) == 92


def test_list_events_filters_by_object_type_and_session(memory: Memory) -> None:
    page = call(memory, "list_events", object="brown basket", types=["MOVE"])
    assert [e["session"] for e in page["events"]] == [3, 5, 6, 8]
    page = call(memory, "list_events", session_from=9, session_to=9, types=["REAPPEAR"])
    assert [(e["label"], e["position"]) for e in page["events"]] == [("green chair", [2.95, 0.89, 0.25])]


def test_events_leave_out_empty_fields(memory: Memory) -> None:
    appear = call(memory, "list_events", object="fridge", types=["APPEAR"])["events"][0]
    assert "previous_position" not in appear and "displacement_m" not in appear


def test_get_trajectory_has_every_session(memory: Memory) -> None:
    res = call(memory, "get_trajectory", object="blue tote bag")
    rows = [(p["session"], p["present"], p.get("position"), p.get("event")) for p in res["points"]]
    assert rows[:2] == [(1, False, None, None), (2, True, [1.0, 7.0, 0.0], "APPEAR")]
    assert rows[3] == (4, True, [3.0, 7.0, 0.0], "MOVE")
    assert rows[5] == (6, False, None, "DISAPPEAR")
    assert rows[6] == (7, True, [0.0, 6.0, 0.0], "REAPPEAR")
    assert len(rows) == 10


def test_volatility_rank_orders_and_classifies(memory: Memory) -> None:
    most = call(memory, "volatility_rank", top_n=2)["tracks"]
    assert [t["label"] for t in most] == ["brown basket", "scissors"]
    least = call(memory, "volatility_rank", top_n=2, order="least")["tracks"]
    assert [(t["label"], t["stability"]) for t in least] == [("fridge", "static"), ("printer", "static")]
    moves = call(memory, "volatility_rank", by="moves", top_n=1)["tracks"][0]
    assert (moves["label"], moves["move_count"]) == ("brown basket", 4)
    chairs = call(memory, "volatility_rank", label="White Chair")["tracks"]
    assert [t["track_id"] for t in chairs] == ["T0010"]


def test_compare_sessions_uses_the_volatility_conditioned_tolerance(memory: Memory) -> None:
    res = call(memory, "compare_sessions", object="robot dog", session_a=1, session_b=10)
    assert res["same_location"] is False and res["distance_m"] == pytest.approx(4.243)
    assert res["tolerance_m"] == pytest.approx(round(q.motion_tolerance_m(0.45, memory.config.change), 3))
    same = call(memory, "compare_sessions", object="fridge", session_a=1, session_b=10)
    assert same["same_location"] is True and same["distance_m"] == 0.0
    gone = call(memory, "compare_sessions", object="vacuum cleaner", session_a=1, session_b=9)
    assert (
        gone["same_location"] is False
        and "distance_m" not in gone
        and gone["session_b"]
        == {
            "session": 9,
            "present": False,
        }
    )


def test_find_objects_ranks_descriptions_and_relations(memory: Memory) -> None:
    res = call(memory, "find_objects", query="refrigerator")
    assert res["candidates"][0]["track_id"] == "T0006" and res["candidates"][0]["score"] > 0.9
    near = call(memory, "find_objects", query="chair near the printer")["candidates"]
    assert [c["label"] for c in near[:2]] == ["green chair", "white chair"]
    assert call(memory, "find_objects", query="T0003")["candidates"][0]["label"] == "brown basket"


def test_session_stats_counts_per_label_with_metadata(memory: Memory) -> None:
    res = call(memory, "session_stats", environment="parking")
    assert [r["total"] for r in res["sessions"]] == [12, 30, 25, 8, 40, 22]
    assert res["sessions"][3]["metadata"] == {"weekday": "Sun"}
    assert (res["busiest_session"], res["quietest_session"]) == (5, 4)
    lab = call(memory, "session_stats", label="fridge")
    assert {r["total"] for r in lab["sessions"]} == {1}
    top = call(memory, "session_stats", top_labels=2)["sessions"][0]
    assert top["total"] == 8 and len(top["counts"]) == 2


def test_list_sessions_and_summary(memory: Memory) -> None:
    sessions = call(memory, "list_sessions")["sessions"]
    assert [s["index"] for s in sessions] == list(range(1, 11)) and "metadata" not in sessions[0]
    summary = call(memory, "memory_summary")
    assert summary["environments"] == ["lab", "parking"]
    assert summary["tracks"] == 10 and summary["status_counts"] == {"present": 9, "absent": 1}
    assert summary["event_counts"]["MOVE"] == 10
    assert summary["most_stable"][0]["label"] == "fridge"


def test_object_resolution_by_id_label_and_meaning(memory: Memory) -> None:
    assert call(memory, "get_live", object="t0003")["objects"][0]["label"] == "brown basket"
    assert call(memory, "get_live", object="The Robot-Dog")["objects"][0]["track_id"] == "T0001"
    assert call(memory, "get_live", object="the vacuum")["objects"][0]["track_id"] == "T0004"
    assert call(memory, "get_live", object="whiteboard")["objects"][0]["track_id"] == "T0008"
    assert call(memory, "get_live", object="couch fridge refrigerator")["objects"][0]["track_id"] == "T0006"


def test_an_ambiguous_description_lists_the_candidates(memory: Memory) -> None:
    with pytest.raises(AmbiguousError) as err:
        call(memory, "get_live", object="chair")
    assert "T0005" in str(err.value) and "T0010" in str(err.value) and "track_id" in str(err.value)


def test_unknown_object_session_and_environment_say_what_exists(memory: Memory) -> None:
    with pytest.raises(NotFoundError, match="known labels: robot dog, scissors"):
        call(memory, "get_live", object="spaceship")
    with pytest.raises(NotFoundError, match=r"session_b 11 is not in environment 'lab' \(sessions: 1..10"):
        call(memory, "compare_sessions", object="fridge", session_a=1, session_b=11)
    with pytest.raises(NotFoundError, match="lab, parking"):
        registry.get("get_live")(memory, {})
    with pytest.raises(NotFoundError, match="unknown environment 'attic'"):
        call(memory, "list_sessions", environment="attic")


def test_bad_arguments_are_input_errors(memory: Memory) -> None:
    with pytest.raises(InputError, match="cursor"):
        call(memory, "list_events", cursor="bogus")
    with pytest.raises(InputError, match="top_n"):
        call(memory, "volatility_rank", top_n=0)
    with pytest.raises(InputError, match="colour"):
        call(memory, "list_sessions", colour="red")
    with pytest.raises(NotFoundError, match="unknown tool"):
        registry.get("drop_tables")


def test_every_tool_has_a_description_input_and_output_schema() -> None:
    for spec in registry.TOOLS:
        assert spec.description and spec.input_schema["type"] == "object"
        assert spec.result_model.model_json_schema()["type"] == "object"
    assert [t["function"]["name"] for t in registry.openai_tools()] == [s.name for s in registry.TOOLS]


def test_a_multi_hypothesis_track_reports_its_best_hypothesis_and_the_competitors() -> None:
    from ltmem.models import Hypothesis

    store = lab_store()
    track = next(t for t in store.tracks_by_env["lab"] if t.track_id == "T0008")
    track.hypotheses = [
        Hypothesis(position=(8.0, 4.0, 1.0), confidence=0.35, first_session=7, last_support_session=9),
        Hypothesis(position=(8.0, 6.0, 1.0), confidence=0.65, first_session=10, last_support_session=10),
    ]
    obj = call(Memory(store), "get_live", object="white board")["objects"][0]
    assert obj["position"] == [8.0, 6.0, 1.0]
    assert obj["hypotheses"] == [
        {"position": [8.0, 4.0, 1.0], "confidence": 0.35},
        {"position": [8.0, 6.0, 1.0], "confidence": 0.65},
    ]
