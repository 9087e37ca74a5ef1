"""Streamable HTTP transport with access control: loopback by default; any other address needs a bearer token.

Every request without `Authorization: Bearer <token>` (when a token is set; the scheme in any case) gets 401.
Each client address is rate limited, failed authentications included; request bodies and live sessions are capped.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import logging
import os
import re
import socket
import time
from collections.abc import Awaitable, Callable, MutableMapping
from pathlib import Path
from typing import Any

from ..errors import InputError

log = logging.getLogger(__name__)

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

MAX_BODY_BYTES = 1_000_000
RATE_PER_S = 50.0
BURST = 100
MAX_SESSIONS = 256
"""Live MCP sessions at most; a further `initialize` gets 503 until one ends or idles out."""
SESSION_IDLE_S = 300.0
"""A session with no request in flight for this long is closed (the SDK's default is 30 minutes)."""
MAX_CLIENTS = 10_000
"""Rate-limit buckets kept; beyond it, buckets that have refilled (idle clients) are forgotten."""
_PATH = re.compile(r"^/[A-Za-z0-9._~/-]*$")


def check_port(text: str) -> int:
    """argparse type for --port: an integer in 1..65535 (the OS would silently wrap 99999)."""
    try:
        port = int(text)
    except ValueError:
        raise ValueError(f"not a port number: {text!r}") from None
    if not 1 <= port <= 65535:
        raise ValueError(f"port {port} is outside 1..65535")
    return port


def check_path(path: str) -> str:
    if not _PATH.match(path):
        raise InputError(f"path {path!r} must be a plain URL path starting with '/', e.g. /mcp", field="--path")
    return path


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
            lines = token_file.read_text(encoding="utf-8").strip().splitlines()
        except OSError as exc:
            raise InputError(f"cannot read a token from {token_file}: {exc.strerror}", field="--token-file") from None
        except UnicodeDecodeError:
            raise InputError(f"{token_file} is not UTF-8 text", field="--token-file") from None
        if not lines:
            raise InputError(f"{token_file} is empty: put the token on its first line", field="--token-file")
        token = lines[0].strip()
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
        self.expected = token.encode() if token else None
        self.max_body_bytes = max_body_bytes
        self.rate_per_s = rate_per_s
        self.burst = burst
        self._buckets: dict[str, tuple[float, float]] = {}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        client = (scope.get("client") or ("?", 0))[0]
        if not self._allow(str(client)):  # before the token check, so that guessing tokens is rate limited too
            await _reply(send, 429, "too many requests")
            return
        if self.expected is not None:
            scheme, _, credential = headers.get(b"authorization", b"").strip().partition(b" ")
            # RFC 7235: the scheme is case-insensitive; compare_digest on the credential alone.
            if scheme.lower() != b"bearer" or not hmac.compare_digest(credential.strip(), self.expected):
                await _reply(send, 401, "missing or wrong bearer token", {b"www-authenticate": b"Bearer"})
                return
        length = headers.get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_body_bytes:
            await _reply(send, 413, "request body too large")
            return
        await self.app(scope, receive, send)

    def _allow(self, client: str) -> bool:
        now = time.monotonic()
        if len(self._buckets) >= MAX_CLIENTS and client not in self._buckets:
            rate, full = self.rate_per_s, self.burst
            self._buckets = {c: (t, last) for c, (t, last) in self._buckets.items() if t + (now - last) * rate < full}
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


def bind(host: str, port: int) -> socket.socket:
    """The listening socket, bound now: a port in use or an address this machine lacks is one line."""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
        sock = socket.socket(family, kind, proto)
    except (OSError, UnicodeError) as exc:
        raise InputError(f"cannot listen on {host}: {exc}", field="--host") from None
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        sock.listen(2048)  # connections queue from now on, so "serving" is true when it is logged
    except OSError as exc:
        sock.close()
        raise InputError(f"cannot listen on {host} port {port}: {exc.strerror}", field="--port") from None
    sock.set_inheritable(True)
    return sock


def http_app(server: Any, host: str, token: str | None, *, path: str = "/mcp") -> AccessGuard:
    """`server` (an MCPServer) as a guarded streamable-HTTP ASGI app: token, rate, body and session limits."""
    check_bind(host, token)
    check_path(path)
    app = server.streamable_http_app(
        streamable_http_path=path,
        host=host,
        max_request_body_size=MAX_BODY_BYTES,
        max_sessions=MAX_SESSIONS,
        session_idle_timeout=SESSION_IDLE_S,
    )
    return AccessGuard(app, token)


def run_http(server: Any, host: str, port: int, token: str | None, *, path: str = "/mcp") -> None:
    """Serve `server` (an MCPServer) over streamable HTTP until interrupted; logs go to stderr."""
    import uvicorn

    guarded = http_app(server, host, token, path=path)
    sock = bind(host, port)
    shown = f"[{host}]" if ":" in host else host
    log.warning("ltmem serving MCP over HTTP on http://%s:%d%s%s", shown, port, path, " (token required)" * bool(token))
    uvicorn.Server(uvicorn.Config(guarded, log_level="warning", lifespan="on")).run(sockets=[sock])
