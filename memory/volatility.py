"""Volatility V_t: the label prior V0 and the Bayesian update of Eq. (1).

Eq. (1) weighs two hypotheses about the object, "volatile" with belief V and "static" with 1 - V:

    V_t = P(E | volatile) V / (P(E | volatile) V + P(E | static) (1 - V))

with likelihoods P(E | v) (VolatilityConfig's `p_*` fields) that are monotonic in the volatility level v
(P(MOVE | v) rises with v, P(NONE | v) falls). The likelihoods are evaluated at the hypotheses (v = 1 and
v = 0), never at the current estimate: evaluating them at V and 1 - V, as the authors' published run appears to, makes a
MOVE lower V whenever V < 0.5, so a rarely-moving object would grow more static each time it moves.
"""

from __future__ import annotations

from collections.abc import Callable

from ..config import VolatilityConfig
from ..models import EventType, Stability
from .labels import label_words

# V0 by label: how often such an object is moved in an ordinary indoor space. Matched by whole words
# on the label's words (ltmem.memory.labels), longest key first, so "office chair" beats "chair".
PRIORS: dict[str, float] = {
    "fridge": 0.03,
    "refrigerator": 0.03,
    "sofa": 0.05,
    "couch": 0.05,
    "printer": 0.05,
    "shelf": 0.05,
    "bookshelf": 0.05,
    "cabinet": 0.05,
    "white board": 0.08,
    "whiteboard": 0.08,
    "desk": 0.08,
    "table": 0.12,
    "bed": 0.03,
    "wardrobe": 0.03,
    "tv": 0.08,
    "television": 0.08,
    "monitor": 0.15,
    "oven": 0.03,
    "microwave": 0.08,
    "sink": 0.02,
    "door": 0.02,
    "window": 0.02,
    "fire extinguisher": 0.15,
    "plant": 0.2,
    "trash bin": 0.3,
    "bin": 0.3,
    "vacuum": 0.35,
    "lamp": 0.2,
    "chair": 0.4,
    "office chair": 0.45,
    "stool": 0.45,
    "box": 0.5,
    "basket": 0.6,
    "robot": 0.6,
    "robot dog": 0.65,
    "cart": 0.6,
    "car": 0.6,
    "bicycle": 0.6,
    "backpack": 0.7,
    "bag": 0.7,
    "tote bag": 0.7,
    "laptop": 0.7,
    "headphone": 0.65,
    "mug": 0.75,
    "cup": 0.75,
    "bottle": 0.7,
    "scissor": 0.8,
    "book": 0.6,
    "phone": 0.8,
    "keyboard": 0.3,
    "umbrella": 0.7,
    "toy": 0.8,
    "ball": 0.8,
    "remote": 0.8,
    "pillow": 0.5,
    "person": 0.95,
}


_PRIOR_KEYS = sorted(((label_words(k), v) for k, v in PRIORS.items()), key=lambda kv: -len(kv[0]))


def label_prior(label: str, config: VolatilityConfig | None = None) -> float:
    """V0 from the built-in table; the config's default for labels it does not know."""
    cfg = config or VolatilityConfig()
    norm = f" {label_words(label)} "
    for key, value in _PRIOR_KEYS:
        if f" {key} " in norm:
            return value
    return cfg.default_prior


PriorFn = Callable[[str], float | None]
"""A pluggable prior (e.g. an LLM asked once per label); None falls back to the table."""


def likelihoods(config: VolatilityConfig) -> dict[EventType, tuple[float, float]]:
    """P(E | volatile) and P(E | static) per event type that carries evidence (the config's `p_*` fields)."""
    c = config
    return {
        EventType.MOVE: (c.p_move_volatile, c.p_move_static),
        EventType.NONE: (c.p_none_volatile, c.p_none_static),
        EventType.DISAPPEAR: (c.p_disappear_volatile, c.p_disappear_static),
        EventType.REAPPEAR: (c.p_reappear_volatile, c.p_reappear_static),
    }


def update(v: float, event: EventType, config: VolatilityConfig | None = None) -> float:
    """One step of Eq. (1); APPEAR and ALIGNMENT_FAILURE leave V unchanged."""
    cfg = config or VolatilityConfig()
    like = likelihoods(cfg).get(event)
    if like is None:
        return v
    p_volatile, p_static = like
    num = p_volatile * v
    posterior = num / (num + p_static * (1.0 - v))
    return min(cfg.v_max, max(cfg.v_min, posterior))


def stability(v: float, config: VolatilityConfig | None = None) -> Stability:
    cfg = config or VolatilityConfig()
    if v < cfg.static_below:
        return Stability.STATIC
    if v > cfg.volatile_above:
        return Stability.VOLATILE
    return Stability.SEMI_STATIC
