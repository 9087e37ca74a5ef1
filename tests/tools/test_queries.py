"""The query tools over a real memory of a scripted scene: exact results, compact output, clear errors.

Events, positions, statuses and counts are the script's; volatility and its stability class are the engine's
own (read back from the store), and track ids are resolved by label.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from support.scripted import LAB, session_documents, shared_scripted_memory, track_ids, write_documents
from support.scripted import ingest as ingest_documents

from ltmem.errors import AmbiguousError, InputError, NotFoundError
from ltmem.store.sqlite import SqliteStore
from ltmem.tools import registry
from ltmem.tools.memory import Memory


@pytest.fixture(scope="module")
def store() -> Iterator[SqliteStore]:
    with SqliteStore(shared_scripted_memory(with_parking=True), read_only=True) as s:
        yield s


@pytest.fixture(scope="module")
def memory(store: SqliteStore) -> Memory:
    return Memory(store)


@pytest.fixture(scope="module")
def ids(store: SqliteStore) -> dict[str, str]:
    return track_ids(store, "lab")


@pytest.fixture(scope="module")
def tracks(store: SqliteStore) -> dict[str, Any]:
    """The lab's tracks by label, as the store holds them (Live and Meta memory)."""
    return {t.label: t for t in store.tracks("lab")}


def call(memory: Memory, name: str, **args: object) -> dict:
    args.setdefault("environment", "lab")
    return registry.compact(registry.get(name)(memory, args))


def test_the_real_memory_holds_the_scripted_scene(store: SqliteStore, tracks: dict[str, Any]) -> None:
    assert store.environments() == ["lab", "parking"]
    assert [s.index for s in store.sessions("lab")] == list(range(1, 11))
    assert not any(s.held for s in store.sessions("lab") + store.sessions("parking"))
    assert sorted(tracks) == sorted(LAB)
    for label, (_, _, seen) in LAB.items():
        placed = [k for k, where in seen.items() if where != "gone"]
        assert tracks[label].created_session == min(seen)
        assert tracks[label].last_seen_session == max(placed)
    # the engine's ids: T0001... in order of first appearance, by observation order within a session
    first = sorted(LAB, key=lambda label: (min(LAB[label][2]), list(LAB).index(label)))
    assert [tracks[label].track_id for label in first] == [f"T{n:04d}" for n in range(1, 11)]
    for t in tracks.values():
        assert 0.0 <= t.volatility <= 1.0 and not t.hypotheses


def test_get_live_resolves_a_label_and_reports_live_state(
    memory: Memory, ids: dict[str, str], tracks: dict[str, Any]
) -> None:
    res = call(memory, "get_live", object="robot dog")
    assert res["as_of_session"] == 10
    (obj,) = res["objects"]
    dog = tracks["robot dog"]
    assert obj == {
        "track_id": ids["robot dog"],
        "label": "robot dog",
        "status": "present",
        "position": [3.0, 3.0, 0.0],
        "last_seen_session": 10,
        "volatility": round(dog.volatility, 3),
        "stability": "volatile",  # moved twice in ten sessions
        "move_count": 2,
        "change_count": 3,  # APPEAR and two MOVEs
    }


def test_get_live_as_of_session_answers_where_it_was_then(memory: Memory, ids: dict[str, str]) -> None:
    dog = ids["robot dog"]
    assert call(memory, "get_live", object=dog, as_of_session=7)["objects"][0]["position"] == [2.0, 1.0, 0.0]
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
    def pages(**args: object) -> list[dict[str, Any]]:
        seen: list[dict[str, Any]] = []
        cursor = None
        for _ in range(100):
            page = call(memory, "list_events", limit=7, cursor=cursor, **args)
            seen += page["events"]
            cursor = page.get("next_cursor")
            if cursor is None:
                break
        return seen

    every = pages(include_none=True)
    ids = [e["id"] for e in every]
    assert ids == sorted(ids) and len(ids) == len(set(ids)) == 92
    # without include_none the NONE events (an object seen unchanged) are left out, the rest kept in order
    assert pages() == [e for e in every if e["type"] != "NONE"] and len(pages()) == 27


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


MOVERS = {"brown basket", "scissors", "blue tote bag", "green chair", "robot dog"}
"""The scripted objects that moved, or left and came back, in the middle of the run."""
NEVER_CHANGED = ["fridge", "printer", "white chair"]
"""The scripted objects that never changed after they appeared, in order of their track ids."""


def test_volatility_rank_orders_and_classifies(memory: Memory, ids: dict[str, str]) -> None:
    full = call(memory, "volatility_rank", top_n=10)["tracks"]
    labels = [t["label"] for t in full]
    assert sorted(labels) == sorted(LAB)
    assert [t["volatility"] for t in full] == sorted((t["volatility"] for t in full), reverse=True)
    # the movers rank first, the basket (four moves, the script's most volatile object) on top, and the objects
    # that never changed last, ties in track-id order
    assert set(labels[:5]) == MOVERS and labels[0] == "brown basket"
    assert labels[-3:] == NEVER_CHANGED
    assert {t["label"]: t["stability"] for t in full} == {
        **dict.fromkeys(MOVERS, "volatile"),
        "white board": "static",
        "vacuum cleaner": "static",
        **dict.fromkeys(NEVER_CHANGED, "static"),
    }
    most = call(memory, "volatility_rank", top_n=2)["tracks"]
    assert [t["track_id"] for t in most] == [t["track_id"] for t in full[:2]]
    least = call(memory, "volatility_rank", top_n=3, order="least")["tracks"]
    assert [t["label"] for t in least] == NEVER_CHANGED
    moves = call(memory, "volatility_rank", by="moves", top_n=1)["tracks"][0]
    assert (moves["label"], moves["move_count"]) == ("brown basket", 4)
    chairs = call(memory, "volatility_rank", label="White Chair")["tracks"]
    assert [t["track_id"] for t in chairs] == [ids["white chair"]]


def test_compare_sessions_reports_the_tolerance_the_memory_judged_moves_by(
    memory: Memory, tracks: dict[str, Any]
) -> None:
    res = call(memory, "compare_sessions", object="robot dog", session_a=1, session_b=10)
    assert res["same_location"] is False and res["distance_m"] == pytest.approx(4.243)
    dog = tracks["robot dog"]
    written = memory.store.load_state(dog.environment).tracks[dog.track_id]  # the write side's own state
    # the scripted dog sat exactly still in seven unchanged sessions: its learned tolerance is the floor
    assert written.residuals_m == [0.0] * 7
    assert res["tolerance_m"] == memory.snapshot(dog.environment).config.change.tolerance_floor_m == 0.1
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


def test_find_objects_ranks_descriptions_and_relations(memory: Memory, ids: dict[str, str]) -> None:
    res = call(memory, "find_objects", query="refrigerator")
    assert res["candidates"][0]["track_id"] == ids["fridge"] and res["candidates"][0]["score"] > 0.9
    near = call(memory, "find_objects", query="chair near the printer")["candidates"]
    assert [c["label"] for c in near[:2]] == ["green chair", "white chair"]
    assert call(memory, "find_objects", query=ids["brown basket"])["candidates"][0]["label"] == "brown basket"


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
    # fridge, printer and white chair never change and all sit at the volatility floor: the tie goes to the
    # fewest moves and changes, then the lowest track id (the fridge is seen first)
    assert summary["most_stable"][0]["label"] == "fridge"


def test_object_resolution_by_id_label_and_meaning(memory: Memory, ids: dict[str, str]) -> None:
    assert call(memory, "get_live", object=ids["brown basket"].lower())["objects"][0]["label"] == "brown basket"
    assert call(memory, "get_live", object="The Robot-Dog")["objects"][0]["track_id"] == ids["robot dog"]
    assert call(memory, "get_live", object="the vacuum")["objects"][0]["track_id"] == ids["vacuum cleaner"]
    assert call(memory, "get_live", object="whiteboard")["objects"][0]["track_id"] == ids["white board"]
    assert call(memory, "get_live", object="couch fridge refrigerator")["objects"][0]["track_id"] == ids["fridge"]


def test_an_ambiguous_description_lists_the_candidates(memory: Memory, ids: dict[str, str]) -> None:
    with pytest.raises(AmbiguousError) as err:
        call(memory, "get_live", object="chair")
    message = str(err.value)
    assert ids["green chair"] in message and ids["white chair"] in message and "track_id" in message


def test_unknown_object_session_and_environment_say_what_exists(memory: Memory, store: SqliteStore) -> None:
    first_labels = ", ".join(t.label for t in store.tracks("lab")[:2])  # labels in first-seen (track id) order
    with pytest.raises(NotFoundError, match=f"known labels: {first_labels}"):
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


def test_a_multi_hypothesis_track_reports_its_best_hypothesis_and_the_competitors(tmp_path: Path) -> None:
    # A static white board, placed exactly twice (its learned tolerance is the 0.1 m floor), seen 0.12 m away in
    # the last session: a little beyond its tolerance, so the engine keeps both places as hypotheses and waits
    # for the next session before committing a MOVE.
    script = {"white board": ("white board", 0.3, {1: (8, 4, 1), 2: (8, 4, 1), 3: (8, 4.12, 1)})}
    mem = ingest_documents(write_documents(session_documents("lab", 3, script), tmp_path / "s"), tmp_path / "mem")
    with SqliteStore(mem, read_only=True) as store:
        (track,) = store.tracks("lab")
        assert [h.position for h in track.hypotheses] == [(8.0, 4.0, 1.0), (8.0, 4.12, 1.0)]
        assert track.hypotheses[1].confidence > track.hypotheses[0].confidence
        obj = call(Memory(store), "get_live", object="white board")["objects"][0]
    assert obj["position"] == [8.0, 4.12, 1.0]
    assert obj["hypotheses"] == [
        {"position": [8.0, 4.0, 1.0], "confidence": round(track.hypotheses[0].confidence, 3)},
        {"position": [8.0, 4.12, 1.0], "confidence": round(track.hypotheses[1].confidence, 3)},
    ]


def test_a_label_named_by_its_words_is_preferred_to_a_text_model_synonym(tmp_path: Path) -> None:
    """ "chair" names the office chair (a more specific form); the armchair only by the text model's cosine (0.73),
    so it is not a candidate while a label the words relate exists."""
    script = {
        "office chair": ("office chair", 0.05, {1: (1.0, 1.0, 0.0), 2: (1.0, 1.0, 0.0)}),
        "armchair": ("armchair", 0.05, {1: (5.0, 5.0, 0.0), 2: (5.0, 5.0, 0.0)}),
    }
    mem = ingest_documents(write_documents(session_documents("den", 2, script), tmp_path / "s"), tmp_path / "mem")
    with SqliteStore(mem, read_only=True) as store:
        memory = Memory(store)
        snap = memory.snapshot("den")
        assert [t.label for t in memory.candidates(snap, "chair")] == ["office chair"]
        assert [t.label for t in memory.candidates(snap, "armchair")] == ["armchair"]
