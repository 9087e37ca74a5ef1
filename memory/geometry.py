"""Small vector helpers: distances, cosine similarity, coverage boxes."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from ..models import Vec3

Box6 = Sequence[float]


def distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


def unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def inside_any(point: Sequence[float], boxes: Iterable[Box6], margin_m: float = 0.0) -> bool:
    """True when `point` lies inside one of the axis-aligned world boxes (xmin, ymin, zmin, xmax, ymax, zmax)."""
    for b in boxes:
        if all(b[k] - margin_m <= point[k] <= b[k + 3] + margin_m for k in range(3)):
            return True
    return False


def observed(point: Sequence[float], boxes: Sequence[Box6] | None) -> bool:
    """Whether a session observed `point`: without coverage boxes the whole space counts as observed."""
    return True if not boxes else inside_any(point, boxes)


def as_vec3(values: Sequence[float]) -> Vec3:
    return (float(values[0]), float(values[1]), float(values[2]))


def mean_vec3(a: Sequence[float], b: Sequence[float], weight_b: float) -> Vec3:
    """(1 - w) * a + w * b."""
    return as_vec3([a[k] + (b[k] - a[k]) * weight_b for k in range(3)])
