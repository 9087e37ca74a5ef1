"""Which coordinate axis of the environment's frame is vertical, learned from where its objects are.

Robotics frames put z up; vision and graphics frames (the authors' Lab-S / Lab-L among them) put y up. A yaw error
turns the frame about the vertical, so the integrity check must know which axis that is. Objects rest on floors,
tables and shelves: the places a room's objects occupy spread over the room's floor plan (metres to tens of metres)
and over its heights (a metre or two). The vertical axis is the one along which the places spread clearly least;
where no axis does (a few objects in a row, a narrow corridor), the robotics convention z stands.
"""

from __future__ import annotations

import numpy as np

Z_UP = 2

CLEARLY_LESS = 0.6
"""An axis other than z is taken as vertical only when the places spread along it at most this share of their
spread along either other axis (the authors' labs: 0.49 and 0.35; a simulated room about 0.15)."""

MIN_PLACES = 5
"""With fewer places the spreads say nothing: z stands."""


def vertical_axis(places: np.ndarray) -> int:
    """The index (0, 1, 2) of the vertical axis of a frame holding these places (an n x 3 array)."""
    pts = np.asarray(places, dtype=np.float64).reshape(-1, 3)
    if len(pts) < MIN_PLACES:
        return Z_UP
    spread = pts.std(axis=0)
    low = int(np.argmin(spread))
    others = np.delete(spread, low)
    if low != Z_UP and spread[low] <= CLEARLY_LESS * float(others.min()):
        return low
    return Z_UP


def in_frame(points: np.ndarray, up: int) -> np.ndarray:
    """Coordinates ordered (horizontal, horizontal, vertical), as `horizontal(up)` orders them, back in the frame's
    own axes (the inverse of `points[..., list(horizontal(up))]`)."""
    pts = np.asarray(points, dtype=np.float64)
    out = np.empty_like(pts)
    out[..., list(horizontal(up))] = pts
    return out


def horizontal(up: int) -> tuple[int, int, int]:
    """The axes in the order (first horizontal, second horizontal, vertical), a cyclic permutation of (x, y, z), so
    that a right-handed frame stays right-handed and a yaw stays a turn about the vertical."""
    return ((up + 1) % 3, (up + 2) % 3, up)
