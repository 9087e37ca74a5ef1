"""The token budget of an answer, as `ltmem ask --json` reports it (`tokens.tool_output`: WordPiece tokens of the
tool results it read, counted by `tools.tokens`): a one-object answer reads at most 150, the landmark answer at
most 250. A trajectory (one position per session) and the whole-room answers grow with the memory and are paged
instead."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from support.scripted import shared_scripted_memory

from ltmem.store.sqlite import SqliteStore
from ltmem.tools import registry
from ltmem.tools.ask import ask
from ltmem.tools.memory import Memory
from ltmem.tools.tokens import count_tokens

ONE_OBJECT = [
    ("When did the scissors first appear?", "first_appearance"),
    ("What happened to the robot dog at Session 6?", "event_at"),
    ("Did the brown basket move at Session 6?", "moved_at"),
    ("Was the vacuum in the room at Session 9?", "present_at"),
    ("Did the green chair come back at Session 9?", "reappeared_at"),
    ("Did the fridge stay in place at Session 4?", "stayed_at"),
    ("Was the robot dog in the same location in S1 and S10?", "same_location"),
    ("How many times did the brown basket move?", "move_count"),
    ("When was the last time the brown basket moved?", "last_move"),
    ("Where is the green chair now?", "current_location"),
    ("Where was the robot dog at Session 7?", "current_location"),
    ("When did the scissors go missing?", "disappearance"),
    ("Was the green chair here during S3–S6?", "present_during"),
]


@pytest.fixture(scope="module")
def memory() -> Iterator[Memory]:
    with SqliteStore(shared_scripted_memory(with_parking=True), read_only=True) as store:
        yield Memory(store)


def _reported_and_recounted(memory: Memory, question: str, qtype: str) -> tuple[int, int]:
    result = ask(memory, question, environment="lab")
    assert result.type == qtype
    recount = sum(
        count_tokens(registry.compact_json(registry.get(c.name).run(memory, c.args))) for c in result.tool_calls
    )
    return result.tokens.tool_output, recount


@pytest.mark.parametrize(("question", "qtype"), ONE_OBJECT, ids=[f"{t}: {q}" for q, t in ONE_OBJECT])
def test_a_one_object_answer_reads_at_most_150_tokens(memory: Memory, question: str, qtype: str) -> None:
    reported, recount = _reported_and_recounted(memory, question, qtype)
    assert reported == recount and 0 < reported <= 150


def test_the_landmark_answer_reads_at_most_250_tokens(memory: Memory) -> None:
    reported, recount = _reported_and_recounted(memory, "Can I use the printer as a navigation landmark?", "landmark")
    assert reported == recount and 0 < reported <= 250


def test_the_inventory_reads_compact_rows(memory: Memory) -> None:
    """A page of all objects leaves out the per-object counts (one object's state keeps them): the inventory
    reads at most 75 tokens per object in the room (it read 97 with the counts)."""
    result = ask(memory, "What is in the room right now?", environment="lab")
    assert result.type == "inventory"
    rows = registry.get("get_live").run(memory, {"environment": "lab", "limit": 500})["objects"]
    assert rows and all("move_count" not in r and "change_count" not in r and "volatility" in r for r in rows)
    assert 0 < result.tokens.tool_output <= 75 * len(rows)
    one = registry.get("get_live").run(memory, {"environment": "lab", "object": rows[0]["track_id"]})["objects"][0]
    assert {"move_count", "change_count", "last_seen_session"} <= set(one)
