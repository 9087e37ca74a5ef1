"""The LLM agent loop of `ltmem ask --llm openai`: the model picks tools, the query type, the object and
sessions through the same registry MCP clients use, and finishes with `answer_query`; the answer itself is
computed from memory by `answers.Composer`."""

from __future__ import annotations

import json
import logging
from typing import Any

from .. import prompts
from ..errors import InputError, LtMemError
from ..llm.client import LlmClient, LlmError
from ..models import ANSWER_MODELS, AskResult, AskTokens, AskToolCall, UnsupportedValue
from . import registry
from .answers import Composer
from .memory import Memory
from .tokens import tool_output_tokens

log = logging.getLogger(__name__)

MAX_TOOL_RESULT_CHARS = 6000
"""Tool results fed back to the LLM are cut here (they are compact JSON and usually far smaller)."""

SUBMIT_TOOL: dict[str, Any] = registry.openai_tools((registry.get("answer_query"),), drop=("environment",))[0]
"""The finishing call of the agent loop: `answer_query` (the same tool MCP clients get)."""
_SUBMIT_SCHEMA = registry.get("answer_query")

DECLINE_TOOL: dict[str, Any] = {
    "type": "function",
    "function": {
        "name": "cannot_answer",
        "description": "Finish without an answer when the memory cannot answer the question: it asks for something "
        "the memory does not hold (colour, owner, what an object is for) or is not about the objects, places, "
        "sessions and events it records. Give the reason in one sentence.",
        "parameters": {
            "type": "object",
            "properties": {"reason": {"type": "string", "maxLength": 300}},
            "required": ["reason"],
            "additionalProperties": False,
        },
    },
}
"""The other way to finish: the `unsupported` answer (exit code 2), never another type forced onto the question."""

AGENT_TOOLS = tuple(registry.get(n) for n in ("find_objects", "get_live", "list_events", "list_sessions"))
"""The tools the agent loop offers besides answer_query: enough to resolve names and check facts, few enough
to keep the tool schemas cheap (the answer itself is computed from memory after answer_query)."""


def ask_agent(memory: Memory, question: str, env: str, client: LlmClient, max_turns: int = 6) -> AskResult:
    snap = memory.snapshot(env)
    system = prompts.load("agent") + (
        f"\n\nEnvironment: {json.dumps(env)}; sessions {snap.session_indices[:1]}..{snap.session_indices[-1:]}; "
        f"{len(snap.tracks)} objects."
    )
    messages: list[dict[str, Any]] = [{"role": "system", "content": system}, {"role": "user", "content": question}]
    tools = [*registry.openai_tools(AGENT_TOOLS, drop=("environment",)), SUBMIT_TOOL, DECLINE_TOOL]
    calls: list[AskToolCall] = []
    outputs: list[str] = []
    tokens = AskTokens()
    retried = False
    for _ in range(max_turns):
        reply = _chat_with_retry(client, messages, tools)
        tokens.prompt += reply.tokens_prompt
        tokens.completion += reply.tokens_completion
        if not reply.tool_calls:
            if retried:
                raise LlmError("the LLM answered without calling answer_query")
            retried = True
            messages.append({"role": "assistant", "content": reply.content or ""})
            messages.append({"role": "user", "content": "Call answer_query with the type, object and sessions."})
            continue
        messages.append({**reply.raw_message, "role": "assistant"})
        for call in reply.tool_calls:
            try:
                args = json.loads(call.arguments or "{}")
                if not isinstance(args, dict):
                    raise ValueError("arguments are not an object")
            except ValueError as exc:
                messages.append(_tool_msg(call.id, f"error: arguments are not a JSON object ({exc})"))
                continue
            if call.name == "cannot_answer":
                reason = str(args.get("reason") or "").strip()[:300] or "the question is not one the memory can answer"
                why = UnsupportedValue(kind="not_understood", detail=reason)
                typed = ANSWER_MODELS["unsupported"](
                    type="unsupported", answer=why, text=f"cannot answer from memory: {reason}"
                )
                tokens.tool_output = tool_output_tokens(outputs)
                return AskResult.of(question, typed, calls, tokens)
            if call.name == "answer_query":
                result = _submit(memory, env, question, args, calls, tokens, outputs)
                if result is not None:
                    return result
                messages.append(_tool_msg(call.id, "error: invalid answer_query arguments"))
                continue
            calls.append(AskToolCall(name=call.name, args=args))
            try:
                spec = registry.get(call.name)
                args.setdefault("environment", env)
                content = registry.compact_json(spec.run(memory, spec.validate(args)))
            except LtMemError as exc:
                content = f"error: {exc}"
            outputs.append(content[:MAX_TOOL_RESULT_CHARS])
            messages.append(_tool_msg(call.id, outputs[-1]))
    raise LlmError(f"the LLM did not finish within {max_turns} turns")


def _chat_with_retry(client: LlmClient, messages: list[dict[str, Any]], tools: list[dict[str, Any]]) -> Any:
    """One chat turn; a failing, late or malformed reply is retried once, then it is a clear failure."""
    try:
        return client.chat(messages, tools=tools, max_tokens=400)
    except LlmError as first:
        log.info("LLM turn failed, retrying once: %s", first)
    try:
        return client.chat(messages, tools=tools, max_tokens=400)
    except LlmError as exc:
        raise LlmError(f"the LLM endpoint failed: {exc}") from exc


def _submit(
    memory: Memory,
    env: str,
    question: str,
    args: dict[str, Any],
    calls: list[AskToolCall],
    tokens: AskTokens,
    outputs: list[str],
) -> AskResult | None:
    try:
        args = _SUBMIT_SCHEMA.validate(args)
    except InputError:
        return None
    composer = Composer(memory, env)
    try:
        typed = composer.answer(args["type"], args.get("object"), args.get("sessions") or [], args.get("narrow"))
    except LtMemError as exc:
        log.info("answer_query failed: %s", exc)
        return AskResult(
            question=question,
            type=args["type"],
            answer=None,
            text=f"error: {exc}",
            tool_calls=[*calls, *composer.calls],
            tokens=tokens,
        )
    tokens.tool_output = tool_output_tokens([*outputs, *composer.outputs])
    return AskResult.of(question, typed, [*calls, *composer.calls], tokens)


def _tool_msg(call_id: str, content: str) -> dict[str, Any]:
    return {"role": "tool", "tool_call_id": call_id, "content": content}
