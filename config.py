"""Every tunable of the reasoning layer in one typed place, with the paper's defaults.

Values marked "paper" come from lt-mem.tex (Implementation Details, Sec. III-C);
the rest are this implementation's choices and are documented in docs/reasoning.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, field, fields, is_dataclass
from typing import Any


@dataclass(frozen=True)
class EvidenceWeights:
    """Weights of the five re-identification evidence scores (paper: 0.05/0.20/0.45/0.15/0.15)."""

    spatial: float = 0.05
    """E1 spatial proximity: a weak prior that must not penalise displacement."""
    temporal: float = 0.20
    """E2 temporal continuity across consecutive sessions."""
    feature: float = 0.45
    """E3 appearance: weight relative to the rest, w3 / (1 - w3), on its calibrated log-odds (see
    ltmem.memory.evidence; the calibration's informativeness scales it further)."""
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
    """Pre-filter candidates by top-k appearance retrieval; False compares with every compatible track."""
    top_k: int = 5
    """Candidates retrieved per observation, the top k of its label-compatible tracks (paper: k=5): from the
    vector index where its top k of every track holds k of them, else by an exact search over the pool; a label
    pool of k tracks or fewer is a candidate whole."""
    reindex_below_cosine: float = 0.97
    """A track's vector in the index is refreshed once its running appearance drifts below this cosine of the
    indexed one (an index-maintenance tolerance, not evidence)."""
    use_appearance: bool = True
    """Ablation switch: False ignores embeddings (re-identification on label and geometry alone)."""
    appearance_trusted_above: float = 0.5
    """Calibrated informativeness (ltmem.memory.calibration) from which appearance is trusted to pre-filter
    candidates (top k plus the tracks nearby; below it every compatible track is a candidate) and to veto."""
    appearance_veto_posterior: float = 0.1
    """With trusted appearance, a pair whose calibrated P(same | cosine) is below this is inadmissible..."""
    appearance_veto_min_compatible: int = 10
    """...once the calibration holds at least this many label-compatible negatives (look-alikes seen apart)."""
    exhaustive_up_to: int = 50
    """Without trusted appearance every compatible track is a candidate while there are at most this many; in a
    larger pool the top k by appearance and the tracks nearby are (the assignment would grow quadratically)."""
    near_candidate_radius_m: float = 1.0
    """Compatible tracks whose place lies within this distance are candidates whatever retrieval returned."""
    spatial_scale_m: float = 1.5
    """E1 = exp(-d / scale)."""
    temporal_decay_sessions: float = 3.0
    """E2 = exp(-(gap - 1) / decay), gap = sessions since the track was last seen."""
    motion_sigma_static_m: float = 0.5
    """E4 Gaussian width for a fully static track (V = 0)."""
    motion_sigma_volatile_m: float = 6.0
    """E4 Gaussian width for a fully volatile track (V = 1)."""
    occlusion_absent_score: float = 0.6
    """E5 of a track seen gone: a return stays possible, with less support than plain continuity."""
    lone_pair_prior: float = 0.9
    """Prior probability that the only compatible observation of a session is the only compatible track (also once
    the clear matches have set the others of their labels aside)."""
    label_threshold: float = 0.70
    """Text-model cosine at or above which two labels with different keys are compatible (ltmem.memory.labels).
    Measured on real pairs (tests/memory/test_labels.py): synonyms such as couch/sofa 0.86, trash bin/trash can
    0.72, mug/cup 0.71, fridge/refrigerator 0.96; non-synonyms chair/stool 0.60, office chair/armchair 0.67,
    sofa/chair 0.61."""
    accept_score: float = 0.72
    """Hard rule: an assigned pair at or above this score, with a clear margin, is a MATCH (unless calibrated
    appearance says the pair is more likely different than the same)."""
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
    """Structural integrity check (ltmem.memory.integrity): a robust rigid fit of the session's frame error."""

    tau_align_m: float = 0.3
    """Estimated frame shift (at the anchors' centroid) above which the whole session is held (paper: 0.3 m)."""
    tau_rotation_m: float = 0.1
    """An estimated yaw holds the session when it moves the farthest anchor by more than this."""
    z: float = 3.5
    """...and only when shift or yaw exceeds this many standard errors of the fit (noise measured in the session)."""
    tau_reach_se: float = 2.0
    """A significant shift (yaw) is compared with tau_align (tau_rotation) after adding this many standard errors:
    the session is held when its frame error may plausibly reach the threshold, so a true error of exactly tau is
    caught rather than missed half the time."""
    z_inlier: float = 3.0
    """After the robust fit, anchors farther than this many robust deviations are left out of the final fit
    (they moved, or their place is poorly known)."""
    noise_floor_m: float = 0.01
    """Per-anchor noise assumed at least this large, so that noise-free data cannot make a tiny error significant."""
    anchor_max_volatility: float = 1.0
    """Tracks at or below this volatility, with a committed place and not seen gone, serve as anchors."""
    inlier_radius_m: float = 0.3
    """A correspondence is explained by a frame hypothesis when it lands within this distance."""
    search_radius_m: float | None = None
    """Observation and anchor of compatible labels farther apart than this are not paired (bounds the frame
    error the check can find). None: every compatible pair, so that a session registered the wrong way round
    (a 180 degree flip moves objects across the room) is still estimated, held and correctable."""
    max_partners: int = 8
    """Each observation is paired with at most this many label-compatible anchors, its nearest (the check's
    work stays linear in the session's size)."""
    max_yaw_deg: float = 180.0
    """Frame hypotheses with a larger yaw are not considered (180: any)."""
    min_inlier_share: float = 0.6
    """...and at least this share of the observations that have an anchor correspondence (so the check holds
    when up to a third of the anchors really moved, and is not fooled by a few objects moved alike)."""
    min_inlier_share_distinct: float = 0.5
    """...or, when at least `min_anchors` of its inliers are distinct objects (no other compatible partner on either
    side), this share of the observations that it or the identity explains: a majority, the breakdown point of a
    robust fit (distinct objects do not coincide with a frame error by chance, as a lattice of look-alikes does,
    and objects neither frame explains moved under both readings)."""
    model_margin: int = 2
    """A frame error must explain this many more correspondences than the identity to be preferred to it (and
    more again by as many remembered look-alikes as it maps onto each other)."""
    ransac_hypotheses: int = 300
    """Pairs of correspondences tried (besides every single one and the identity)."""
    max_anchors: int = 200
    """At most this many anchors (evenly spread over the track ids) enter the fit."""
    min_anchors: int = 3
    """With fewer inliers the check cannot judge: the session is `unverifiable` and passes."""
    realign: bool = False
    """Beyond the paper: apply the estimated correction to a held session's observations and process it
    (`ltmem ingest --realign`) instead of holding it; the correction is recorded with the session."""


@dataclass(frozen=True)
class ChangeConfig:
    """Change detection and the update policy."""

    tolerance_static_m: float = 1.0
    """Motion tolerance of a fully static track (V = 0): larger, since noise explains more."""
    tolerance_volatile_m: float = 0.5
    """Motion tolerance of a fully volatile track (V = 1). Both ends are the prior: with history, a track's
    tolerance follows its own position noise (ltmem.memory.policy.motion_tolerance_m)."""
    noise_sigmas_static: float = 4.0
    """A static track (V = 0) moves beyond this many standard deviations of its own position noise..."""
    noise_sigmas_volatile: float = 3.0
    """...a volatile one (V = 1) beyond this many."""
    noise_prior_sessions: float = 1.0
    """Weight, in sessions, of the prior band against the track's measured noise."""
    tolerance_floor_m: float = 0.1
    """No tolerance is smaller than this, however precise the track has been."""
    multi_hypothesis_below: float = 0.3
    """A displaced track with V below this becomes MULTI_HYPOTHESIS instead of being overwritten..."""
    multi_hypothesis_max_ratio: float = 1.4
    """...and only while its displacement is at most this multiple of its tolerance: a sighting far beyond
    what noise explains is a move (or another object), not a noisy sighting to wait on."""
    promotion_margin: float = 0.2
    """Delta: a hypothesis is promoted when its confidence beats every other by this margin..."""
    promotion_sessions: int = 2
    """...in this many consecutive sessions (counting the one that created it)."""
    hypothesis_decay: float = 0.5
    """Weight factor for hypotheses not supported by a session's observation."""
    hypothesis_min_confidence: float = 0.1
    """Hypotheses whose confidence falls below this are dropped."""
    max_hypotheses: int = 3
    """At most this many competing locations per MULTI_HYPOTHESIS track."""
    max_residuals: int = 16
    """Residuals a track keeps for its noise estimate: recent enough to follow a change of sensor."""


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
    # The likelihoods P(E | v) of Eq. (1) at v = 1 (volatile) and v = 0 (static), read as per-session rates: a
    # volatile object moves in about a third of sessions, a static one rarely. APPEAR carries no evidence.
    p_move_volatile: float = 0.35
    """P(MOVE | volatile)."""
    p_move_static: float = 0.03
    """P(MOVE | static)."""
    p_none_volatile: float = 0.55
    """P(NONE | volatile): seen where it was."""
    p_none_static: float = 0.95
    """P(NONE | static)."""
    p_disappear_volatile: float = 0.10
    """P(DISAPPEAR | volatile)."""
    p_disappear_static: float = 0.01
    """P(DISAPPEAR | static)."""
    p_reappear_volatile: float = 0.10
    """P(REAPPEAR | volatile)."""
    p_reappear_static: float = 0.01
    """P(REAPPEAR | static)."""


@dataclass(frozen=True)
class Config:
    """The whole reasoning-layer configuration."""

    reid: ReidConfig = field(default_factory=ReidConfig)
    alignment: AlignmentConfig = field(default_factory=AlignmentConfig)
    change: ChangeConfig = field(default_factory=ChangeConfig)
    volatility: VolatilityConfig = field(default_factory=VolatilityConfig)
    use_volatility: bool = True
    """Ablation switch: False uses a fixed motion threshold (and a fixed volatility in the re-identification
    motion evidence) instead of the volatility-conditioned tolerance."""
    fixed_motion_threshold_m: float = 0.5
    """The motion threshold used when use_volatility is False."""
    fixed_volatility: float = 0.5
    """The volatility every track has in the re-identification motion evidence (E4) when use_volatility is False."""
    use_multi_hypothesis: bool = True
    """Ablation switch: False decides a stable object's displacement beyond its tolerance at once (a MOVE)
    instead of keeping competing hypotheses until later sessions support one."""
    use_reid: bool = True
    """Ablation switch: False makes every observation a new track."""


DEFAULT_CONFIG = Config()


def config_to_dict(config: Config) -> dict[str, Any]:
    """The configuration as plain JSON-able values (persisted with each memory it builds)."""
    return asdict(config)


def config_from_dict(data: Mapping[str, Any], cls: type[Any] = Config) -> Any:
    """The configuration a memory was built with. Fields this version does not know are ignored and fields it
    misses take their defaults, so a memory written by another ltmem version still opens."""
    values: dict[str, Any] = {}
    for f in fields(cls):
        if f.name not in data:
            continue
        value, nested = data[f.name], f.default_factory
        if nested is not MISSING and is_dataclass(nested) and isinstance(value, Mapping):
            value = config_from_dict(value, nested)  # type: ignore[arg-type]
        values[f.name] = value
    return cls(**values)
