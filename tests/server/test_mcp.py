"""The MCP server through the SDK's in-memory client and through a stdio subprocess, both over real memories: the
scripted lab (`support.scripted`, ingested by the real store) in-process, a simulated scene over stdio."""

from __future__ import annotations

import json
import sqlite3
import sys
from pathlib import Path
from typing import Any

import anyio
import jsonschema
import pytest
from mcp import Client
from mcp.client.stdio import StdioServerParameters
from support.scripted import shared_scripted_memory, track_ids

from ltmem.server.app import build_server, call_local
from ltmem.store.sqlite import SqliteStore
from ltmem.tools import registry

ARGS: dict[str, dict[str, Any]] = {
    "get_live": {"object": "robot dog"},
    "list_events": {"object": "scissors", "limit": 3},
    "get_trajectory": {"object": "blue tote bag"},
    "volatility_rank": {"top_n": 3},
    "compare_sessions": {"object": "fridge", "session_a": 1, "session_b": 10},
    "find_objects": {"query": "refrigerator"},
    "session_stats": {},
    "list_sessions": {},
    "memory_summary": {},
    "answer_query": {"type": "first_appearance", "object": "scissors"},
    "ask": {"question": "Where is the chair now?"},
}


def _server(with_parking: bool = False) -> Any:
    """A server over the scripted memory (the lab alone, or with the parking lot); it opens the store read-only
    when it starts and closes it when it stops."""
    return build_server(shared_scripted_memory(with_parking=with_parking))


def _lab_ids() -> dict[str, str]:
    with SqliteStore(shared_scripted_memory(with_parking=False), read_only=True) as store:
        return track_ids(store, "lab")


def run(coro: Any, *args: Any) -> Any:
    async def bounded() -> Any:
        with anyio.fail_after(60):
            return await coro(*args)

    return anyio.run(bounded)


def test_every_tool_is_listed_read_only_idempotent_with_schemas() -> None:
    async def go() -> Any:
        async with Client(_server()) as client:
            return (await client.list_tools()).tools

    tools = run(go)
    assert [t.name for t in tools] == [s.name for s in registry.TOOLS]
    for t in tools:
        assert t.annotations is not None
        assert t.annotations.read_only_hint is True and t.annotations.idempotent_hint is True
        assert t.annotations.destructive_hint is False
        assert t.output_schema and t.output_schema["type"] == "object"
        assert t.description


def test_every_tool_answers_with_structured_content_matching_its_output_schema() -> None:
    assert set(ARGS) == {s.name for s in registry.TOOLS}

    async def go() -> dict[str, Any]:
        out = {}
        async with Client(_server()) as client:
            schemas = {t.name: t.output_schema for t in (await client.list_tools()).tools}
            for name, args in ARGS.items():
                result = await client.call_tool(name, args)
                assert not result.is_error, (name, result.content)
                jsonschema.validate(result.structured_content, schemas[name])
                assert json.loads(result.content[0].text) == result.structured_content  # type: ignore[union-attr]
                out[name] = result.structured_content
        return out

    out = run(go)
    assert out["get_live"]["objects"][0]["position"] == [3.0, 3.0, 0.0]
    assert out["list_events"]["next_cursor"].startswith("e:")


def test_errors_reach_the_client_as_readable_tool_errors() -> None:
    async def go() -> list[str]:
        async with Client(_server()) as client:
            texts = []
            for args in ({"object": "chair"}, {"object": "spaceship"}, {"object": "fridge", "as_of_session": 99}):
                result = await client.call_tool("get_live", args)
                assert result.is_error
                texts.append(result.content[0].text)  # type: ignore[union-attr]
            return texts

    ambiguous, unknown, session = run(go)
    ids = _lab_ids()
    assert ids["green chair"] in ambiguous and ids["white chair"] in ambiguous
    assert "known labels" in unknown and "robot dog" in unknown
    assert "as_of_session 99" in session and "1..10" in session


def test_a_resource_per_environment_and_the_agent_prompt() -> None:
    async def go() -> tuple[list[str], str, str, list[str]]:
        async with Client(_server(with_parking=True)) as client:
            uris = [str(r.uri) for r in (await client.list_resources()).resources]
            text = (await client.read_resource("ltmem://parking/summary")).contents[0].text  # type: ignore[union-attr]
            prompts = [p.name for p in (await client.list_prompts()).prompts]
            prompt = (await client.get_prompt("ltmem_agent")).messages[0].content.text  # type: ignore[union-attr]
            return uris, text, prompt, prompts

    uris, text, prompt, prompts = run(go)
    assert uris == ["ltmem://lab/summary", "ltmem://parking/summary"]
    assert json.loads(text)["environment"] == "parking"
    assert prompts == ["ltmem_agent"] and "answer_query" in prompt


def test_the_store_is_opened_once_per_server_run_and_closed() -> None:
    opened: list[SqliteStore] = []

    def factory(path: Path) -> SqliteStore:
        opened.append(SqliteStore(path, read_only=True))
        return opened[-1]

    server = build_server(shared_scripted_memory(with_parking=False), store_factory=factory)

    async def go() -> None:
        async with Client(server) as client:
            for _ in range(3):
                assert not (await client.call_tool("list_sessions", {})).is_error

    run(go)
    assert len(opened) == 1
    with pytest.raises(sqlite3.ProgrammingError, match="closed"):
        opened[0].conn.execute("SELECT 1")


def test_call_local_returns_the_mcp_result_and_error_text() -> None:
    ok = run(call_local, _server(), "get_live", {"object": "fridge"})
    assert not ok.is_error and ok.data["objects"][0]["label"] == "fridge"
    bad = run(call_local, _server(), "get_live", {"object": "chair"})
    assert bad.is_error and bad.data is None and bad.message.startswith("Error executing tool get_live:")


def test_stdio_subprocess_serves_a_real_memory(lab_memory: tuple[Path, dict[str, Any]]) -> None:
    mem, truth = lab_memory
    params = StdioServerParameters(
        command=sys.executable, args=["-m", "ltmem", "serve", "--no-preload", "--memory", str(mem)]
    )

    async def go() -> tuple[list[str], dict[str, Any], dict[str, Any]]:
        async with Client(params, read_timeout_seconds=60) as client:
            names = [t.name for t in (await client.list_tools()).tools]
            summary = (await client.call_tool("memory_summary", {})).structured_content
            sessions = (await client.call_tool("list_sessions", {})).structured_content
            return names, summary or {}, sessions or {}

    names, summary, sessions = run(go)
    assert names == [s.name for s in registry.TOOLS]
    assert summary["environment"] == truth["environment"] and summary["sessions"] == truth["sessions"]
    assert len(sessions["sessions"]) == truth["sessions"]
