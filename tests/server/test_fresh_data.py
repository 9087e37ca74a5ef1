"""A running server sees what `ingest --replace` changed: its snapshot cache is keyed on each session's content
digest, so a replaced session with the same index, id and number of observations is not served stale.

The server is a real `ltmem serve` subprocess over stdio; the replacement is `ltmem ingest --replace` run as
another process while the server keeps its session open."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import anyio
from mcp import Client
from mcp.client.stdio import StdioServerParameters
from support.scripted import OFFICE, ingest, session_documents, write_documents

SESSIONS = 3


def _docs(sofa_in_s3: tuple[float, float, float]) -> list[dict[str, Any]]:
    script = dict(OFFICE)
    label, volatility, seen = script["sofa"]
    script["sofa"] = (label, volatility, {**seen, 3: sofa_in_s3})
    return session_documents("office", SESSIONS, script, seed=3)


def test_a_running_server_serves_the_replaced_session(tmp_path: Path) -> None:
    before, after = _docs((0.0, 0.5, 0.0)), _docs((0.0, 4.5, 0.0))
    assert len(before[2]["observations"]) == len(after[2]["observations"])  # same count: only the content differs
    mem = ingest(write_documents(before, tmp_path / "before"), tmp_path / "mem")
    replaced = write_documents(after[2:], tmp_path / "after")
    params = StdioServerParameters(
        command=sys.executable, args=["-m", "ltmem", "serve", "--no-preload", "--memory", str(mem)]
    )

    async def go() -> tuple[Any, Any, Any]:
        with anyio.fail_after(120):
            async with Client(params, read_timeout_seconds=60) as client:
                first = (await client.call_tool("get_live", {"object": "sofa"})).structured_content
                run = await anyio.run_process(
                    [sys.executable, "-m", "ltmem", "ingest", "--replace", "--memory", str(mem), *map(str, replaced)],
                    check=False,
                    stderr=subprocess.PIPE,
                )
                assert run.returncode == 0, run.stderr.decode()
                second = (await client.call_tool("get_live", {"object": "sofa"})).structured_content
                since = {"object": "sofa", "session_from": 3}
                events = (await client.call_tool("list_events", since)).structured_content
                return first, second, events

    first, second, events = anyio.run(go)
    assert first is not None and first["objects"][0]["position"] == [0.0, 0.5, 0.0]
    assert second is not None and second["objects"][0]["position"] == [0.0, 4.5, 0.0]
    assert events is not None and [e["type"] for e in events["events"]] == ["MOVE"], json.dumps(events)
