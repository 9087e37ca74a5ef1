"""The lab simulator's stress options (`ltmem simulate --appearance-cos ...`, `ltmem eval --stress`): what each
one means, its validation, and the observation-side draws (embeddings, label variants) it changes.

Appearance and label options draw from random streams of their own, seeded by (seed, stream), so that switching
either on leaves every other draw of the simulator, and so the scene, its positions and its events, as they were.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..errors import InputError
from . import catalog, label_variants

Embedder = Literal["default", "clip-like"]
EMBEDDERS: tuple[str, ...] = ("default", "clip-like")
LABEL_STREAM, EMBEDDER_STREAM = 1, 2
"""The random streams of the label variants and of the clip-like embedder."""

Embed = Callable[[np.random.Generator, np.ndarray], np.ndarray]
"""An observed embedding from the object's true appearance vector (drawing from the generator it is given)."""


def default_embed(noise: float) -> Embed:
    """The simulator's usual observed embedding: the truth perturbed to catalog.observation_cos(noise)."""
    obs_cos = catalog.observation_cos(noise)
    return lambda rng, truth: catalog.perturb(rng, truth, obs_cos)


UP_AXES = ("x", "y", "z")
"""Axes a simulated frame can have as its vertical."""


@dataclass(frozen=True)
class Variations:
    """Stress options of the lab scene; the defaults are the simulator's own behaviour."""

    appearance_cos: float | None = None
    """Target cosine between two observations of one object in different sessions (None: from `noise`)."""
    embedder: Embedder = "default"
    """`clip-like`: every vector in a narrow cone (catalog.CLIP_CONE_COS), appearance nearly uninformative."""
    label_variants: float = 0.0
    """Chance that an observation's label is an open-vocabulary variant (ltmem.evals.label_variants)."""
    misalign_shift_m: float | None = None
    """Translation of each misaligned session, metres in a random horizontal direction."""
    misalign_yaw_deg: float | None = None
    """Rotation of each misaligned session about the room's centre, degrees (random sign)."""
    move_range_m: tuple[float, float] | None = None
    """Distances of semi-static and volatile moves, drawn uniformly (None: catalog.MIN_MOVE_M..MAX_MOVE_M)."""
    unobserved_changes: bool = True
    """Script moves and disappearances of objects inside a session's unobserved region (dated, in the truth, to
    the next session that observes them)."""
    change_in_misaligned: bool = True
    """Script one real move inside each misaligned session (expected in the next verified session)."""
    twins_mixed: bool = False
    """One twin of each pair static, the other volatile."""
    up_axis: str = "z"
    """The written frame's vertical axis: `y` writes every coordinate in a y-up frame (as vision and graphics tools,
    and the authors' Lab-S / Lab-L, do), a cyclic permutation of the simulator's z-up one."""

    @property
    def misalign_set(self) -> bool:
        return self.misalign_shift_m is not None or self.misalign_yaw_deg is not None

    def validate(self) -> None:
        if self.appearance_cos is not None and not 0.0 < self.appearance_cos <= 1.0:
            raise InputError("appearance cosine must be in (0, 1]", field="appearance_cos")
        if self.embedder not in EMBEDDERS:
            raise InputError(
                f"unknown embedder {self.embedder!r}; choose one of {', '.join(EMBEDDERS)}", field="embedder"
            )
        if not 0.0 <= self.label_variants <= 1.0:
            raise InputError("label-variant rate must be between 0 and 1", field="label_variants")
        for name in ("misalign_shift_m", "misalign_yaw_deg"):
            value = getattr(self, name)
            if value is not None and (value < 0 or not math.isfinite(value)):
                raise InputError(f"{name} must be a finite number >= 0", field=name)
        if self.up_axis not in UP_AXES:
            raise InputError(f"unknown up axis {self.up_axis!r}; choose one of {', '.join(UP_AXES)}", field="up_axis")
        if self.move_range_m is not None:
            lo, hi = self.move_range_m
            if not (0.0 < lo <= hi and math.isfinite(hi)):
                raise InputError("move range must be 0 < LO <= HI (metres)", field="move_range_m")

    def clip_basis(self, seed: int, dim: int) -> tuple[catalog.ClipBasis, np.random.Generator] | None:
        """With the clip-like embedder: its shared directions and the stream that draws each observation's light."""
        if self.embedder != "clip-like":
            return None
        light = np.random.default_rng((seed, EMBEDDER_STREAM))
        return catalog.ClipBasis.draw(light, dim), light

    def embed(self, noise: float, clip: tuple[catalog.ClipBasis, np.random.Generator] | None) -> Embed:
        """How observed embeddings are drawn (the main generator's draws are the same in every case)."""
        target = self.appearance_cos
        if clip is not None:
            basis, light = clip
            fixed = None if target is None else basis.residual_cos(target)

            def clip_embed(rng: np.random.Generator, truth: np.ndarray) -> np.ndarray:
                if fixed is not None:
                    return basis.observe(rng, truth, fixed)
                new = light.random() < catalog.P_CLIP_NEW_LIGHT
                residual_cos = float(light.uniform(*(catalog.CLIP_NEW_LIGHT_COS if new else catalog.CLIP_LIGHT_COS)))
                return basis.observe(rng, truth, residual_cos)

            return clip_embed
        if target is None:
            return default_embed(noise)
        obs_cos = catalog.target_observation_cos(target)
        return lambda rng, truth: catalog.perturb(rng, truth, obs_cos)

    def relabeler(self, seed: int) -> Callable[[str], str] | None:
        """How an observation names its object (None: by its label)."""
        rate = self.label_variants
        if rate <= 0:
            return None
        labels = np.random.default_rng((seed, LABEL_STREAM))

        def relabel(label: str) -> str:
            return label_variants.draw_variant(labels, label) if labels.random() < rate else label

        return relabel
