"""The questions beyond the paper's taxonomy (session diff, inventory, disappearance, stable set, presence over a
range, last seen, what is missing, the sessions and their integrity checks), the questions the memory cannot answer,
and labels shared by several objects: each through the three ways in, `ltmem ask --json`, the MCP server (in-memory
client: `answer_query` and `ask`) and `ltmem tool`, on real memories of scripted scenes (`support.scripted`: the
lab, and an office with two backpacks and two stools).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import anyio
import jsonschema
import pytest
from mcp import Client
from support.scripted import shared_office_memory, shared_scripted_memory, track_ids

from ltmem.cli import main
from ltmem.models import ask_json_schema
from ltmem.store.sqlite import SqliteStore
from ltmem.tools.router import CONFIDENCE_MIN

LAB = shared_scripted_memory(with_parking=True)


@pytest.fixture(scope="module")
def ids() -> dict[str, str]:
    with SqliteStore(LAB, read_only=True) as store:
        return track_ids(store, "lab")


def _change(ids: dict[str, str], label: str, session: int, position: list[float]) -> dict[str, Any]:
    return {"track_id": ids[label], "label": label, "session": session, "position": position}


def _lab_sessions(session: int | None = None, status: str | None = None) -> dict[str, Any]:
    """The scripted lab's ten sessions: none held, the first unverifiable (nothing to compare it with)."""
    return {"count": 10, "first": 1, "last": 10, "held": [], "realigned": [], "unverifiable": [1]} | {
        "session": session,
        "status": status,
    }


# (question, answer_query arguments, expected answer as a function of the lab's track ids)
CASES: list[tuple[str, dict[str, Any], Any]] = [
    (
        "What changed between session 4 and session 5?",
        {"type": "session_diff", "sessions": [4, 5]},
        lambda ids: {
            "session_from": 4,
            "session_to": 5,
            "total": 3,
            "changes": {
                "DISAPPEAR": [_change(ids, "green chair", 5, [2.0, 5.0, 0.0])],
                "MOVE": [
                    _change(ids, "brown basket", 5, [5.0, 1.0, 0.0]),
                    _change(ids, "scissors", 5, [2.0, 2.0, 1.0]),
                ],
            },
        },
    ),
    (
        "What has changed since S8?",
        {"type": "session_diff", "sessions": [8, 10]},
        lambda ids: {
            "session_from": 8,
            "session_to": 10,
            "total": 2,
            "changes": {
                "MOVE": [_change(ids, "robot dog", 9, [3.0, 3.0, 0.0])],
                "REAPPEAR": [_change(ids, "green chair", 9, [2.95, 0.89, 0.25])],
            },
        },
    ),
    (
        "What was in the room at S3?",
        {"type": "inventory", "sessions": [3]},
        lambda ids: {"as_of_session": 3, "count": 10, "omitted": 0},
    ),
    (
        "How many objects are in the room now?",
        {"type": "inventory"},
        lambda ids: {"as_of_session": 10, "count": 9, "omitted": 0},
    ),
    (
        "When did the scissors go missing?",
        {"type": "disappearance", "object": "scissors"},
        lambda ids: {"sessions": [7], "reappeared": [8], "present_now": True},
    ),
    (
        "When did {vacuum} disappear?",
        {"type": "disappearance", "object": "{vacuum}"},
        lambda ids: {"sessions": [8], "reappeared": [], "present_now": False},
    ),
    (
        "Which things never moved?",
        {"type": "stable_set"},
        lambda ids: {
            "moves": 0,
            "objects": [
                {"object": label, "track_id": ids[label]}
                for label in ("vacuum cleaner", "green chair", "fridge", "printer", "white chair")
            ],
        },
    ),
    (
        "Was the green chair here during S3–S6?",
        {"type": "present_during", "object": "green chair", "sessions": [3, 6]},
        lambda ids: {"session_from": 3, "session_to": 6, "value": False, "present": [3, 4], "absent": [5, 6]},
    ),
    (
        "How many chairs were in the room at S5?",  # the green chair went missing in S5
        {"type": "inventory", "object": "chair", "sessions": [5]},
        lambda ids: {"as_of_session": 5, "count": 1, "label": "chair"},
    ),
    (
        "How many chairs are there now?",
        {"type": "inventory", "object": "chair"},
        lambda ids: {"as_of_session": 10, "count": 2, "label": "chair"},
    ),
    (
        "Which objects are missing now?",
        {"type": "missing_set"},
        lambda ids: {"objects": [{"object": "vacuum cleaner", "track_id": ids["vacuum cleaner"], "session": 8}]},
    ),
    (
        "When was {vacuum} last seen?",
        {"type": "last_seen", "object": "{vacuum}"},
        lambda ids: {"session": 7},
    ),
    (
        "How many sessions has the robot recorded, and were any misaligned?",
        {"type": "sessions"},
        lambda ids: _lab_sessions(),
    ),
    (
        "Did session 4 pass the integrity check?",
        {"type": "sessions", "sessions": [4]},
        lambda ids: _lab_sessions(session=4, status="verified"),
    ),
    (
        "Was the fridge present from session 2 to session 8?",
        {"type": "present_during", "object": "fridge", "sessions": [2, 8]},
        lambda ids: {"session_from": 2, "session_to": 8, "value": True, "present": list(range(2, 9)), "absent": []},
    ),
]
"""The inventories' `objects` lists are checked apart (below): present objects only, by track id."""


def _fill(text: str, ids: dict[str, str]) -> str:
    return text.replace("{vacuum}", ids["vacuum cleaner"])


def _ask_cli(capsys: pytest.CaptureFixture[str], mem: Path, question: str, env: str | None) -> tuple[int, Any]:
    where = ["--environment", env] if env else []
    code = main(["ask", "--memory", str(mem), *where, "--json", question])
    out = capsys.readouterr()
    assert len(out.err.splitlines()) == (1 if code == 1 else 0), out.err  # an error is one line, never a traceback
    return code, json.loads(out.out)


def _tool_cli(capsys: pytest.CaptureFixture[str], mem: Path, name: str, args: dict[str, Any]) -> tuple[int, Any]:
    code = main(["tool", name, "--memory", str(mem), "--compact", "--args", json.dumps(args)])
    out = capsys.readouterr()
    return code, json.loads(out.out) if code == 0 else out.err


def _mcp(mem: Path, calls: list[tuple[str, dict[str, Any]]]) -> list[Any]:
    """Each call's structured result through the SDK's in-memory client (which checks it against the tool's
    output schema), or its error text."""
    from ltmem.server.app import build_server

    async def go() -> list[Any]:
        out: list[Any] = []
        with anyio.fail_after(120):
            async with Client(build_server(mem)) as client:
                for name, args in calls:
                    result = await client.call_tool(name, args)
                    out.append(result.content[0].text if result.is_error else result.structured_content)  # type: ignore[union-attr]
        return out

    return anyio.run(go)


def _answer_part(answer: dict[str, Any], expected: dict[str, Any]) -> dict[str, Any]:
    return {k: answer[k] for k in expected}


@pytest.mark.parametrize(("question", "args", "expected"), CASES, ids=[c[0] for c in CASES])
def test_new_query_types_through_ask_json_mcp_and_ltmem_tool(
    capsys: pytest.CaptureFixture[str], ids: dict[str, str], question: str, args: dict[str, Any], expected: Any
) -> None:
    want = expected(ids)
    args = {k: _fill(v, ids) if isinstance(v, str) else v for k, v in {**args, "environment": "lab"}.items()}
    code, doc = _ask_cli(capsys, LAB, _fill(question, ids), "lab")
    assert code == 0 and doc["type"] == args["type"], doc
    jsonschema.validate(doc, ask_json_schema())
    assert _answer_part(doc["answer"], want) == want
    assert doc["tokens"]["tool_output"] > 0 and doc["tool_calls"]
    mcp_answer, mcp_ask = _mcp(
        LAB, [("answer_query", args), ("ask", {"question": _fill(question, ids), "environment": "lab"})]
    )
    assert mcp_answer["type"] == args["type"] and mcp_answer["answer"] == doc["answer"]
    assert mcp_ask["type"] == args["type"] and mcp_ask["answer"] == doc["answer"]
    code, tool = _tool_cli(capsys, LAB, "answer_query", args)
    assert code == 0 and tool["answer"] == doc["answer"] and tool["text"] == doc["text"]


def test_an_inventory_lists_the_objects_present_then(capsys: pytest.CaptureFixture[str], ids: dict[str, str]) -> None:
    code, now = _ask_cli(capsys, LAB, "What is in the room right now?", "lab")
    assert code == 0 and now["type"] == "inventory"
    present = {label: tid for label, tid in ids.items() if label != "vacuum cleaner"}  # gone from S8 on
    assert {o["track_id"]: o["label"] for o in now["answer"]["objects"]} == {t: lab for lab, t in present.items()}
    dog = next(o for o in now["answer"]["objects"] if o["label"] == "robot dog")
    assert dog["position"] == [3.0, 3.0, 0.0]
    code, before = _ask_cli(capsys, LAB, "What was in the room at session 2?", "lab")
    # the scissors appear in S3
    assert code == 0 and sorted(o["label"] for o in before["answer"]["objects"]) == sorted(set(ids) - {"scissors"})


# -- what the memory cannot answer ------------------------------------------------------------------------------

UNSUPPORTED = [
    ("What colour is the fridge?", "attribute", "colours"),
    ("Who owns the printer?", "attribute", "owners"),
    ("How heavy is the brown basket?", "attribute", "weights"),
    ("冰箱现在在哪里？", "language", "English"),
    ("Où est le réfrigérateur maintenant ?", "language", "English"),
    ("What is the weather like today?", "not_understood", "routing score"),
    ("Book a table for two tonight.", "not_understood", "routing score"),
]


@pytest.mark.parametrize(("question", "kind", "says"), UNSUPPORTED, ids=[u[0] for u in UNSUPPORTED])
def test_what_the_memory_cannot_answer_is_said_with_exit_code_2(
    capsys: pytest.CaptureFixture[str], question: str, kind: str, says: str
) -> None:
    code, doc = _ask_cli(capsys, LAB, question, "lab")
    assert code == 2
    assert doc["type"] == "unsupported" and doc["answer"]["kind"] == kind and says in doc["answer"]["detail"]
    assert doc["text"].startswith("cannot answer from memory: ") and doc["tool_calls"] == []
    jsonschema.validate(doc, ask_json_schema())
    (mcp,) = _mcp(LAB, [("ask", {"question": question, "environment": "lab"})])
    assert mcp["type"] == "unsupported" and mcp["answer"] == doc["answer"]
    code, tool = _tool_cli(capsys, LAB, "ask", {"question": question, "environment": "lab"})
    assert code == 0 and tool["type"] == "unsupported" and tool["text"] == doc["text"]
    assert main(["ask", "--memory", str(LAB), "--environment", "lab", question]) == 2
    assert capsys.readouterr().out.startswith("cannot answer from memory: ")


def test_an_unsupported_question_needs_no_environment_even_where_there_are_two(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, doc = _ask_cli(capsys, LAB, "What is the weather like today?", None)
    assert code == 2 and doc["answer"]["kind"] == "not_understood"
    detail = doc["answer"]["detail"]
    assert float(detail.split("routing score ")[1].split(" ")[0]) < CONFIDENCE_MIN


# -- labels shared by several objects --------------------------------------------------------------------------

OFFICE = shared_office_memory()


@pytest.fixture(scope="module")
def office() -> Iterator[dict[str, list[str]]]:
    """Track ids per label in the office, in track-id order (first seen first)."""
    with SqliteStore(OFFICE, read_only=True) as store:
        out: dict[str, list[str]] = {}
        for t in sorted(store.tracks("office"), key=lambda t: t.track_id):
            out.setdefault(t.label, []).append(t.track_id)
        yield out


def test_a_label_of_two_objects_is_answered_for_each(
    capsys: pytest.CaptureFixture[str], office: dict[str, list[str]]
) -> None:
    sofa_side, desk_side = office["backpack"]
    code, doc = _ask_cli(capsys, OFFICE, "Where is the backpack now?", None)
    assert code == 0 and doc["type"] == "current_location" and doc["answer"] is None  # the two answers differ
    jsonschema.validate(doc, ask_json_schema())
    got = {c["track_id"]: (c["near"], c["answer"]) for c in doc["candidates"]}
    assert got == {
        sofa_side: ("sofa", {"position": [1.0, 0.0, 0.0], "as_of_session": 4}),
        desk_side: ("desk", {"position": [8.0, 7.0, 0.0], "as_of_session": 4}),
    }
    assert sofa_side in doc["text"] and desk_side in doc["text"] and "near the sofa" in doc["text"]
    code, moves = _ask_cli(capsys, OFFICE, "How many times did the backpack move?", None)
    assert code == 0 and [c["answer"] for c in moves["candidates"]] == [{"count": 0}, {"count": 1}]
    code, stools = _ask_cli(capsys, OFFICE, "Was the stool here during S1–S4?", None)
    assert [(c["track_id"], c["answer"]["value"]) for c in stools["candidates"]] == [
        (office["stool"][0], True),
        (office["stool"][1], False),
    ]


def test_a_reference_names_only_the_labels_it_is_compatible_with(capsys: pytest.CaptureFixture[str]) -> None:
    # the office has stools and a sofa, no chair: "chair" / "stool" (0.60) and "armchair" / "sofa" are not synonyms,
    # as re-identification decides (the reference used to fall back to any label above 0.55: the stools and the sofa)
    for question in ("Where is the chair now?", "Where is the armchair now?"):
        code, doc = _ask_cli(capsys, OFFICE, question, None)
        assert code == 1 and doc["type"] is None and "no object matches" in doc["text"], question
    code, doc = _ask_cli(capsys, OFFICE, "Where is the couch now?", None)  # a synonym (0.86)
    assert code == 0 and doc["answer"] == {"position": [0.0, 0.5, 0.0], "as_of_session": 4}


NARROWED = [
    ("Where is the other backpack?", "the other", 1),
    ("Where is the backpack near the sofa?", "near the sofa", 0),
    ("Where is the backpack near the desk?", "near the desk", 1),
    ("Where is the backpack that moved?", "the one that moved", 1),
]


@pytest.mark.parametrize(("question", "phrase", "which"), NARROWED, ids=[n[1] for n in NARROWED])
def test_a_phrase_narrows_the_candidates_to_one(
    capsys: pytest.CaptureFixture[str], office: dict[str, list[str]], question: str, phrase: str, which: int
) -> None:
    chosen = office["backpack"][which]
    where = {0: [1.0, 0.0, 0.0], 1: [8.0, 7.0, 0.0]}[which]
    code, doc = _ask_cli(capsys, OFFICE, question, None)
    assert code == 0 and doc["answer"] == {"position": where, "as_of_session": 4}
    assert doc["narrowed_by"] == phrase
    assert [c["track_id"] for c in doc["candidates"] if c["chosen"]] == [chosen]
    args = {"type": "current_location", "object": "backpack", "narrow": phrase}
    mcp, mcp_ask = _mcp(OFFICE, [("answer_query", args), ("ask", {"question": question})])
    assert mcp["answer"] == doc["answer"] and mcp["narrowed_by"] == phrase
    assert mcp_ask["answer"] == doc["answer"]
    code, tool = _tool_cli(capsys, OFFICE, "answer_query", args)
    assert code == 0 and tool["answer"] == doc["answer"] and tool["candidates"] == doc["candidates"]


def test_a_track_id_names_one_of_them_and_a_phrase_that_fits_none_is_one_clear_error(
    capsys: pytest.CaptureFixture[str], office: dict[str, list[str]]
) -> None:
    desk_side = office["backpack"][1]
    code, doc = _ask_cli(capsys, OFFICE, f"Where is {desk_side}?", None)
    assert code == 0 and doc["answer"] == {"position": [8.0, 7.0, 0.0], "as_of_session": 4}
    assert "candidates" not in doc
    args = {"type": "current_location", "object": "backpack", "narrow": desk_side}
    (mcp,) = _mcp(OFFICE, [("answer_query", args)])
    assert mcp["answer"] == doc["answer"]
    code, err = _tool_cli(capsys, OFFICE, "answer_query", {**args, "narrow": "the one that moved", "object": "stool"})
    assert code == 1 and "none of the 2 objects" in err and len(err.strip().splitlines()) == 1


# -- ties ---------------------------------------------------------------------------------------------------------


def test_ties_are_stated_in_text_and_json(capsys: pytest.CaptureFixture[str], ids: dict[str, str]) -> None:
    code, doc = _ask_cli(capsys, LAB, "Which object is the most stable?", "lab")
    assert code == 0 and doc["answer"]["object"] == "fridge"
    assert doc["answer"]["ties"] == [{"object": x, "track_id": ids[x]} for x in ("printer", "white chair")]
    assert doc["text"].startswith("A tie of 3") and all(ids[x] in doc["text"] for x in ("fridge", "printer"))
    code, busy = _ask_cli(capsys, OFFICE, "Which object moved most frequently?", None)
    assert busy["answer"]["ties"] == [] and "tie" not in busy["text"]


def test_a_tie_for_the_busiest_session_is_stated_and_perception_metadata_stays_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from support.scripted import ingest, session_documents, write_documents

    anchor = [[1.0, 0.0, 0.0, 0.5], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    meta = {
        k: {"weekday": day, "perception": {"alignment": {"anchor": anchor}}}
        for k, day in ((1, "Mon"), (2, "Tue"), (3, "Wed"))
    }
    script = {
        "a": ("box", 0.5, {1: (0, 0, 0), 2: (0, 0, 0), 3: (0, 0, 0)}),
        "b": ("lamp", 0.5, {2: (3, 0, 0), 3: (3, 0, 0)}),
        "c": ("crate", 0.5, {1: (6, 0, 0), 2: (6, 0, 0), 3: (6, 0, 0)}),
    }
    mem = ingest(write_documents(session_documents("hall", 3, script, metadata=meta), tmp_path / "s"), tmp_path / "m")
    code, doc = _ask_cli(capsys, mem, "Which session had the most objects?", None)
    assert code == 0 and doc["type"] == "busiest_session" and doc["answer"] == {"session": 2, "ties": [3]}
    assert (
        doc["text"]
        == "A tie: Session 2 (weekday Tue) and Session 3 (weekday Wed) had the most objects observed (3 each)."
    )
    code, lean = _tool_cli(capsys, mem, "list_sessions", {})
    assert code == 0 and [s["metadata"] for s in lean["sessions"]] == [{"weekday": d} for d in ("Mon", "Tue", "Wed")]
    code, full = _tool_cli(capsys, mem, "list_sessions", {"include_perception": True, "limit": 2})
    assert full["sessions"][0]["metadata"]["perception"] == {"alignment": {"anchor": anchor}}
    assert (len(full["sessions"]), full["total"], full["next_cursor"]) == (2, 3, "p:2")
    code, stats = _tool_cli(capsys, mem, "session_stats", {"limit": 1, "cursor": "p:1"})
    assert [s["session"] for s in stats["sessions"]] == [2] and stats["next_cursor"] == "p:2"
    assert (stats["busiest_session"], stats["busiest_ties"], stats["total_sessions"]) == (2, [3], 3)
    assert "perception" not in stats["sessions"][0]["metadata"]


@pytest.mark.parametrize(
    ("question", "named"),
    [
        ("Where is the backpack?", "backpack"),
        ("When did T0099 disappear?", "T0099"),
        ("How many pianos are there?", "pianos"),
    ],
)
def test_a_question_about_an_unknown_object_is_not_turned_into_another_question(
    capsys: pytest.CaptureFixture[str], question: str, named: str
) -> None:
    code, doc = _ask_cli(capsys, LAB, question, "lab")
    assert code == 1 and doc["answer"] is None and doc["type"] is None
    assert f"no object matches '{named}'" in doc["text"] and "known labels: robot dog" in doc["text"]
