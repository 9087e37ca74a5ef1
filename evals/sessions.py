"""What the simulated scenes share (ltmem.evals.lab, ltmem.evals.parking): the session calendar, the coverage
box of a fully observed session, a yawed object's axis-aligned extent, and the one builder of `SessionTruth`."""

from __future__ import annotations

import math
from collections.abc import Iterable
from datetime import datetime
from typing import Any

import numpy as np

from ..models import Vec3
from .scene import Box6, Misalignment, Placement, SessionTruth

COVERAGE_MARGIN_M = 1.0
START = datetime(2026, 3, 2)  # a Monday
WEEKDAYS = ("Mon", "Tue", "Wed", "Thu", "Fri", "Sat", "Sun")
TIMES_OF_DAY: dict[str, tuple[int, int]] = {"morning": (8, 11), "afternoon": (13, 16), "evening": (18, 21)}


def full_box(room: Vec3) -> Box6:
    m = COVERAGE_MARGIN_M
    return (-m, -m, -m, room[0] + m, room[1] + m, room[2] + m)


def stamp(rng: np.random.Generator, day: datetime, tod: str) -> tuple[str, dict[str, Any]]:
    lo, hi = TIMES_OF_DAY[tod]
    at = day.replace(hour=int(rng.integers(lo, hi)), minute=5 * int(rng.integers(0, 12)))
    return at.strftime("%Y-%m-%dT%H:%M:00Z"), {"weekday": WEEKDAYS[at.weekday()], "time_of_day": tod}


def aabb(size: Vec3, yaw: float) -> Vec3:
    """The axis-aligned extent of an object of `size` turned by `yaw` about z."""
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return (c * size[0] + s * size[1], s * size[0] + c * size[1], size[2])


def session_truth(
    index: int,
    recorded_at: str,
    metadata: dict[str, Any],
    placements: Iterable[Placement],
    coverage: list[Box6],
    misalignment: Misalignment | None = None,
) -> SessionTruth:
    """The truth of session `index` (id "S<index>"), its placements in object-id order."""
    return SessionTruth(
        index=index,
        id=f"S{index}",
        recorded_at=recorded_at,
        metadata=metadata,
        placements=sorted(placements, key=lambda p: p.object_id),
        coverage=coverage,
        misalignment=misalignment,
    )
