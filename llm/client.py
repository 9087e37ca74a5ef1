"""A small client for OpenAI-compatible chat-completions endpoints (llama.cpp server, vLLM, Ollama, hosted APIs).

Configuration comes from the environment: `LTMEM_LLM_BASE_URL`, `LTMEM_LLM_MODEL`, `LTMEM_LLM_API_KEY`
(falling back to `OPENAI_BASE_URL` / `OPENAI_API_KEY`). Every failure (network, HTTP status, timeout,
oversized or non-JSON body) is raised as `LlmError`, so callers decide between retrying and giving up.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ..errors import LtMemError

if TYPE_CHECKING:  # httpx costs ~70 ms to import; only the LLM path needs it
    import httpx

log = logging.getLogger(__name__)

DEFAULT_BASE_URL = "http://127.0.0.1:8080/v1"
DEFAULT_MODEL = "default"


class LlmError(LtMemError):
    """The endpoint failed, timed out or answered with something that is not a chat completion."""


@dataclass(frozen=True)
class LlmConfig:
    base_url: str = DEFAULT_BASE_URL
    """Endpoint root, e.g. `http://127.0.0.1:8080/v1`; `/chat/completions` is appended."""
    model: str = DEFAULT_MODEL
    api_key: str | None = None
    timeout_s: float = 30.0
    """Whole-request deadline (connect, write, read)."""
    max_response_bytes: int = 1_000_000
    """Bodies larger than this are refused without being parsed."""
    temperature: float = 0.0
    max_tokens: int = 512

    @classmethod
    def from_env(cls, env: Mapping[str, str] | None = None, **overrides: Any) -> LlmConfig:
        env = os.environ if env is None else env
        base_url = env.get("LTMEM_LLM_BASE_URL") or env.get("OPENAI_BASE_URL") or DEFAULT_BASE_URL
        model = env.get("LTMEM_LLM_MODEL") or env.get("OPENAI_MODEL") or DEFAULT_MODEL
        api_key = env.get("LTMEM_LLM_API_KEY") or env.get("OPENAI_API_KEY") or None
        values: dict[str, Any] = {"base_url": base_url.rstrip("/"), "model": model, "api_key": api_key}
        if env.get("LTMEM_LLM_TIMEOUT"):
            values["timeout_s"] = float(env["LTMEM_LLM_TIMEOUT"])
        values.update(overrides)
        return cls(**values)


@dataclass(frozen=True)
class ToolCall:
    id: str
    name: str
    arguments: str
    """The raw JSON text the model produced; parse (and validate) it yourself."""


@dataclass(frozen=True)
class ChatResponse:
    content: str | None
    tool_calls: tuple[ToolCall, ...] = ()
    finish_reason: str | None = None
    tokens_prompt: int = 0
    tokens_completion: int = 0
    raw_message: dict[str, Any] = field(default_factory=dict)
    """The assistant message as received, to append to the conversation."""


class LlmClient:
    """Chat completions with optional tool calling and JSON-Schema-constrained output."""

    def __init__(self, config: LlmConfig | None = None, *, transport: httpx.BaseTransport | None = None) -> None:
        self.config = config or LlmConfig.from_env()
        self._transport = transport
        self._client: httpx.Client | None = None
        self.schema_supported: bool | None = None
        """None until known; False once the endpoint rejected `response_format` json_schema."""

    @classmethod
    def from_env(cls, **overrides: Any) -> LlmClient:
        return cls(LlmConfig.from_env(**overrides))

    def _http(self) -> httpx.Client:
        import httpx

        if self._client is None:
            headers = {"Content-Type": "application/json"}
            if self.config.api_key:
                headers["Authorization"] = f"Bearer {self.config.api_key}"
            self._client = httpx.Client(
                base_url=self.config.base_url,
                headers=headers,
                timeout=httpx.Timeout(self.config.timeout_s),
                transport=self._transport,
            )
        return self._client

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self) -> LlmClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def chat(
        self,
        messages: Sequence[Mapping[str, Any]],
        *,
        tools: Sequence[Mapping[str, Any]] | None = None,
        json_schema: Mapping[str, Any] | None = None,
        schema_name: str = "output",
        max_tokens: int | None = None,
    ) -> ChatResponse:
        """One chat completion. `json_schema` asks for `response_format: json_schema` (strict) when the
        endpoint supports it; an endpoint that rejects it is asked again without, and remembered."""
        body: dict[str, Any] = {
            "model": self.config.model,
            "messages": list(messages),
            "temperature": self.config.temperature,
            "max_tokens": max_tokens or self.config.max_tokens,
        }
        if tools:
            body["tools"] = list(tools)
            body["tool_choice"] = "auto"
        if json_schema is not None and self.schema_supported is not False:
            body["response_format"] = {
                "type": "json_schema",
                "json_schema": {"name": schema_name, "schema": dict(json_schema), "strict": True},
            }
        try:
            return self._post(body)
        except _SchemaRejected:
            self.schema_supported = False
            body.pop("response_format", None)
            return self._post(body)

    def _post(self, body: dict[str, Any]) -> ChatResponse:
        import httpx

        cap = self.config.max_response_bytes
        deadline = time.monotonic() + self.config.timeout_s
        try:
            with self._http().stream("POST", "/chat/completions", json=body) as resp:
                chunks: list[bytes] = []
                size = 0
                for chunk in resp.iter_bytes():
                    size += len(chunk)
                    if size > cap:
                        raise LlmError(f"response larger than {cap} bytes; refused")
                    if time.monotonic() > deadline:
                        raise LlmError(f"timed out after {self.config.timeout_s:g} s")
                    chunks.append(chunk)
                status = resp.status_code
        except httpx.TimeoutException as exc:
            raise LlmError(f"timed out after {self.config.timeout_s:g} s") from exc
        except httpx.HTTPError as exc:
            raise LlmError(f"request to {self.config.base_url} failed: {exc}") from exc
        raw = b"".join(chunks)
        if status >= 400:
            text = raw[:300].decode("utf-8", "replace")
            if status in (400, 422) and "response_format" in body and "response_format" in text:
                raise _SchemaRejected()
            raise LlmError(f"HTTP {status} from endpoint: {text}")
        try:
            data = json.loads(raw)
            choice = data["choices"][0]
            message = choice["message"]
        except (ValueError, KeyError, IndexError, TypeError) as exc:
            raise LlmError("endpoint answered with something that is not a chat completion") from exc
        if not isinstance(message, dict):
            raise LlmError("endpoint answered with a malformed message")
        if "response_format" in body:
            self.schema_supported = True
        usage = data.get("usage") or {}
        calls = []
        for call in message.get("tool_calls") or []:
            try:
                fn = call["function"]
                calls.append(ToolCall(str(call.get("id", "")), str(fn["name"]), str(fn.get("arguments") or "{}")))
            except (KeyError, TypeError) as exc:
                raise LlmError("endpoint answered with a malformed tool call") from exc
        content = message.get("content")
        return ChatResponse(
            content=content if isinstance(content, str) else None,
            tool_calls=tuple(calls),
            finish_reason=choice.get("finish_reason"),
            tokens_prompt=_int(usage.get("prompt_tokens")),
            tokens_completion=_int(usage.get("completion_tokens")),
            raw_message=message,
        )


class _SchemaRejected(Exception):
    pass


def _int(value: Any) -> int:
    return value if isinstance(value, int) and value >= 0 else 0
