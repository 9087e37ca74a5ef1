"""The judge for ambiguous re-identification cases: a constrained verdict MATCH / NEW_TRACK / HOLD.

The judge sees pre-computed evidence only and never changes the scores. `DeterministicJudge` is the
default; an LLM judge (ltmem.llm.judge) implements the same protocol.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from ..config import ReidConfig
from ..models import Decision


@dataclass(frozen=True)
class CandidateEvidence:
    track_id: str
    label: str
    e_spatial: float
    e_temporal: float
    e_feature: float
    """Calibrated P(same object | appearance similarity); 0.5 without appearance."""
    e_motion: float
    e_occlusion: float
    score: float
    distance_m: float
    last_seen_session: int | None
    volatility: float
    appearance_weight: float = 1.0
    """How informative appearance is in this environment (0: not at all, ignore e_feature; 1: fully)."""


@dataclass(frozen=True)
class JudgeCase:
    environment: str
    session: int
    observation_id: str
    label: str
    proposed_track_id: str
    """The track the globally consistent assignment proposes for this observation."""
    candidates: tuple[CandidateEvidence, ...]
    """The proposed track first, then its competitors, best score first."""
    competing_observations: int = 0
    """How many other observations of this session also compete for the proposed track."""


@dataclass(frozen=True)
class JudgeVerdict:
    decision: Decision
    track_id: str | None = None
    reason: str = ""
    tokens_prompt: int = 0
    tokens_completion: int = 0
    extra: dict[str, object] = field(default_factory=dict)


class Judge(Protocol):
    name: str

    def decide(self, case: JudgeCase) -> JudgeVerdict: ...


class DeterministicJudge:
    """A rule over the evidence: MATCH a well-supported proposal, NEW_TRACK a weak one, HOLD in between."""

    name = "deterministic"

    def __init__(self, config: ReidConfig | None = None) -> None:
        self.config = config or ReidConfig()

    def decide(self, case: JudgeCase) -> JudgeVerdict:
        best = case.candidates[0]
        if best.score >= self.config.judge_match_score:
            return JudgeVerdict(Decision.MATCH, best.track_id, f"score {best.score:.2f} supports the proposed track")
        if best.score < self.config.judge_new_track_score:
            return JudgeVerdict(Decision.NEW_TRACK, None, f"score {best.score:.2f} too weak for any track")
        return JudgeVerdict(Decision.HOLD, None, f"score {best.score:.2f} between thresholds")
