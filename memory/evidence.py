"""The five re-identification evidence scores E1..E5 (paper, Table II), each in [0, 1], and their combination.

E1, E2, E4 and E5 are combined by the paper's weights (renormalised over the four). Appearance enters as what its
calibration makes it, a probability: its log-odds, scaled by the calibration's informativeness (and by the
paper's weight of appearance relative to the rest, w3 / (1 - w3)), are added to the log-odds of the geometric
score. An uncalibrated or ambiguous cosine (E3 = 0.5) or an uninformative embedder (informativeness 0) leaves
the score exactly as label and geometry make it; a weighted sum would drag it toward 0.5 instead.
A lone pair (the only compatible track for the only compatible observation, or the only ones left once the
settled matches are made) starts from the prior odds `lone_pair_prior`: a different object of the same label
replacing the one that left is the rarer story.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..config import ReidConfig
from ..models import Status
from .calibration import Calibration, effective_looks
from .geometry import distance
from .state import TrackState


@dataclass(frozen=True)
class Evidence:
    e_spatial: float
    e_temporal: float
    e_feature: float | None
    """P(same object | cosine) from the environment's calibration; None when either side has no appearance
    (its weight is then renormalised away)."""
    e_motion: float
    e_occlusion: float
    distance_m: float
    cosine: float | None
    feature_factor: float = 1.0
    """How much appearance may weigh here (the calibration's informativeness, in [0, 1])."""
    lone: bool = False
    """The only compatible track for the only compatible observation of the session."""

    def geometric(self, config: ReidConfig) -> float:
        """E1, E2, E4, E5 by the paper's weights, renormalised over the four."""
        w = config.weights
        total = (
            w.spatial * self.e_spatial
            + w.temporal * self.e_temporal
            + w.motion * self.e_motion
            + w.occlusion * self.e_occlusion
        )
        return total / (w.spatial + w.temporal + w.motion + w.occlusion)

    def score(self, config: ReidConfig) -> float:
        odds = logit(self.geometric(config))
        if self.e_feature is not None:
            w3 = config.weights.feature
            odds += self.feature_factor * w3 / (1.0 - w3) * logit(self.e_feature)
        if self.lone:
            odds += logit(config.lone_pair_prior)
        return 1.0 / (1.0 + math.exp(-odds))

    def as_dict(self, config: ReidConfig) -> dict[str, float | None]:
        return {
            "E1": round(self.e_spatial, 4),
            "E2": round(self.e_temporal, 4),
            "E3": None if self.e_feature is None else round(self.e_feature, 4),
            "E4": round(self.e_motion, 4),
            "E5": round(self.e_occlusion, 4),
            "geometric": round(self.geometric(config), 4),
            "score": round(self.score(config), 4),
            "distance_m": round(self.distance_m, 4),
            "cosine": None if self.cosine is None else round(self.cosine, 4),
            "appearance_weight": round(self.feature_factor, 4),
        }


def logit(p: float) -> float:
    p = min(1.0 - 1e-6, max(1e-6, p))
    return math.log(p / (1.0 - p))


def motion_sigma(volatility: float, config: ReidConfig) -> float:
    return config.motion_sigma_static_m + (config.motion_sigma_volatile_m - config.motion_sigma_static_m) * volatility


def compute(
    centroid: Sequence[float],
    embedding: np.ndarray | None,
    track: TrackState,
    session: int,
    config: ReidConfig,
    calibration: Calibration,
    volatility: float | None = None,
    lone: bool = False,
) -> Evidence:
    """Evidence that an observation at `session` is `track`. `volatility` overrides the track's (ablation)."""
    refs = track.reference_positions()
    d = min(distance(centroid, p) for p in refs) if refs else 0.0
    e1 = math.exp(-d / config.spatial_scale_m)
    gap = max(1, session - (track.last_seen_session or session - 1))
    e2 = math.exp(-(gap - 1) / config.temporal_decay_sessions)
    cos: float | None = None
    e3: float | None = None
    if embedding is not None and track.appearance is not None:
        cos = float(np.dot(embedding, track.appearance))
        e3 = calibration.posterior(cos, effective_looks(track.looks, config.appearance_rate))
    v = track.volatility if volatility is None else volatility
    sigma = motion_sigma(v, config)
    e4 = math.exp(-(d * d) / (2.0 * sigma * sigma))
    # E5: absence explained by missing coverage (unobserved) keeps a track fully eligible; a confirmed
    # disappearance still allows a return, with less support than plain continuity.
    e5 = config.occlusion_absent_score if track.status == Status.ABSENT else 1.0
    return Evidence(e1, e2, e3, e4, e5, d, cos, calibration.informativeness, lone)
