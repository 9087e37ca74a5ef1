"""Streamable HTTP transport with access control: loopback by default; any other address needs a bearer token.

Every request without `Authorization: Bearer <token>` (when a token is set) gets 401. Request bodies are capped
and each client address is rate limited.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import logging
import os
import time
from collections.abc import Awaitable, Callable, MutableMapping
from pathlib import Path
from typing import Any

from ltmem.errors import InputError

log = logging.getLogger(__name__)

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

MAX_BODY_BYTES = 1_000_000
RATE_PER_S = 50.0
BURST = 100


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def resolve_token(token_file: Path | None, env: MutableMapping[str, str] | None = None) -> str | None:
    """The bearer token from `--token-file` (first line), else $LTMEM_TOKEN; None when neither is set."""
    env = os.environ if env is None else env
    if token_file is not None:
        try:
            token = token_file.read_text(encoding="utf-8").strip().splitlines()[0].strip()
        except (OSError, IndexError, UnicodeDecodeError) as exc:
            raise InputError(f"cannot read a token from {token_file}: {exc}", field="--token-file") from exc
    else:
        token = env.get("LTMEM_TOKEN", "").strip()
    if not token:
        return None
    if len(token) < 16:
        raise InputError("the bearer token must be at least 16 characters", field="token")
    return token


def check_bind(host: str, token: str | None) -> None:
    """Refuse to serve a non-loopback address without a token."""
    if not is_loopback(host) and token is None:
        raise InputError(
            f"refusing to listen on {host} without a bearer token: set LTMEM_TOKEN or pass --token-file "
            "(or bind to 127.0.0.1)",
            field="--host",
        )


class AccessGuard:
    """ASGI middleware: bearer token (when set), body size cap and a per-client token-bucket rate limit."""

    def __init__(
        self,
        app: ASGIApp,
        token: str | None,
        *,
        max_body_bytes: int = MAX_BODY_BYTES,
        rate_per_s: float = RATE_PER_S,
        burst: int = BURST,
    ) -> None:
        self.app = app
        self.expected = f"Bearer {token}".encode() if token else None
        self.max_body_bytes = max_body_bytes
        self.rate_per_s = rate_per_s
        self.burst = burst
        self._buckets: dict[str, tuple[float, float]] = {}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        if self.expected is not None:
            got = headers.get(b"authorization", b"")
            if not hmac.compare_digest(got, self.expected):
                await _reply(send, 401, "missing or wrong bearer token", {b"www-authenticate": b"Bearer"})
                return
        client = (scope.get("client") or ("?", 0))[0]
        if not self._allow(str(client)):
            await _reply(send, 429, "too many requests")
            return
        length = headers.get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_body_bytes:
            await _reply(send, 413, "request body too large")
            return
        await self.app(scope, receive, send)

    def _allow(self, client: str) -> bool:
        now = time.monotonic()
        tokens, last = self._buckets.get(client, (float(self.burst), now))
        tokens = min(float(self.burst), tokens + (now - last) * self.rate_per_s)
        if tokens < 1.0:
            self._buckets[client] = (tokens, now)
            return False
        self._buckets[client] = (tokens - 1.0, now)
        return True


async def _reply(send: Send, status: int, message: str, extra: dict[bytes, bytes] | None = None) -> None:
    body = json.dumps({"error": message}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    headers += list((extra or {}).items())
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


def run_http(server: Any, host: str, port: int, token: str | None, *, path: str = "/mcp") -> None:
    """Serve `server` (an MCPServer) over streamable HTTP until interrupted; logs go to stderr."""
    import uvicorn

    check_bind(host, token)
    app = server.streamable_http_app(streamable_http_path=path, host=host, max_request_body_size=MAX_BODY_BYTES)
    guarded = AccessGuard(app, token)
    log.warning("ltmem serving MCP over HTTP on http://%s:%d%s%s", host, port, path, " (token required)" * bool(token))
    uvicorn.run(guarded, host=host, port=port, log_level="warning", lifespan="on")
