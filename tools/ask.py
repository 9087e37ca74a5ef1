"""`ltmem ask`: question -> tool calls -> typed answer, by the deterministic router (no network) or by an LLM
agent loop over the same tools (`tools.agent`). Either way the answer itself is computed from memory by
`answers.Composer`; the LLM only routes (picks tools, the query type, the object and sessions) and the text is
composed there (`tools.question`).
"""

from __future__ import annotations

from typing import Any

from ..errors import InputError
from ..models import AskResult
from .memory import Memory
from .question import answer, checked


def ask(
    memory: Memory,
    question: str,
    *,
    environment: str | None = None,
    llm: str = "none",
    client: Any = None,
) -> AskResult:
    """Answer one question. Raises LtMemError (unknown object, session, environment; LLM failure)."""
    question = checked(question)
    if llm not in ("none", "openai"):
        raise InputError(f"unknown --llm {llm!r}: none or openai", field="--llm")
    if llm == "none":
        return answer(memory, question, environment)

    def agent(memory: Memory, question: str, env: str) -> AskResult:
        from ..llm.client import LlmClient
        from .agent import ask_agent  # httpx and the tool registry only when an LLM is asked

        return ask_agent(memory, question, env, client or LlmClient.from_env())

    return answer(memory, question, environment, agent)


def __getattr__(name: str) -> Any:
    # the agent loop's tool lists, for callers that read them here (loaded with the registry on first use)
    if name in ("AGENT_TOOLS", "SUBMIT_TOOL"):
        from . import agent

        return getattr(agent, name)
    raise AttributeError(name)
