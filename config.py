"""Every tunable of the reasoning layer in one typed place, with the paper's defaults.

Values marked "paper" come from lt-mem.tex (Implementation Details, Sec. III-C);
the rest are this implementation's choices and are documented in the README.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class EvidenceWeights:
    """Weights of the five re-identification evidence scores (paper: 0.05/0.20/0.45/0.15/0.15)."""

    spatial: float = 0.05
    """E1 spatial proximity: a weak prior that must not penalise displacement."""
    temporal: float = 0.20
    """E2 temporal continuity across consecutive sessions."""
    feature: float = 0.45
    """E3 appearance similarity: the primary signal."""
    motion: float = 0.15
    """E4 motion consistency conditioned on the track's volatility."""
    occlusion: float = 0.15
    """E5 occlusion handling: absence explained by missing coverage does not count against a track."""

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        return (self.spatial, self.temporal, self.feature, self.motion, self.occlusion)


@dataclass(frozen=True)
class ReidConfig:
    """Cross-session re-identification."""

    weights: EvidenceWeights = field(default_factory=EvidenceWeights)
    use_retrieval: bool = True
    """Pre-filter candidates by top-k appearance retrieval; False compares with every track of the label."""
    top_k: int = 5
    reindex_below_cosine: float = 0.97
    """A track's vector in the index is refreshed once its running appearance drifts below this cosine."""
    """Candidates retrieved per observation from the vector index (paper: k=5)."""
    retrieval_min_similarity: float = 0.5
    """Below this best cosine similarity retrieval is 'not confident': fall back to all tracks of the label."""
    spatial_scale_m: float = 1.5
    """E1 = exp(-d / scale)."""
    temporal_decay_sessions: float = 3.0
    """E2 = exp(-(gap - 1) / decay), gap = sessions since the track was last seen."""
    feature_floor: float = 0.5
    """Cosine similarity mapped to E3 = clip((cos - floor) / (1 - floor), 0, 1)."""
    motion_sigma_static_m: float = 0.5
    """E4 Gaussian width for a fully static track (V = 0)."""
    motion_sigma_volatile_m: float = 6.0
    """E4 Gaussian width for a fully volatile track (V = 1)."""
    accept_score: float = 0.72
    """Hard rule: an assigned pair at or above this score, with a clear margin, is a MATCH."""
    reject_score: float = 0.45
    """Hard rule: pairs below this score are never matched (the observation is a NEW_TRACK)."""
    clear_margin: float = 0.08
    """Margin over every competitor (same observation or same track) that makes a pair unambiguous."""
    judge_match_score: float = 0.58
    """Deterministic judge: MATCH an ambiguous pair at or above this score."""
    judge_new_track_score: float = 0.52
    """Deterministic judge: NEW_TRACK below this score; between the two, HOLD."""
    appearance_rate: float = 0.3
    """A track's appearance moves this far toward each matched observation's embedding."""


@dataclass(frozen=True)
class AlignmentConfig:
    """Structural integrity check."""

    tau_align_m: float = 0.3
    """Anchor displacement (the consensus frame shift) above which the whole session is held (paper: 0.3 m)."""
    anchor_max_volatility: float = 0.5
    """Tracks at or below this volatility, seen in the previous applied session, serve as anchors."""
    consensus_radius_m: float = 0.3
    """Anchor offsets within this distance of each other agree on one frame shift."""
    max_anchors: int = 200
    """At most this many anchors (evenly spread over the track ids) enter the consensus."""
    anchor_min_feature: float = 0.8
    """An anchor's match must rest on appearance (E3) at least this strong, not on position."""
    min_anchors: int = 3
    """With fewer matched anchors the check cannot judge and the session passes."""


@dataclass(frozen=True)
class ChangeConfig:
    """Change detection and the update policy."""

    tolerance_static_m: float = 1.0
    """Motion tolerance of a fully static track (V = 0): larger, since noise explains more."""
    tolerance_volatile_m: float = 0.5
    """Motion tolerance of a fully volatile track (V = 1)."""
    multi_hypothesis_below: float = 0.3
    multi_hypothesis_max_ratio: float = 1.4
    """...and only while its displacement is at most this multiple of its tolerance: a sighting far beyond
    what noise explains is a move (or another object), not a noisy sighting to wait on."""
    """A displaced track with V below this becomes MULTI_HYPOTHESIS instead of being overwritten."""
    promotion_margin: float = 0.2
    """Delta: a hypothesis is promoted when its confidence beats every other by this margin..."""
    promotion_sessions: int = 2
    """...in this many consecutive sessions (counting the one that created it)."""
    hypothesis_decay: float = 0.5
    """Weight factor for hypotheses not supported by a session's observation."""
    hypothesis_min_confidence: float = 0.1
    """Hypotheses whose confidence falls below this are dropped."""
    max_hypotheses: int = 3


@dataclass(frozen=True)
class VolatilityConfig:
    """Volatility V_t, the Bayesian update of Eq. (1)."""

    v_min: float = 0.02
    v_max: float = 0.98
    """V is kept inside [v_min, v_max] so that evidence can always move it back."""
    default_prior: float = 0.3
    """V0 for a label the built-in table does not know."""
    static_below: float = 0.25
    """Stability class: static below this volatility..."""
    volatile_above: float = 0.6
    """...volatile above this, semi-static in between."""


@dataclass(frozen=True)
class Config:
    """The whole reasoning-layer configuration."""

    reid: ReidConfig = field(default_factory=ReidConfig)
    alignment: AlignmentConfig = field(default_factory=AlignmentConfig)
    change: ChangeConfig = field(default_factory=ChangeConfig)
    volatility: VolatilityConfig = field(default_factory=VolatilityConfig)
    use_volatility: bool = True
    """Ablation switch: False uses a fixed motion threshold and no multi-hypothesis."""
    fixed_motion_threshold_m: float = 0.5
    """The motion threshold used when use_volatility is False."""
    use_reid: bool = True
    """Ablation switch: False makes every observation a new track."""


DEFAULT_CONFIG = Config()

