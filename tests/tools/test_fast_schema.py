"""The output schemas the MCP server publishes (`registry.fast_schema`) accept and refuse the same results as the
result models' own JSON schemas: real results of every tool and answer type, and each of them broken."""

from __future__ import annotations

import copy
import json
from collections.abc import Iterator
from typing import Any

import pytest
from jsonschema.validators import validator_for
from support.scripted import shared_scripted_memory

from ltmem.models import ASK_TYPES
from ltmem.store.sqlite import SqliteStore
from ltmem.tools import registry
from ltmem.tools.memory import Memory

CALLS: list[tuple[str, dict[str, Any]]] = [
    ("get_live", {"object": "brown basket"}),
    ("get_live", {"as_of_session": 3, "limit": 5}),
    ("list_events", {}),
    ("list_events", {"object": "brown basket", "include_none": True}),
    ("get_trajectory", {"object": "robot dog"}),
    ("volatility_rank", {"top_n": 5}),
    ("compare_sessions", {"object": "robot dog", "session_a": 1, "session_b": 10}),
    ("session_stats", {}),
    ("list_sessions", {"include_perception": True}),
    ("memory_summary", {}),
]
ANSWERS: list[tuple[str, dict[str, Any]]] = [
    ("answer_query", {"type": "move_count", "object": "brown basket"}),
    ("answer_query", {"type": "event_at", "object": "robot dog", "sessions": [6]}),
    ("answer_query", {"type": "same_location", "object": "robot dog", "sessions": [1, 10]}),
    ("answer_query", {"type": "trajectory", "object": "robot dog"}),
    ("answer_query", {"type": "inventory"}),
    ("answer_query", {"type": "most_stable"}),
    ("answer_query", {"type": "session_diff", "sessions": [4, 5]}),
    ("answer_query", {"type": "move_count", "object": "chair"}),  # several candidates
]


@pytest.fixture(scope="module")
def results() -> Iterator[list[tuple[str, dict[str, Any]]]]:
    with SqliteStore(shared_scripted_memory(with_parking=True), read_only=True) as store:
        memory = Memory(store)
        out = []
        for name, args in CALLS + ANSWERS:
            spec = registry.get(name)
            out.append((name, spec.run(memory, spec.validate({"environment": "lab", **args}))))
        yield out


def _broken(data: dict[str, Any]) -> Iterator[dict[str, Any]]:
    """`data` broken one way at a time: each field dropped, nulled, given the wrong type, and an extra field."""
    yield {**data, "surplus": 1}
    for key, value in data.items():
        yield {k: v for k, v in data.items() if k != key}
        for wrong in (None, "text", 7, [1], {"x": 1}):
            if wrong != value:
                yield {**data, key: wrong}
        if isinstance(value, dict):
            for inner in _broken(value):
                yield {**data, key: inner}
        if isinstance(value, list) and value and isinstance(value[0], dict):
            for inner in _broken(value[0]):
                yield {**data, key: [inner, *copy.deepcopy(value[1:])]}


def _valid(schema: dict[str, Any], data: Any) -> bool:
    return bool(validator_for(schema)(schema).is_valid(data))


def test_fast_schemas_accept_and_refuse_what_the_models_schemas_do(
    results: list[tuple[str, dict[str, Any]]],
) -> None:
    checked = refused = 0
    for name, data in results:
        spec = registry.get(name)
        slow, fast = spec.result_model.model_json_schema(), spec.output_schema
        assert _valid(slow, data) and _valid(fast, data), (name, data)
        for broken in _broken(data):
            # one tightening: an answer must name its type (every answer does), where the oneOf let a body that
            # fits one type only pass without it
            expected = _valid(slow, broken) and (name != "answer_query" or "type" in broken)
            assert _valid(fast, broken) == expected, (name, json.dumps(broken)[:300])
            checked += 1
            refused += not expected
    assert refused > 100 and checked > refused  # the broken results did test refusals (and some acceptances)


def test_an_answer_must_fit_the_body_of_its_own_type() -> None:
    schema = registry.get("answer_query").output_schema
    move = {"type": "move_count", "answer": {"count": 2}, "text": "moved twice"}
    assert _valid(schema, move)
    assert not _valid(schema, {**move, "answer": {"value": True}})  # a yes/no body under move_count
    assert not _valid(schema, {**move, "type": "moved_at"})  # and the reverse
    assert not _valid(schema, {k: v for k, v in move.items() if k != "type"})
    assert not _valid(schema, {**move, "type": "colour"})
    assert "$defs" not in json.dumps(schema) and "oneOf" not in json.dumps(schema)
    assert set(schema["properties"]["type"]["enum"]) == {*ASK_TYPES, "unsupported"}
