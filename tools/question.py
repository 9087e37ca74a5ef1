"""A question answered: checked, its environment chosen, then routed by the deterministic router or by a routing
function handed in (the LLM agent of `tools.ask`); the answer itself is computed from memory by
`answers.Composer`. `ask_question` is the same as a query tool (MCP `ask`). Nothing here imports the agent, so the
tool registry can hold `ask_question` without a cycle."""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Annotated, Any

from pydantic import Field

from ..errors import AmbiguousError, InputError, NotFoundError
from ..models import ANSWER_MODELS, AskResult, AskTokens, UnsupportedValue
from .answers import NEEDS_OBJECT, Composer
from .memory import Memory
from .router import CONFIDENCE_MIN, OBJECT_MIN_SCORE, find_object, mask_sessions, route, unsupported
from .tokens import tool_output_tokens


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


Agent = Callable[[Memory, str, str], AskResult]
"""Routes a checked question in a chosen environment (the LLM agent loop); None: the deterministic router."""


def answer(memory: Memory, question: str, environment: str | None = None, agent: Agent | None = None) -> AskResult:
    """Answer one question. Raises LtMemError (unknown object, session, environment; LLM failure)."""
    question = checked(question)
    if environment is not None:
        memory.environment(environment)  # an unknown environment is an error before anything else
    # An attribute the memory does not hold is unanswerable whoever routes; another language only for the router.
    why = unsupported(question, language=agent is None)
    if why is not None:
        return cannot_answer(question, why)
    try:
        env = choose_environment(memory, question, environment)
    except AmbiguousError:
        # a question that no environment could answer is unsupported, whichever environment it meant
        envs = memory.store.environments()
        vague = [_not_understood(memory, question, e) for e in envs] if agent is None else [None]
        if all(v is not None for v in vague) and vague[0] is not None:
            return cannot_answer(question, vague[0])
        raise
    return _ask_router(memory, question, env) if agent is None else agent(memory, question, env)


def checked(question: str) -> str:
    """The question without surrounding space; an empty or overlong one is an InputError."""
    question = question.strip()
    if not question:
        raise InputError("the question is empty", field="question")
    if len(question) > 2000:
        raise InputError("the question is longer than 2000 characters", field="question")
    return question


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
    if routed.type == "inventory" and routed.unknown_object is not None:  # "how many pianos": none known
        raise memory.unknown(memory.snapshot(env), routed.unknown_object)
    if routed.type in NEEDS_OBJECT and routed.object is None:
        snap = memory.snapshot(env)
        if routed.unknown_object is not None:
            raise memory.unknown(snap, routed.unknown_object)
        labels = snap.labels
        raise NotFoundError(
            f"the question names no known object in environment '{env}'; known labels: " + ", ".join(labels[:25])
        )
    composer = Composer(memory, env)
    typed = composer.answer(routed.type, routed.object, routed.sessions, routed.narrow)
    tokens = AskTokens(tool_output=tool_output_tokens(composer.outputs))
    return AskResult.of(question, typed, composer.calls, tokens)


def ask_question(
    memory: Memory,
    question: Annotated[str, Field(min_length=1, max_length=2000, description="a question in English")],
    environment: Annotated[str | None, Field(description="environment; omit when there is one", max_length=200)] = None,
) -> AskResult:
    """Answer a question in words with the deterministic router, as `ltmem ask` does: the typed answer, its
    text, the tool calls behind it and their tokens; `type` "unsupported" for what the memory cannot answer."""
    return answer(memory, question, environment)
