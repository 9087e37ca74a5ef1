"""A scripted OpenAI-compatible chat-completions endpoint on 127.0.0.1 for the `full+llm` evaluation method.

It stands in for a model so that the LLM judge's whole path (prompt, HTTP, JSON-Schema-constrained reply,
validation, token accounting) runs offline. Its "model" is a fixed script over the evidence the judge sends:
MATCH the proposed track when its combined score is at least `match_score` and its appearance score E3 at
least `min_feature`; NEW_TRACK when the score is below `new_track_score`; HOLD otherwise. Token usage is
counted with the shipped MiniLM WordPiece tokenizer (`ltmem.evals.tokens.TOKENIZER`) over the request's
messages and the reply. Any other request (a volatility prior) gets `{"volatility": 0.3}`.

This measures the plumbing and the token cost of judging only the ambiguous cases, not a real model's
judgement.
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from ltmem.evals.tokens import count_tokens


@dataclass
class ScriptedJudgeEndpoint:
    match_score: float = 0.58
    new_track_score: float = 0.52
    min_feature: float = 0.4
    requests: int = 0
    _server: ThreadingHTTPServer | None = None
    _thread: threading.Thread | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def base_url(self) -> str:
        assert self._server is not None, "start() the endpoint first"
        host, port = self._server.server_address[:2]
        return f"http://{host!s}:{port}/v1"

    def reply_for(self, messages: list[dict[str, Any]]) -> str:
        """The scripted reply content for one request's messages."""
        user = next((m.get("content") or "" for m in reversed(messages) if m.get("role") == "user"), "")
        try:
            case = json.loads(user)
        except ValueError:
            case = None
        if not isinstance(case, dict) or not case.get("candidates"):
            return json.dumps({"volatility": 0.3})
        best = case["candidates"][0]
        score, feature = float(best.get("score") or 0.0), float(best.get("e_feature") or 0.0)
        if score >= self.match_score and feature >= self.min_feature:
            verdict = {"decision": "MATCH", "track_id": best["track_id"], "reason": f"score {score:.2f}"}
        elif score < self.new_track_score:
            verdict = {"decision": "NEW_TRACK", "track_id": None, "reason": f"score {score:.2f} too weak"}
        else:
            verdict = {"decision": "HOLD", "track_id": None, "reason": f"score {score:.2f} inconclusive"}
        return json.dumps(verdict)

    def start(self) -> ScriptedJudgeEndpoint:
        endpoint = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:
                pass

            def do_POST(self) -> None:
                body = self.rfile.read(int(self.headers.get("Content-Length") or 0))
                try:
                    request = json.loads(body)
                    messages = list(request.get("messages") or [])
                except (ValueError, AttributeError):
                    self._send(400, {"error": {"message": "body is not a chat-completions request"}})
                    return
                content = endpoint.reply_for(messages)
                prompt = sum(count_tokens(str(m.get("content") or "")) for m in messages)
                with endpoint._lock:
                    endpoint.requests += 1
                completion = count_tokens(content)
                self._send(
                    200,
                    {
                        "id": "chatcmpl-scripted",
                        "object": "chat.completion",
                        "model": request.get("model", "scripted"),
                        "choices": [
                            {"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}
                        ],
                        "usage": {
                            "prompt_tokens": prompt,
                            "completion_tokens": completion,
                            "total_tokens": prompt + completion,
                        },
                    },
                )

            def _send(self, status: int, doc: dict[str, Any]) -> None:
                data = json.dumps(doc).encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        self._server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, name="scripted-llm", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._server = None
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    def __enter__(self) -> ScriptedJudgeEndpoint:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
