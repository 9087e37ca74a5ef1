"""Small synthetic scenes for perception tests and the perception benchmark (the full simulator is
`ltmem.evals.simulate`; this only builds `Scene` values for `ltmem.evals.render`)."""

from __future__ import annotations

import math

import numpy as np

from .scene import Placement, Scene, SceneObject, SessionTruth, Shape

__all__ = ["make_scene"]

_PALETTE = [
    ("red box", (0.85, 0.12, 0.1)),
    ("green chair", (0.1, 0.7, 0.2)),
    ("blue bin", (0.1, 0.25, 0.85)),
    ("yellow crate", (0.9, 0.8, 0.1)),
    ("purple bag", (0.55, 0.15, 0.65)),
    ("orange cone", (0.95, 0.5, 0.05)),
    ("cyan stool", (0.1, 0.75, 0.8)),
    ("pink basket", (0.95, 0.45, 0.65)),
    ("brown table", (0.45, 0.28, 0.12)),
    ("black printer", (0.12, 0.12, 0.14)),
    ("white fridge", (0.93, 0.93, 0.93)),
    ("grey cabinet", (0.45, 0.47, 0.5)),
]
_SHAPES: tuple[Shape, ...] = ("box", "cylinder", "box", "sphere")


def make_scene(
    *,
    objects: int = 6,
    sessions: int = 2,
    seed: int = 0,
    room_m: tuple[float, float, float] = (6.0, 5.0, 2.8),
    moves: bool = True,
    environment: str = "synthetic",
) -> Scene:
    """A room with `objects` objects placed on the floor with clearance; in later sessions (when `moves`)
    about one object in five moves. Object labels are unique up to 12 objects, then repeat."""
    rng = np.random.default_rng(seed)
    x, y, _ = room_m
    objs: list[SceneObject] = []
    for k in range(objects):
        label, colour = _PALETTE[k % len(_PALETTE)]
        if k >= len(_PALETTE):
            label = f"{label} {k // len(_PALETTE) + 1}"
        shape = _SHAPES[k % len(_SHAPES)]
        w, d, h = rng.uniform(0.3, 0.6), rng.uniform(0.3, 0.6), rng.uniform(0.3, 0.9)
        if shape == "sphere":
            w = d = h = rng.uniform(0.3, 0.5)
        objs.append(SceneObject(id=f"obj{k:02d}", label=label, size_m=(w, d, h), color_rgb=colour, shape=shape))

    def place(existing: list[tuple[float, float, float]], obj: SceneObject) -> tuple[float, float, float]:
        for _ in range(200):
            px, py = rng.uniform(0.9, x - 0.9), rng.uniform(0.9, y - 0.9)
            if all(math.hypot(px - ex, py - ey) > 0.9 for ex, ey, _ in existing):
                return (float(px), float(py), obj.size_m[2] / 2)
        return (float(rng.uniform(0.9, x - 0.9)), float(rng.uniform(0.9, y - 0.9)), obj.size_m[2] / 2)

    positions: list[tuple[float, float, float]] = []
    yaws: list[float] = []
    for obj in objs:
        positions.append(place(positions, obj))
        yaws.append(float(rng.uniform(0, math.pi)))
    truths: list[SessionTruth] = []
    for s in range(sessions):
        if s and moves:
            for k in range(objects):
                if rng.random() < 0.2:
                    others = positions[:k] + positions[k + 1 :]
                    positions[k] = place(others, objs[k])
        truths.append(
            SessionTruth(
                index=s + 1,
                id=f"S{s + 1}",
                recorded_at=f"2026-03-{s + 1:02d}T10:00:00Z",
                placements=[Placement(o.id, positions[k], yaws[k]) for k, o in enumerate(objs)],
            )
        )
    return Scene(environment=environment, room_size_m=room_m, objects=objs, sessions=truths)
