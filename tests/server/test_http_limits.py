"""`ltmem serve --transport http` hardening against real processes on 127.0.0.1: argument checks in one line,
"serving" logged only once the socket listens, the Bearer scheme in any case, failed authentication rate
limited, and live sessions capped."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import anyio
import httpx
import pytest
from support.processes import stop

from ltmem.server.app import build_server
from ltmem.server.http import MAX_SESSIONS, SESSION_IDLE_S, AccessGuard, http_app

TOKEN = "test-token-0123456789abcdef"
INITIALIZE = {
    "jsonrpc": "2.0",
    "id": 1,
    "method": "initialize",
    "params": {"protocolVersion": "2025-06-18", "capabilities": {}, "clientInfo": {"name": "t", "version": "1"}},
}
MCP_HEADERS = {"Accept": "application/json, text/event-stream", "Authorization": f"Bearer {TOKEN}"}


def _serve(mem: Path, *args: str, env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "ltmem", "serve", "--no-preload", "--memory", str(mem), "--transport", "http", *args],
        env={**os.environ, **(env or {})},
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--path", "mcp"], "path 'mcp' must be a plain URL path starting with '/'"),
        (["--path", ""], "path '' must be a plain URL path starting with '/'"),
        (["--port", "99999"], "port 99999 is outside 1..65535"),
        (["--port", "-5"], "port -5 is outside 1..65535"),
    ],
)
def test_bad_serve_arguments_are_one_line_and_never_serve(
    lab_memory: tuple[Path, dict[str, Any]], args: list[str], message: str
) -> None:
    proc = _serve(lab_memory[0], *args)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode in (1, 2) and message in err
    assert "Traceback" not in err and "serving" not in err


def test_an_empty_token_file_is_one_line(lab_memory: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    empty = tmp_path / "token"
    empty.write_text("\n")
    proc = _serve(lab_memory[0], "--token-file", str(empty))
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and err.strip() == (
        f"ltmem serve: error: field '--token-file': {empty} is empty: put the token on its first line"
    )


def test_a_port_in_use_is_one_line_and_never_logs_serving(lab_memory: tuple[Path, dict[str, Any]]) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = _serve(lab_memory[0], "--port", str(port))
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and f"cannot listen on 127.0.0.1 port {port}" in err
    assert "serving" not in err and "Traceback" not in err


@pytest.fixture(scope="module")
def served(lab_memory: tuple[Path, dict[str, Any]]) -> Iterator[str]:
    """A server on an OS-chosen free port; yields its URL once it has logged "serving"."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = _serve(lab_memory[0], "--port", str(port), env={"LTMEM_TOKEN": TOKEN})
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()
        assert f"serving MCP over HTTP on http://127.0.0.1:{port}/mcp" in line, line
        # Logged only once bound and listening: a connection right now succeeds, with no retry.
        socket.create_connection(("127.0.0.1", port), timeout=10).close()
        yield f"http://127.0.0.1:{port}/mcp"
    finally:
        stop(proc)


def test_the_bearer_scheme_is_case_insensitive(served: str) -> None:
    body = {"jsonrpc": "2.0", "id": 1, "method": "tools/list"}
    for scheme in ("bearer", "BEARER", "BeArEr"):
        ok = httpx.post(served, json=INITIALIZE, headers={**MCP_HEADERS, "Authorization": f"{scheme} {TOKEN}"})
        assert ok.status_code == 200, (scheme, ok.text)
    for header in (f"Basic {TOKEN}", TOKEN, f"Bearer{TOKEN}", f"Bearer {TOKEN}x"):
        assert httpx.post(served, json=body, headers={"Authorization": header}).status_code == 401


def test_live_sessions_are_capped_and_idle_ones_close_sooner(served: str) -> None:
    codes: list[int] = []
    with httpx.Client(timeout=30) as client:
        while len([c for c in codes if c != 429]) <= MAX_SESSIONS:  # the rate limit answers 429: ask again
            codes.append(client.post(served, json=INITIALIZE, headers=MCP_HEADERS).status_code)
    opened = [c for c in codes if c != 429]
    assert opened[:-1].count(200) >= MAX_SESSIONS - 4  # the Bearer test above holds up to 3 of them
    assert opened[-1] == 503
    server = build_server(Path("unused"))
    http_app(server, "127.0.0.1", None)
    assert server.session_manager.session_idle_timeout == SESSION_IDLE_S <= 600


def test_failed_authentication_is_rate_limited_too() -> None:
    async def app(scope: Any, receive: Any, send: Any) -> None:
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"ok"})

    async def go() -> list[int]:
        guard = AccessGuard(app, TOKEN, rate_per_s=0.0, burst=3)
        transport = httpx.ASGITransport(app=guard)
        async with httpx.AsyncClient(transport=transport, base_url="http://t") as client:
            wrong = [(await client.get("/", headers={"Authorization": "Bearer guess"})).status_code for _ in range(4)]
            right = (await client.get("/", headers={"Authorization": f"Bearer {TOKEN}"})).status_code
        return [*wrong, right]

    assert anyio.run(go) == [401, 401, 401, 429, 429]
