"""A scripted OpenAI-compatible chat-completions server on 127.0.0.1 (a real HTTP server in a thread).

`ScriptedEndpoint` answers each POST with the next scripted `Reply` (tests `push` them: content, tool calls, an
error status, raw bytes, a hang, a refusal of `response_format`); once the script is empty, `respond` answers
(by default the `default` reply). It records every request body and its headers so that tests can check what was
sent.

`ScriptedJudgeEndpoint` is the endpoint of the `full+llm` evaluation method: it stands in for a model so that the
LLM judge's whole path (prompt, HTTP, JSON-Schema-constrained reply, validation, token accounting) runs offline.
Its "model" is no new rule: it derives each verdict from the evidence the judge's prompt carries with the
reasoning layer's own rules (see `judge_verdict`). Token usage is counted with the shipped MiniLM WordPiece
tokenizer (`ltmem.tools.tokens.TOKENIZER`) over the request's messages and the reply. Any other request (a
volatility prior) gets `{"volatility": 0.3}`. This measures the plumbing and the token cost of judging only the
ambiguous cases, not a real model's judgement.
"""

from __future__ import annotations

import json
import threading
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Self

from ..config import ReidConfig
from ..memory.judge import CandidateEvidence, DeterministicJudge, JudgeCase
from ..models import Decision
from ..tools.tokens import count_tokens

EVEN_ODDS = 0.5
"""A calibrated appearance posterior P(same | appearance) below this says "more likely another object"."""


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
    prompt_tokens: int | None = 50
    """Usage reported for the prompt; None: counted with the WordPiece tokenizer over the request's messages."""
    completion_tokens: int | None = 10
    """Usage reported for the reply; None: counted with the WordPiece tokenizer over the content."""

    @staticmethod
    def json(obj: Any, **kw: Any) -> Reply:
        return Reply(content=json.dumps(obj), **kw)

    @staticmethod
    def call(name: str, arguments: dict[str, Any] | str, **kw: Any) -> Reply:
        return Reply(tool_calls=[{"name": name, "arguments": arguments}], **kw)


@dataclass
class ScriptedEndpoint:
    script: deque[Reply] = field(default_factory=deque)
    default: Reply = field(default_factory=lambda: Reply(status=500, content="script exhausted"))
    requests: list[dict[str, Any]] = field(default_factory=list)
    """Every request body, parsed (`{"_unparsed": text}` when it is not JSON)."""
    headers: list[dict[str, str]] = field(default_factory=list)
    _server: ThreadingHTTPServer | None = None
    _thread: threading.Thread | None = None
    _stop: threading.Event = field(default_factory=threading.Event)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def base_url(self) -> str:
        assert self._server is not None, "start() the endpoint first"
        host, port = self._server.server_address[:2]
        return f"http://{host!s}:{port}/v1"

    def push(self, *replies: Reply | Iterable[Reply]) -> None:
        for r in replies:
            if isinstance(r, Reply):
                self.script.append(r)
            else:
                self.script.extend(r)

    def respond(self, request: dict[str, Any]) -> Reply:
        """The reply once the script is empty."""
        return self.default

    def _next(self, request: dict[str, Any]) -> Reply:
        with self._lock:
            scripted = self.script.popleft() if self.script else None
        return scripted if scripted is not None else self.respond(request)

    def start(self) -> Self:
        endpoint = self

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
                    parsed = None
                if not isinstance(parsed, dict):
                    parsed = {"_unparsed": body.decode("utf-8", "replace")}
                with endpoint._lock:
                    endpoint.requests.append(parsed)
                    endpoint.headers.append(dict(self.headers.items()))
                reply = endpoint._next(parsed)
                if reply.hang:
                    endpoint._stop.wait(30)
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
                prompt = reply.prompt_tokens
                if prompt is None:
                    prompt = sum(count_tokens(str(m.get("content") or "")) for m in _messages(parsed))
                completion = reply.completion_tokens
                if completion is None:
                    completion = count_tokens(reply.content or "")
                out = {
                    "id": "chatcmpl-scripted",
                    "object": "chat.completion",
                    "model": parsed.get("model", "scripted"),
                    "choices": [
                        {
                            "index": 0,
                            "message": message,
                            "finish_reason": "tool_calls" if reply.tool_calls else "stop",
                        }
                    ],
                    "usage": {
                        "prompt_tokens": prompt,
                        "completion_tokens": completion,
                        "total_tokens": prompt + completion,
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

        self._stop.clear()
        self._server = QuietServer(("127.0.0.1", 0), Handler)
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, name="scripted-llm", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._server = None
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _messages(request: dict[str, Any]) -> list[dict[str, Any]]:
    messages = request.get("messages")
    return [m for m in messages if isinstance(m, dict)] if isinstance(messages, list) else []


_EVIDENCE_FIELDS = tuple(f.name for f in fields(CandidateEvidence))


def judge_verdict(candidate: dict[str, Any], config: ReidConfig | None = None) -> dict[str, Any]:
    """The scripted verdict on the proposed track (`candidate`, the first one of the judge's case document).

    Derived, not copied: the decision is the reasoning layer's deterministic judge
    (`ltmem.memory.judge.DeterministicJudge`, its thresholds `ReidConfig.judge_match_score` and
    `judge_new_track_score`) over the evidence the prompt carries, and a MATCH is held when the calibrated
    appearance posterior, where appearance is informative here (`appearance_weight` > 0), says "more likely another
    object" (`e_feature` below even odds), the condition under which the reasoning layer's hard rule never matches
    either. So the prompt's "weigh `e_feature` by `appearance_weight`" is followed by the same rule as the
    deterministic path."""
    evidence = CandidateEvidence(**{k: candidate[k] for k in _EVIDENCE_FIELDS if k in candidate})
    case = JudgeCase("", 0, "", evidence.label, evidence.track_id, (evidence,))
    verdict = DeterministicJudge(config).decide(case)
    decision, track_id, reason = verdict.decision, verdict.track_id, verdict.reason
    if decision is Decision.MATCH and evidence.appearance_weight > 0 and evidence.e_feature < EVEN_ODDS:
        decision, track_id = Decision.HOLD, None
        reason = f"score {evidence.score:.2f}, but appearance says more likely another object"
    return {"decision": decision.value, "track_id": track_id, "reason": reason}


@dataclass
class ScriptedJudgeEndpoint(ScriptedEndpoint):
    """The `full+llm` method's stand-in model: every request is answered by `reply_for`, usage counted by the
    WordPiece tokenizer."""

    config: ReidConfig = field(default_factory=ReidConfig)

    def reply_for(self, messages: list[dict[str, Any]]) -> str:
        """The scripted reply content for one request's messages."""
        user = next((m.get("content") or "" for m in reversed(messages) if m.get("role") == "user"), "")
        try:
            case = json.loads(user)
        except ValueError:
            case = None
        if not isinstance(case, dict) or not case.get("candidates"):
            return json.dumps({"volatility": 0.3})
        try:
            verdict = judge_verdict(case["candidates"][0], self.config)
        except (KeyError, TypeError, ValueError, AttributeError):
            verdict = {"decision": "HOLD", "track_id": None, "reason": "the case's evidence is incomplete"}
        return json.dumps(verdict)

    def respond(self, request: dict[str, Any]) -> Reply:
        if not isinstance(request.get("messages"), list):
            return Reply(status=400, content="body is not a chat-completions request")
        return Reply(content=self.reply_for(_messages(request)), prompt_tokens=None, completion_tokens=None)
