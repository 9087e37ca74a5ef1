"""`ltmem ask`: question -> tool calls -> typed answer, by the deterministic router (no network) or by an LLM
agent loop over the same tools. Either way the answer itself is computed from memory by `answers.Composer`;
the LLM only routes (picks tools, the query type, the object and sessions) and the text is composed here.
"""

from __future__ import annotations

import json
import logging
import re
from typing import Any

from ltmem import prompts
from ltmem.errors import AmbiguousError, InputError, LtMemError, NotFoundError
from ltmem.models import ANSWER_MODELS, AskResult, AskTokens, AskToolCall, UnsupportedValue
from ltmem.tools import registry
from ltmem.tools.answers import NEEDS_OBJECT, Composer
from ltmem.tools.llm import LlmClient, LlmError
from ltmem.tools.memory import Memory
from ltmem.tools.router import CONFIDENCE_MIN, OBJECT_MIN_SCORE, find_object, mask_sessions, route, unsupported

log = logging.getLogger(__name__)

MAX_TOOL_RESULT_CHARS = 6000
"""Tool results fed back to the LLM are cut here (they are compact JSON and usually far smaller)."""

SUBMIT_TOOL: dict[str, Any] = registry.openai_tools((registry.get("answer_query"),), drop=("environment",))[0]
"""The finishing call of the agent loop: `answer_query` (the same tool MCP clients get)."""
_SUBMIT_SCHEMA = registry.get("answer_query")

AGENT_TOOLS = tuple(registry.get(n) for n in ("find_objects", "get_live", "list_events", "list_sessions"))
"""The tools the agent loop offers besides answer_query: enough to resolve names and check facts, few enough
to keep the tool schemas cheap (the answer itself is computed from memory after answer_query)."""


def tool_output_tokens(outputs: list[str]) -> int:
    """WordPiece tokens of the tool results an answer read (the counter of the evaluation's LLM figures)."""
    from ltmem.evals.tokens import count_tokens

    return sum(count_tokens(text) for text in outputs)


def cannot_answer(question: str, why: UnsupportedValue) -> AskResult:
    """The `unsupported` answer: what the memory cannot answer, and why (no other type is forced onto it)."""
    typed = ANSWER_MODELS["unsupported"](
        type="unsupported", answer=why, text=f"cannot answer from memory: {why.detail}"
    )
    return AskResult.of(question, typed, [], AskTokens())


def choose_environment(memory: Memory, question: str, environment: str | None) -> str:
    """The environment a question is about: the named one, the only one, or the one whose name or labels the
    question mentions."""
    if environment is not None:
        return memory.environment(environment)
    envs = memory.store.environments()
    if len(envs) == 1:
        return envs[0]
    if not envs:
        raise NotFoundError("the memory holds no environments yet")
    words = set(re.findall(r"[a-z0-9]+", question.lower()))
    named = [
        e
        for e in envs
        if any(w in words or (len(w) > 3 and w in question.lower()) for w in re.findall(r"[a-z0-9]+", e.lower()))
    ]
    if len(named) == 1:
        return named[0]
    scores = {}
    for e in envs:
        _, _, score = find_object(mask_sessions(question), memory.snapshot(e).labels, memory.embedder())
        scores[e] = score
    best = max(scores.values())
    leaders = [e for e, v in scores.items() if v == best]
    if best >= OBJECT_MIN_SCORE and len(leaders) == 1:
        return leaders[0]
    if any(w in words for w in ("park", "parking", "parked", "cars", "car")):
        parking = [e for e in envs if "park" in e.lower()]
        if len(parking) == 1:
            return parking[0]
    raise AmbiguousError(f"which environment? the memory holds {', '.join(envs)}: pass --environment")


def ask(
    memory: Memory,
    question: str,
    *,
    environment: str | None = None,
    llm: str = "none",
    client: LlmClient | None = None,
) -> AskResult:
    """Answer one question. Raises LtMemError (unknown object, session, environment; LLM failure)."""
    question = question.strip()
    if not question:
        raise InputError("the question is empty", field="question")
    if len(question) > 2000:
        raise InputError("the question is longer than 2000 characters", field="question")
    if llm not in ("none", "openai"):
        raise InputError(f"unknown --llm {llm!r}: none or openai", field="--llm")
    if environment is not None:
        memory.environment(environment)  # an unknown environment is an error before anything else
    why = unsupported(question) if llm == "none" else None
    if why is not None:
        return cannot_answer(question, why)
    try:
        env = choose_environment(memory, question, environment)
    except AmbiguousError:
        # a question that no environment could answer is unsupported, whichever environment it meant
        envs = memory.store.environments()
        vague = [_not_understood(memory, question, e) for e in envs] if llm == "none" else [None]
        if all(v is not None for v in vague) and vague[0] is not None:
            return cannot_answer(question, vague[0])
        raise
    if llm == "none":
        return _ask_router(memory, question, env)
    return _ask_agent(memory, question, env, client or LlmClient.from_env())


def _routed(memory: Memory, question: str, env: str) -> Any:
    snap = memory.snapshot(env)
    shared = {tracks[0].label for tracks in snap.by_key.values() if len(tracks) > 1}
    return route(question, snap.labels, snap.last_session, memory.embedder(), set(snap.by_id), shared)


def _not_understood(memory: Memory, question: str, env: str) -> UnsupportedValue | None:
    score = _routed(memory, question, env).score
    if score >= CONFIDENCE_MIN:
        return None
    detail = f"the question fits none of the query types (routing score {score:.2f} < {CONFIDENCE_MIN:.2f})"
    return UnsupportedValue(kind="not_understood", detail=detail)


def _ask_router(memory: Memory, question: str, env: str) -> AskResult:
    routed = _routed(memory, question, env)
    if routed.score < CONFIDENCE_MIN:
        why = _not_understood(memory, question, env)
        assert why is not None
        return cannot_answer(question, why)
    if routed.type in NEEDS_OBJECT and routed.object is None:
        labels = memory.snapshot(env).labels
        raise NotFoundError(
            f"the question names no known object in environment '{env}'; known labels: " + ", ".join(labels[:25])
        )
    composer = Composer(memory, env)
    typed = composer.answer(routed.type, routed.object, routed.sessions, routed.narrow)
    tokens = AskTokens(tool_output=tool_output_tokens(composer.outputs))
    return AskResult.of(question, typed, composer.calls, tokens)


def _ask_agent(memory: Memory, question: str, env: str, client: LlmClient, max_turns: int = 6) -> AskResult:
    snap = memory.snapshot(env)
    system = prompts.load("agent") + (
        f"\n\nEnvironment: {json.dumps(env)}; sessions {snap.session_indices[:1]}..{snap.session_indices[-1:]}; "
        f"{len(snap.tracks)} objects."
    )
    messages: list[dict[str, Any]] = [{"role": "system", "content": system}, {"role": "user", "content": question}]
    tools = [*registry.openai_tools(AGENT_TOOLS, drop=("environment",)), SUBMIT_TOOL]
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
