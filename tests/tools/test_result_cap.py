"""Every tool result is capped (MAX_RESULT_BYTES of compact JSON): the longest list is cut, `truncated` and
`omitted` say so, and a paged tool's cursor resumes right after the last item returned."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import anyio
import pytest

from ltmem.commands.shipped import Ingestor
from ltmem.ingestion.session_files import MAX_METADATA_BYTES, session_from_document
from ltmem.server.app import build_server, call_local
from ltmem.store.sqlite import SqliteStore
from ltmem.tools import registry
from ltmem.tools.memory import Memory

SESSIONS = 24  # x ~16 KiB of metadata each: well over the cap


@pytest.fixture(scope="module")
def big_metadata(tmp_path_factory: pytest.TempPathFactory) -> Path:
    mem = tmp_path_factory.mktemp("cap") / "mem"
    docs = [
        {
            "schema": "ltmem.session/v1",
            "environment": "hall",
            "session": {"index": k, "metadata": {"log": "x" * (MAX_METADATA_BYTES - 100)}},
            "observations": [{"id": f"S{k}/box", "label": "box", "centroid": [0.0, 0.0, float(k) / 100]}],
        }
        for k in range(1, SESSIONS + 1)
    ]
    with SqliteStore(mem) as store:
        Ingestor(store).ingest([session_from_document(d) for d in docs])
    return mem


@pytest.mark.parametrize("tool", ["list_sessions", "session_stats"])
def test_a_result_over_the_cap_is_cut_and_says_so_over_mcp(big_metadata: Path, tool: str) -> None:
    result = anyio.run(call_local, build_server(big_metadata), tool, {})
    assert not result.is_error, result.message  # the client validated it against the output schema
    assert len(result.message.encode("utf-8")) <= registry.MAX_RESULT_BYTES
    data = result.data
    assert data is not None and data["truncated"] is True
    assert 0 < len(data["sessions"]) < SESSIONS and data["omitted"] == SESSIONS - len(data["sessions"])
    index = "index" if tool == "list_sessions" else "session"
    assert [s[index] for s in data["sessions"]] == list(range(1, len(data["sessions"]) + 1))


def test_a_result_within_the_cap_is_untouched(big_metadata: Path) -> None:
    result = anyio.run(call_local, build_server(big_metadata), "get_trajectory", {"object": "box"})
    assert result.data is not None and "truncated" not in result.data and len(result.data["points"]) == SESSIONS


@pytest.fixture(scope="module")
def memory() -> Any:
    from support.memories import shared_memory

    with SqliteStore(shared_memory(seed=7)[0], read_only=True) as store:
        yield Memory(store)


@pytest.mark.parametrize(
    ("tool", "key", "ident"), [("list_events", "events", "id"), ("get_live", "objects", "track_id")]
)
def test_following_the_cursor_of_cut_pages_returns_every_item_once(
    memory: Memory, tool: str, key: str, ident: str
) -> None:
    spec = registry.get(tool)
    full = registry.compact(spec(memory, {"limit": 500}))[key]
    assert len(full) > 5
    seen: list[Any] = []
    args: dict[str, Any] = {"limit": 500}
    for _ in range(len(full)):
        page = registry.bound(tool, args, registry.compact(spec(memory, args)), max_bytes=1200)
        assert len(json.dumps(page, separators=(",", ":"))) <= 1200 and page[key]
        seen += [item[ident] for item in page[key]]
        if "next_cursor" not in page:
            break
        assert page["truncated"] is True
        args = {"limit": 500, "cursor": page["next_cursor"]}
    assert seen == [item[ident] for item in full]


@pytest.mark.parametrize("tool", ["list_sessions", "session_stats"])
def test_the_cursor_of_a_cut_list_returns_every_session_once_over_mcp(big_metadata: Path, tool: str) -> None:
    async def pages() -> list[dict[str, Any]]:
        from mcp import Client

        out: list[dict[str, Any]] = []
        args: dict[str, Any] = {}
        async with Client(build_server(big_metadata)) as client:
            for _ in range(SESSIONS):
                result = await client.call_tool(tool, args)
                assert not result.is_error and result.structured_content is not None
                out.append(result.structured_content)
                if "next_cursor" not in result.structured_content:
                    break
                args = {"cursor": result.structured_content["next_cursor"]}
        return out

    got = anyio.run(pages)
    assert len(got) > 1 and all(p["truncated"] for p in got[:-1]) and "truncated" not in got[-1]
    index = "index" if tool == "list_sessions" else "session"
    assert [s[index] for p in got for s in p["sessions"]] == list(range(1, SESSIONS + 1))


def test_a_bad_page_cursor_is_an_input_error(big_metadata: Path) -> None:
    result = anyio.run(call_local, build_server(big_metadata), "list_sessions", {"cursor": "e:3"})
    assert result.is_error and "invalid cursor 'e:3'" in result.message
