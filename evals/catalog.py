"""The simulator's object catalog and its noise model: what each class of object looks like, how
volatile it is, and how noisily a session observes it. Pure data and numpy maths, no I/O."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..models import Vec3
from .scene import SceneObject, Shape, VolatilityClass

Mount = Literal["floor", "wall", "table"]
"""Where an object rests: on the floor, against a wall, or on a table top (TABLE_HEIGHT_M)."""

TABLE_HEIGHT_M = 0.75

MIN_MOVE_M: dict[VolatilityClass, float] = {"static": float("inf"), "semi-static": 0.4, "volatile": 0.3}
"""Smallest displacement of a scripted MOVE per volatility class (static objects never move). The range straddles
the method's motion tolerances (0.5-1.0 m by default, learned per track): some true moves are within noise's
reach and may be missed, as on real data."""
MAX_MOVE_M: dict[VolatilityClass, float] = {"static": 0.0, "semi-static": 2.5, "volatile": 3.0}

LABEL_COS = 0.7
"""Cosine between the true appearance vectors of two different objects that share a label."""
TWIN_COS = 0.995
"""Cosine between the appearance vectors of twins (identical objects)."""
OBSERVATION_COS = 0.95
"""Typical cosine between a session's observed embedding and the object's true one (noise = 1)."""

# The clip-like embedder (`embedder="clip-like"`): every vector sits in a narrow cone around one shared
# direction g, as CLIP's do; a vector is sqrt(CLIP_CONE_COS) g + sqrt(1 - CLIP_CONE_COS) r with a residual r
# orthogonal to g, and only the residual carries identity and takes the light's noise. Two vectors then have
# cosine CLIP_CONE_COS + (1 - CLIP_CONE_COS) x (the cosine of their residuals).
CLIP_CONE_COS = 0.6
"""Cosine that any two clip-like vectors share through the common direction."""
CLIP_CLASS_COS = 0.6
"""Residual cosine between two labels' directions."""
CLIP_LABEL_COS = 0.9
"""Residual cosine between two objects of one label."""
CLIP_LIGHT_COS = (0.85, 0.97)
"""Range of one observation's residual cosine to its object's (drawn uniformly) in familiar light."""
CLIP_NEW_LIGHT_COS = (0.1, 0.6)
"""The same range under new light, which an observation meets with chance P_CLIP_NEW_LIGHT."""
P_CLIP_NEW_LIGHT = 0.25
"""Measured over observations in different sessions (dimension 32): different objects of one label at cosine
~0.82 (5-95%: 0.60-0.93), of different labels ~0.73 (0.57-0.85), the same object ~0.84 (0.61-0.96)."""


@dataclass(frozen=True)
class CatalogEntry:
    label: str
    size_m: Vec3
    color_rgb: Vec3
    volatility_class: VolatilityClass
    shape: Shape = "box"
    mount: Mount = "floor"


_GREY = (0.55, 0.55, 0.57)
LAB_CATALOG: tuple[CatalogEntry, ...] = (
    # static: furniture and fixtures that never move
    CatalogEntry("fridge", (0.7, 0.7, 1.8), (0.92, 0.92, 0.92), "static"),
    CatalogEntry("sofa", (2.0, 0.9, 0.8), _GREY, "static"),
    CatalogEntry("printer", (0.5, 0.45, 0.35), (0.8, 0.8, 0.78), "static", mount="table"),
    CatalogEntry("white board", (1.8, 0.08, 1.2), (0.97, 0.97, 0.97), "static", mount="wall"),
    CatalogEntry("shelf", (1.2, 0.4, 1.8), (0.55, 0.36, 0.2), "static", mount="wall"),
    CatalogEntry("fire extinguisher", (0.2, 0.2, 0.6), (0.85, 0.1, 0.1), "static", "cylinder", "wall"),
    CatalogEntry("desk", (1.4, 0.7, 0.75), (0.75, 0.6, 0.42), "static"),
    # semi-static: moved once or twice, by a metre or more
    CatalogEntry("green chair", (0.5, 0.5, 0.9), (0.2, 0.6, 0.25), "semi-static"),
    CatalogEntry("trash bin", (0.35, 0.35, 0.6), (0.3, 0.3, 0.32), "semi-static", "cylinder"),
    CatalogEntry("vacuum", (0.3, 0.3, 1.1), (0.8, 0.2, 0.6), "semi-static"),
    CatalogEntry("plant", (0.45, 0.45, 1.0), (0.15, 0.5, 0.15), "semi-static", "cylinder"),
    CatalogEntry("robot dog", (0.7, 0.3, 0.5), (0.95, 0.8, 0.1), "semi-static"),
    CatalogEntry("floor lamp", (0.35, 0.35, 1.6), (0.9, 0.85, 0.6), "semi-static", "cylinder"),
    # volatile: moved often, carried away and brought back
    CatalogEntry("brown basket", (0.45, 0.35, 0.3), (0.5, 0.32, 0.15), "volatile"),
    CatalogEntry("scissors", (0.2, 0.08, 0.02), (0.95, 0.5, 0.1), "volatile", mount="table"),
    CatalogEntry("backpack", (0.35, 0.22, 0.45), (0.15, 0.25, 0.6), "volatile"),
    CatalogEntry("laptop", (0.34, 0.24, 0.02), (0.7, 0.7, 0.72), "volatile", mount="table"),
    CatalogEntry("tote bag", (0.4, 0.15, 0.4), (0.2, 0.4, 0.85), "volatile"),
    CatalogEntry("headphones", (0.2, 0.18, 0.08), (0.1, 0.1, 0.1), "volatile", mount="table"),
    CatalogEntry("cardboard box", (0.5, 0.4, 0.35), (0.7, 0.55, 0.35), "volatile"),
    CatalogEntry("mug", (0.09, 0.09, 0.11), (0.95, 0.95, 0.9), "volatile", "cylinder", "table"),
)
"""Objects with a unique label in a lab scene are drawn from here."""

TWIN_CATALOG: tuple[CatalogEntry, ...] = (
    CatalogEntry("office chair", (0.6, 0.6, 1.0), (0.1, 0.1, 0.12), "semi-static"),
    CatalogEntry("stool", (0.4, 0.4, 0.6), (0.6, 0.45, 0.3), "semi-static", "cylinder"),
    CatalogEntry("folding chair", (0.45, 0.5, 0.85), (0.4, 0.4, 0.45), "semi-static"),
    CatalogEntry("monitor", (0.6, 0.2, 0.45), (0.05, 0.05, 0.05), "semi-static", mount="table"),
)
"""Identical pairs (`--twins`): same label, appearance cosine > 0.98."""

DUPLICATE_LABELS: tuple[str, ...] = ("mug", "backpack", "cardboard box")
"""Volatile labels that a lab scene may hold twice as two different-looking objects (cosine ~0.7)."""


def by_label(label: str) -> CatalogEntry:
    for entry in LAB_CATALOG + TWIN_CATALOG:
        if entry.label == label:
            return entry
    raise KeyError(label)


def footprint_radius_m(size_m: Vec3) -> float:
    """Radius of the circle that the simulator keeps free around an object's centre."""
    return 0.5 * max(size_m[0], size_m[1])


def _wander_m(extent_m: float) -> float:
    if extent_m >= 0.5:
        return 0.04 + 0.08 * min(extent_m, 2.5)
    return 0.02 + 0.04 * extent_m


def position_sigma_m(size_m: Vec3, noise: float = 1.0) -> float:
    """Horizontal standard deviation (per axis) of an observed centroid. The centroid of a partial view of a
    large object wanders: 0.04 m + 0.08 x its largest horizontal extent (capped at 2.5 m), so 0.2 m for a 2 m
    sofa; objects under 0.5 m stay within 0.02-0.04 m. `noise` scales it."""
    return noise * _wander_m(max(size_m[0], size_m[1]))


def vertical_sigma_m(size_m: Vec3, noise: float = 1.0) -> float:
    """Vertical standard deviation of an observed centroid: half the wander of the object's height."""
    return noise * 0.5 * _wander_m(size_m[2])


POSITION_QA_SIGMA_M = 0.1
"""Questions whose answers hold positions (compared within 0.3 m) are asked only about objects whose horizontal
sigma is at most this: one observation of them lands within 0.3 m with near certainty."""


def unit(v: np.ndarray) -> np.ndarray:
    norm = float(np.linalg.norm(v))
    return v / norm if norm > 0 else v


def random_unit(rng: np.random.Generator, dim: int) -> np.ndarray:
    return unit(rng.normal(size=dim))


def mix_appearance(rng: np.random.Generator, shared: np.ndarray, cos_shared: float) -> np.ndarray:
    """A unit vector with cosine `cos_shared` to `shared` (up to the random overlap of the rest)."""
    raw = np.asarray(rng.normal(size=shared.shape[0]), dtype=float)
    return blend(shared, raw, cos_shared)


def blend(shared: np.ndarray, own: np.ndarray, cos_shared: float) -> np.ndarray:
    """The unit vector sqrt(cos_shared) shared + sqrt(1 - cos_shared) own', own' being `own` made orthogonal to
    `shared`: two blends of one shared vector have cosine ~`cos_shared`."""
    return unit(np.sqrt(cos_shared) * shared + np.sqrt(1.0 - cos_shared) * orthogonal(own, shared))


def orthogonal(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """`v` without its component along the unit vector `axis`, normalised."""
    return unit(v - float(v @ axis) * axis)


def perturb(rng: np.random.Generator, v: np.ndarray, cos: float) -> np.ndarray:
    """normalise(v + n) with n Gaussian, sized so that the expected cosine to v is `cos`."""
    if cos >= 1.0:
        return v.copy()
    dim = v.shape[0]
    scale = float(np.sqrt((1.0 / cos**2 - 1.0) / dim))
    return unit(v + rng.normal(scale=scale, size=dim))


def target_observation_cos(same_object_cos: float) -> float:
    """Cosine of each observation to the truth that gives two observations of one object `same_object_cos`."""
    return float(np.sqrt(same_object_cos))


def observation_cos(noise: float) -> float:
    """Expected cosine of an observed embedding to the truth: OBSERVATION_COS at noise 1, 1 at noise 0."""
    spread = (1.0 / OBSERVATION_COS**2 - 1.0) * noise**2
    return float(1.0 / np.sqrt(1.0 + spread))


@dataclass(frozen=True)
class ClipBasis:
    """The two shared directions of the clip-like embedder (see CLIP_CONE_COS)."""

    common: np.ndarray
    """g: the direction every vector shares."""
    class_axis: np.ndarray
    """A residual direction (orthogonal to g) that every label's residual shares by CLIP_CLASS_COS."""

    @classmethod
    def draw(cls, rng: np.random.Generator, dim: int) -> ClipBasis:
        common = random_unit(rng, dim)
        return cls(common, orthogonal(rng.normal(size=dim), common))

    def cone(self, residual: np.ndarray) -> np.ndarray:
        return unit(np.sqrt(CLIP_CONE_COS) * self.common + np.sqrt(1.0 - CLIP_CONE_COS) * residual)

    def label_residual(self, raw: np.ndarray) -> np.ndarray:
        """A label's residual direction, from a random vector."""
        return orthogonal(blend(self.class_axis, raw, CLIP_CLASS_COS), self.common)

    def object_vector(self, rng: np.random.Generator, label_residual: np.ndarray) -> np.ndarray:
        """An object's true vector: its residual shares CLIP_LABEL_COS with its label's."""
        return self.cone(orthogonal(mix_appearance(rng, label_residual, CLIP_LABEL_COS), self.common))

    def observe(self, rng: np.random.Generator, truth: np.ndarray, residual_cos: float) -> np.ndarray:
        """An observed vector: the truth's residual perturbed to `residual_cos`, the shared part kept."""
        residual = orthogonal(truth, self.common)
        return self.cone(orthogonal(perturb(rng, residual, residual_cos), self.common))

    @staticmethod
    def residual_cos(same_object_cos: float) -> float:
        """The residual cosine per observation that gives two observations of one object `same_object_cos`."""
        share = (same_object_cos - CLIP_CONE_COS) / (1.0 - CLIP_CONE_COS)
        return float(np.sqrt(min(1.0, max(share, 0.05**2))))


def make_object(entry: CatalogEntry, object_id: str, appearance: np.ndarray, label: str | None = None) -> SceneObject:
    return SceneObject(
        id=object_id,
        label=label or entry.label,
        size_m=entry.size_m,
        color_rgb=entry.color_rgb,
        shape=entry.shape,
        volatility_class=entry.volatility_class,
        appearance=tuple(round(float(x), 6) for x in appearance),
    )
