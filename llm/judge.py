"""The constrained LLM judge for ambiguous re-identification, and an optional LLM volatility prior.

The judge implements `ltmem.memory.judge.Judge`. It sends the pre-computed evidence only (never frames), with
every session string inside one JSON document (quoted data, not instructions); the answer is constrained to
MATCH / NEW_TRACK / HOLD by a JSON Schema (`response_format` where the endpoint supports it) and always
validated here with jsonschema. Invalid, late or failing output is retried once, then the verdict is HOLD.
`decide` never raises.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import asdict
from typing import Any

import jsonschema

from .. import prompts
from ..memory.judge import JudgeCase, JudgeVerdict
from ..memory.labels import label_key, normalise
from ..models import Decision
from .client import LlmClient, LlmError

log = logging.getLogger(__name__)

VERDICT_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "decision": {"type": "string", "enum": [d.value for d in Decision]},
        "track_id": {"type": ["string", "null"], "maxLength": 200},
        "reason": {"type": "string", "maxLength": 500},
    },
    "required": ["decision", "track_id", "reason"],
    "additionalProperties": False,
}
"""The only shape a verdict may take (strict: every field present, nothing extra)."""

WIRE_VERDICT_SCHEMA: dict[str, Any] = {
    **VERDICT_SCHEMA,
    "properties": {
        "decision": {"type": "string", "enum": [d.value for d in Decision]},
        "track_id": {"type": ["string", "null"]},
        "reason": {"type": "string"},
    },
}
"""What the endpoint is asked to follow: VERDICT_SCHEMA without length limits, which strict structured-output
modes do not all accept (the limits are still checked here)."""

PRIOR_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {"volatility": {"type": "number", "minimum": 0, "maximum": 1}},
    "required": ["volatility"],
    "additionalProperties": False,
}

_VALIDATOR = jsonschema.Draft202012Validator(VERDICT_SCHEMA)
_PRIOR_VALIDATOR = jsonschema.Draft202012Validator(PRIOR_SCHEMA)


class _Invalid(Exception):
    pass


def case_document(case: JudgeCase) -> str:
    """The user message: the case's evidence as one JSON document, numbers rounded, strings as data."""

    def rounded(value: Any) -> Any:
        if isinstance(value, float):
            return round(value, 3) if math.isfinite(value) else None
        return value

    candidates = [{k: rounded(v) for k, v in asdict(c).items()} for c in case.candidates]
    doc = {
        "observation": {"id": case.observation_id, "label": case.label},
        "session": case.session,
        "proposed_track_id": case.proposed_track_id,
        "candidates": candidates,
        "competing_observations": case.competing_observations,
    }
    return json.dumps(doc, ensure_ascii=True, separators=(",", ":"))


def parse_verdict(text: str | None, case: JudgeCase) -> tuple[Decision, str | None, str]:
    """Validate a reply against VERDICT_SCHEMA and the case; raise _Invalid with the reason otherwise."""
    if not text:
        raise _Invalid("empty reply")
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise _Invalid("reply is not JSON") from exc
    errors = sorted(_VALIDATOR.iter_errors(data), key=lambda e: list(e.path))
    if errors:
        raise _Invalid(f"reply violates the verdict schema: {errors[0].message[:120]}")
    decision = Decision(data["decision"])
    track_id = data["track_id"]
    reason = str(data["reason"])
    if decision is Decision.MATCH:
        known = {c.track_id for c in case.candidates}
        if track_id not in known:
            raise _Invalid("MATCH names a track that is not among the candidates")
        return decision, track_id, reason
    return decision, None, reason


class LlmJudge:
    """Judge ambiguous cases with an OpenAI-compatible model; falls back to HOLD, never raises."""

    name = "llm"

    def __init__(self, client: LlmClient, *, attempts: int = 2) -> None:
        self.client = client
        self.attempts = attempts
        self.system_prompt = prompts.load("judge")

    @classmethod
    def from_env(cls, **config_overrides: Any) -> LlmJudge:
        return cls(LlmClient.from_env(**config_overrides))

    def decide(self, case: JudgeCase) -> JudgeVerdict:
        tokens_prompt = tokens_completion = 0
        problems: list[str] = []
        try:
            messages = [
                {"role": "system", "content": self.system_prompt},
                {"role": "user", "content": case_document(case)},
            ]
        except Exception as exc:  # never let a strange case crash ingest
            return JudgeVerdict(Decision.HOLD, None, f"llm judge: case not serialisable ({exc})")
        for attempt in range(1, self.attempts + 1):
            try:
                reply = self.client.chat(
                    messages, json_schema=WIRE_VERDICT_SCHEMA, schema_name="verdict", max_tokens=200
                )
            except LlmError as exc:
                problems.append(str(exc))
                log.info("llm judge attempt %d for %s failed: %s", attempt, case.observation_id, exc)
                continue
            except Exception as exc:  # a bug in a transport must not fail ingest either
                problems.append(f"unexpected {type(exc).__name__}")
                log.exception("llm judge attempt %d crashed", attempt)
                continue
            tokens_prompt += reply.tokens_prompt
            tokens_completion += reply.tokens_completion
            try:
                decision, track_id, reason = parse_verdict(reply.content, case)
            except _Invalid as exc:
                problems.append(str(exc))
                log.info("llm judge attempt %d for %s invalid: %s", attempt, case.observation_id, exc)
                continue
            return JudgeVerdict(
                decision,
                track_id,
                f"llm: {reason}"[:300],
                tokens_prompt=tokens_prompt,
                tokens_completion=tokens_completion,
                extra={"attempts": attempt},
            )
        return JudgeVerdict(
            Decision.HOLD,
            None,
            "llm judge gave no valid verdict (" + "; ".join(problems)[:300] + "): held",
            tokens_prompt=tokens_prompt,
            tokens_completion=tokens_completion,
            extra={"attempts": self.attempts, "fallback": True},
        )


class LlmPrior:
    """The volatility prior V0 per label from an LLM, asked once per label and cached (None on failure)."""

    def __init__(self, client: LlmClient) -> None:
        self.client = client
        self.system_prompt = prompts.load("prior")
        self._cache: dict[str, float | None] = {}
        self.tokens_prompt = 0
        self.tokens_completion = 0

    @classmethod
    def from_env(cls, **config_overrides: Any) -> LlmPrior:
        return cls(LlmClient.from_env(**config_overrides))

    def __call__(self, label: str) -> float | None:
        key = label_key(label)  # the one label key: "Boxes" and "box" share one question
        if key not in self._cache:
            self._cache[key] = self._ask(normalise(label))
        return self._cache[key]

    def _ask(self, label: str) -> float | None:
        messages = [
            {"role": "system", "content": self.system_prompt},
            {"role": "user", "content": json.dumps({"label": label}, ensure_ascii=True)},
        ]
        try:
            wire = {**PRIOR_SCHEMA, "properties": {"volatility": {"type": "number"}}}
            reply = self.client.chat(messages, json_schema=wire, schema_name="prior", max_tokens=30)
            self.tokens_prompt += reply.tokens_prompt
            self.tokens_completion += reply.tokens_completion
            data = json.loads(reply.content or "")
        except (LlmError, ValueError) as exc:
            log.info("llm prior for %r failed: %s", label, exc)
            return None
        except Exception:
            log.exception("llm prior for %r crashed", label)
            return None
        if next(_PRIOR_VALIDATOR.iter_errors(data), None) is not None:
            log.info("llm prior for %r invalid: %r", label, str(data)[:100])
            return None
        value = float(data["volatility"])
        return value if math.isfinite(value) else None
