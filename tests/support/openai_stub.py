"""A scripted OpenAI-compatible chat-completions server on 127.0.0.1, for tests (a real HTTP server in a thread).

Each POST /v1/chat/completions pops the next scripted `Reply`; when the script is empty the `default` reply is
used. Requests are recorded (parsed JSON bodies) so tests can check what was sent.
"""

from __future__ import annotations

import json
import threading
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


@dataclass
class Reply:
    content: str | None = None
    """Assistant message content (ignored when `raw` is set)."""
    tool_calls: list[dict[str, Any]] | None = None
    """[{"name": ..., "arguments": {...} or "json text"}]"""
    status: int = 200
    raw: bytes | None = None
    """Send these bytes as the whole body instead of a chat completion."""
    hang: bool = False
    """Never answer (until the server stops): exercises client timeouts."""
    reject_response_format: bool = False
    """Answer 400 if the request carries response_format (an endpoint without json_schema support)."""
    prompt_tokens: int = 50
    completion_tokens: int = 10

    @staticmethod
    def json(obj: Any, **kw: Any) -> Reply:
        return Reply(content=json.dumps(obj), **kw)

    @staticmethod
    def call(name: str, arguments: dict[str, Any] | str, **kw: Any) -> Reply:
        return Reply(tool_calls=[{"name": name, "arguments": arguments}], **kw)


@dataclass
class OpenAIStub:
    script: deque[Reply] = field(default_factory=deque)
    default: Reply = field(default_factory=lambda: Reply(status=500, content="script exhausted"))
    requests: list[dict[str, Any]] = field(default_factory=list)
    headers: list[dict[str, str]] = field(default_factory=list)
    _server: ThreadingHTTPServer | None = None
    _thread: threading.Thread | None = None
    _stop: threading.Event = field(default_factory=threading.Event)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def base_url(self) -> str:
        assert self._server is not None
        host, port = self._server.server_address[:2]
        return f"http://{host!s}:{port}/v1"

    def push(self, *replies: Reply | Iterable[Reply]) -> None:
        for r in replies:
            if isinstance(r, Reply):
                self.script.append(r)
            else:
                self.script.extend(r)

    def _next(self) -> Reply:
        with self._lock:
            return self.script.popleft() if self.script else self.default

    def start(self) -> OpenAIStub:
        stub = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:  # quiet
                pass

            def do_POST(self) -> None:
                length = int(self.headers.get("Content-Length") or 0)
                body = self.rfile.read(length)
                try:
                    parsed = json.loads(body)
                except ValueError:
                    parsed = {"_unparsed": body.decode("utf-8", "replace")}
                with stub._lock:
                    stub.requests.append(parsed)
                    stub.headers.append(dict(self.headers.items()))
                reply = stub._next()
                if reply.hang:
                    stub._stop.wait(30)
                    return
                if reply.reject_response_format and "response_format" in parsed:
                    self._send(400, json.dumps({"error": {"message": "response_format is not supported"}}).encode())
                    return
                if reply.raw is not None:
                    self._send(reply.status, reply.raw)
                    return
                if reply.status != 200:
                    self._send(reply.status, json.dumps({"error": {"message": reply.content or "error"}}).encode())
                    return
                message: dict[str, Any] = {"role": "assistant", "content": reply.content}
                if reply.tool_calls:
                    message["tool_calls"] = [
                        {
                            "id": f"call_{i}",
                            "type": "function",
                            "function": {
                                "name": c["name"],
                                "arguments": c["arguments"]
                                if isinstance(c["arguments"], str)
                                else json.dumps(c["arguments"]),
                            },
                        }
                        for i, c in enumerate(reply.tool_calls)
                    ]
                out = {
                    "id": "chatcmpl-stub",
                    "object": "chat.completion",
                    "model": parsed.get("model", "stub"),
                    "choices": [
                        {
                            "index": 0,
                            "message": message,
                            "finish_reason": "tool_calls" if reply.tool_calls else "stop",
                        }
                    ],
                    "usage": {
                        "prompt_tokens": reply.prompt_tokens,
                        "completion_tokens": reply.completion_tokens,
                        "total_tokens": reply.prompt_tokens + reply.completion_tokens,
                    },
                }
                self._send(200, json.dumps(out).encode())

            def _send(self, status: int, data: bytes) -> None:
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        class QuietServer(ThreadingHTTPServer):
            def handle_error(self, request: Any, client_address: Any) -> None:  # a client gave up: expected here
                pass

        self._server = QuietServer(("127.0.0.1", 0), Handler)
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, name="openai-stub", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> OpenAIStub:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
