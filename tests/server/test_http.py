"""Streamable HTTP with access control, against a real `ltmem serve --transport http` process."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import anyio
import httpx
import httpx2
import pytest
from mcp import Client
from mcp.client.streamable_http import streamable_http_client
from support.processes import stop

from ltmem.server.http import AccessGuard, check_bind, is_loopback, resolve_token

TOKEN = "test-token-0123456789abcdef"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_for_port(port: int, proc: subprocess.Popen[bytes], deadline_s: float = 60.0) -> None:
    end = time.monotonic() + deadline_s
    pause = threading.Event()
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise AssertionError(f"server exited: {proc.stderr.read().decode() if proc.stderr else ''}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            pause.wait(0.05)
    raise AssertionError("server did not listen in time")


@pytest.fixture(scope="module")
def http_server(lab_memory: tuple[Path, dict[str, Any]]) -> Iterator[str]:
    mem, _ = lab_memory
    port = _free_port()
    env = {**os.environ, "LTMEM_TOKEN": TOKEN}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ltmem",
            "serve",
            "--no-preload",
            "--memory",
            str(mem),
            "--transport",
            "http",
            "--port",
            str(port),
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        _wait_for_port(port, proc)
        yield f"http://127.0.0.1:{port}/mcp"
    finally:
        stop(proc)


def test_requests_without_the_right_token_get_401(http_server: str) -> None:
    body = {"jsonrpc": "2.0", "id": 1, "method": "tools/list"}
    assert httpx.post(http_server, json=body, timeout=10).status_code == 401
    wrong = httpx.post(http_server, json=body, headers={"Authorization": "Bearer nope"}, timeout=10)
    assert wrong.status_code == 401 and wrong.headers["www-authenticate"] == "Bearer"


def test_an_mcp_client_with_the_token_calls_tools(http_server: str) -> None:
    async def go() -> tuple[list[str], dict[str, Any] | None]:
        with anyio.fail_after(60):
            http = httpx2.AsyncClient(headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30)
            async with http, Client(streamable_http_client(http_server, http_client=http)) as client:
                names = [t.name for t in (await client.list_tools()).tools]
                result = await client.call_tool("list_sessions", {})
                return names, result.structured_content

    names, sessions = anyio.run(go)
    assert "get_live" in names and sessions is not None and len(sessions["sessions"]) == 10


def test_serving_off_loopback_without_a_token_is_refused(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "LTMEM_TOKEN"}
    mem = tmp_path / "mem"
    mem.mkdir()
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "ltmem",
            "serve",
            "--no-preload",
            "--memory",
            str(mem),
            "--transport",
            "http",
            "--host",
            "0.0.0.0",
        ],
        env=env,
        capture_output=True,
        timeout=60,
    )
    assert proc.returncode == 1
    assert b"refusing to listen on 0.0.0.0 without a bearer token" in proc.stderr


def test_bind_and_token_rules(tmp_path: Path) -> None:
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")
    check_bind("127.0.0.1", None)
    check_bind("0.0.0.0", TOKEN)
    token_file = tmp_path / "token"
    token_file.write_text(TOKEN + "\n")
    assert resolve_token(token_file, {}) == TOKEN
    assert resolve_token(None, {"LTMEM_TOKEN": TOKEN}) == TOKEN
    assert resolve_token(None, {}) is None
    with pytest.raises(Exception, match="at least 16"):
        resolve_token(None, {"LTMEM_TOKEN": "short"})


def test_guard_limits_body_size_and_rate() -> None:
    async def app(scope: Any, receive: Any, send: Any) -> None:
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"ok"})

    async def go() -> list[int]:
        guard = AccessGuard(app, None, max_body_bytes=10, rate_per_s=0.0, burst=3)
        transport = httpx.ASGITransport(app=guard)
        async with httpx.AsyncClient(transport=transport, base_url="http://t") as client:
            big = await client.post("/", content=b"x" * 11)
            codes = [(await client.get("/")).status_code for _ in range(3)]
        return [big.status_code, *codes]

    assert anyio.run(go) == [413, 200, 200, 429]
