"""`ltmem tool`'s direct call gives what an MCP client gets: the same structured result, the same error text."""

from __future__ import annotations

import dataclasses
import sqlite3
from typing import Any

import anyio
import pytest
from support.scripted import shared_scripted_memory

from ltmem.server.app import build_server, call_local
from ltmem.store.sqlite import SqliteStore
from ltmem.tools import registry
from ltmem.tools.calls import call_direct
from ltmem.tools.memory import Memory

CALLS: list[tuple[str, dict[str, Any]]] = [
    ("get_live", {"object": "fridge"}),
    ("get_live", {"object": "chair"}),  # several tracks: an error listing them
    ("get_live", {"environment": "attic"}),
    ("list_events", {"object": "scissors", "limit": 2}),
    ("find_objects", {"query": "refrigerator"}),
    ("compare_sessions", {"object": "fridge", "session_a": 1, "session_b": 99}),
    ("list_sessions", {"cursor": "e:3"}),
    ("answer_query", {"type": "first_appearance", "object": "scissors"}),
]


@pytest.mark.parametrize(("name", "args"), CALLS, ids=[f"{n}-{i}" for i, (n, _) in enumerate(CALLS)])
def test_the_direct_call_equals_the_mcp_call(name: str, args: dict[str, Any]) -> None:
    mem = shared_scripted_memory(with_parking=False)
    over_mcp = anyio.run(call_local, build_server(mem), name, args)
    with SqliteStore(mem, read_only=True) as store:
        direct = call_direct(registry.get(name), Memory(store), args)
    assert (direct.is_error, direct.data, direct.message) == (over_mcp.is_error, over_mcp.data, over_mcp.message)


def _failing(error: Exception) -> registry.ToolSpec:
    def fails(memory: Any) -> Any:
        raise error

    return dataclasses.replace(registry.get("list_sessions"), fn=fails)


def test_a_bug_keeps_its_text_out_of_the_message() -> None:
    spec = _failing(KeyError("internal detail"))
    with SqliteStore(shared_scripted_memory(with_parking=False), read_only=True) as store:
        result = call_direct(spec, Memory(store), {})
    assert result.is_error and result.message == "Error executing tool list_sessions"


def test_a_damaged_file_is_named_in_the_message() -> None:
    spec = _failing(sqlite3.DatabaseError("database disk image is malformed"))
    with SqliteStore(shared_scripted_memory(with_parking=False), read_only=True) as store:
        result = call_direct(spec, Memory(store), {})
    assert result.is_error and "malformed" in result.message and "ltmem.sqlite" in result.message
