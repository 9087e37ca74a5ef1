"""The parking scene (environment "parking"): spatial statistics over a lot with many similar cars.

A lot of `slots` bays (rows of 12, bays 2.6 m x 5 m) is visited on different days and times of day. Occupancy
follows a weekly profile (busy weekday mornings, quiet weekend evenings, with noise); the busiest and the
quietest session are unique. A pool of 1.5 x slots cars, all labelled "car", in a few colours (appearance
cosine ~0.85 between cars of one colour, ~0.5 across colours); half are commuters with a preferred bay that
come on weekdays. A car still there at the next visit keeps its bay with probability 0.6; otherwise it left
and may come back elsewhere. Every session observes the whole lot; there are no misaligned sessions and
no twins (`--misaligned`, `--occlusion` and `--twins` apply to the lab scene only).
"""

from __future__ import annotations

import math
from datetime import timedelta

import numpy as np

from ..models import Vec3
from . import catalog
from .scene import Placement, Scene, SceneObject, SessionTruth
from .sessions import START, full_box, session_truth, stamp

ENVIRONMENT = "parking"
SLOTS_PER_ROW = 12
BAY_WIDTH_M = 2.6
BAY_DEPTH_M = 5.0
ROW_PITCH_M = 8.0
COLOURS: dict[str, tuple[tuple[float, float, float], float]] = {
    "white": ((0.93, 0.93, 0.93), 0.3),
    "black": ((0.07, 0.07, 0.08), 0.25),
    "silver": ((0.72, 0.73, 0.75), 0.2),
    "red": ((0.75, 0.1, 0.1), 0.1),
    "blue": ((0.15, 0.25, 0.65), 0.15),
}
OCCUPANCY: dict[tuple[bool, str], float] = {
    (True, "morning"): 0.9,
    (True, "afternoon"): 0.72,
    (True, "evening"): 0.35,
    (False, "morning"): 0.3,
    (False, "afternoon"): 0.45,
    (False, "evening"): 0.16,
}
"""Mean share of occupied bays by (weekday?, time of day)."""
P_KEEP_BAY = 0.6


def bay_centres(slots: int) -> list[Vec3]:
    out: list[Vec3] = []
    for i in range(slots):
        row, col = divmod(i, SLOTS_PER_ROW)
        out.append((2.0 + BAY_WIDTH_M * (col + 0.5), 3.0 + BAY_DEPTH_M / 2 + ROW_PITCH_M * row, 0.75))
    return out


def _counts(rng: np.random.Generator, rates: list[float], slots: int) -> list[int]:
    """Occupied bays per session, with a unique maximum and a unique minimum."""
    counts = [int(np.clip(round(r * slots), 1, slots)) for r in rates]
    if len(counts) < 2:
        return counts
    order = sorted(range(len(counts)), key=lambda i: counts[i])
    lo, hi = order[0], order[-1]
    if counts[order[1]] == counts[lo]:
        if counts[lo] > 1:
            counts[lo] -= 1
        else:
            counts[order[1]] += 1
    if counts[order[-2]] == counts[hi]:
        if counts[hi] < slots:
            counts[hi] += 1
        else:
            counts[order[-2]] -= 1
    return counts


def build_parking_scene(rng: np.random.Generator, *, slots: int, sessions: int, dim: int) -> Scene:
    if not 4 <= slots <= 2000:
        from ..errors import InputError

        raise InputError("a parking lot holds between 4 and 2000 bays", field="objects")
    bays = bay_centres(slots)
    rows = math.ceil(slots / SLOTS_PER_ROW)
    room: Vec3 = (round(4.0 + BAY_WIDTH_M * min(slots, SLOTS_PER_ROW), 2), round(6.0 + ROW_PITCH_M * rows, 2), 3.0)

    label_vec = catalog.random_unit(rng, dim)
    colour_vec = {c: catalog.random_unit(rng, dim) for c in COLOURS}
    names = list(COLOURS)
    probs = np.array([COLOURS[c][1] for c in names])
    n_cars = max(slots + 2, round(1.5 * slots))
    cars: list[SceneObject] = []
    commuter: dict[str, int | None] = {}
    for k in range(n_cars):
        colour = names[int(rng.choice(len(names), p=probs / probs.sum()))]
        own = catalog.random_unit(rng, dim)
        appearance = catalog.unit(np.sqrt(0.5) * label_vec + np.sqrt(0.35) * colour_vec[colour] + np.sqrt(0.15) * own)
        size = (round(rng.uniform(1.75, 1.9), 2), round(rng.uniform(4.2, 4.9), 2), round(rng.uniform(1.45, 1.7), 2))
        oid = f"car{k + 1:03d}"
        cars.append(
            SceneObject(
                id=oid,
                label="car",
                size_m=size,
                color_rgb=COLOURS[colour][0],
                shape="box",
                volatility_class="volatile",
                appearance=tuple(round(float(x), 6) for x in appearance),
            )
        )
        commuter[oid] = int(rng.integers(slots)) if rng.random() < 0.5 else None

    calendar = []
    day = START
    for i in range(sessions):
        if i:
            day += timedelta(days=int(rng.integers(1, 3)))
        tod = ("morning", "afternoon", "evening")[int(rng.integers(3))]
        calendar.append(stamp(rng, day, tod))
    rates = [
        OCCUPANCY[(meta["weekday"] not in ("Sat", "Sun"), meta["time_of_day"])] + float(rng.normal(0.0, 0.04))
        for _, meta in calendar
    ]
    counts = _counts(rng, rates, slots)

    truths: list[SessionTruth] = []
    previous: dict[str, tuple[int, Placement]] = {}
    for t, ((recorded_at, meta), n) in enumerate(zip(calendar, counts, strict=True), start=1):
        weekday = meta["weekday"] not in ("Sat", "Sun")
        weights = np.array(
            [
                (3.0 if weekday and meta["time_of_day"] != "evening" else 0.4 if commuter[c.id] is not None else 1.0)
                * (2.0 if c.id in previous else 1.0)
                for c in cars
            ]
        )
        chosen = [cars[int(i)].id for i in rng.choice(n_cars, size=n, replace=False, p=weights / weights.sum())]
        taken: dict[int, Placement] = {}
        waiting: list[str] = []
        for oid in chosen:
            if oid in previous and rng.random() < P_KEEP_BAY and previous[oid][0] not in taken:
                taken[previous[oid][0]] = previous[oid][1]
            else:
                waiting.append(oid)
        for oid in waiting:
            want = commuter[oid]
            if want is None or want in taken:
                free = [b for b in range(slots) if b not in taken]
                want = free[int(rng.integers(len(free)))]
            if oid in previous and previous[oid][0] == want:  # back in the same bay: same place
                taken[want] = previous[oid][1]
                continue
            c = bays[want]
            pos = (round(c[0] + rng.uniform(-0.25, 0.25), 4), round(c[1] + rng.uniform(-0.3, 0.3), 4), c[2])
            yaw = round(float(rng.normal(0.0, 0.03)) + (math.pi if rng.random() < 0.5 else 0.0), 4)
            taken[want] = Placement(object_id=oid, position=pos, yaw_rad=yaw)
        previous = {p.object_id: (bay, p) for bay, p in taken.items()}
        truths.append(session_truth(t, recorded_at, meta, taken.values(), [full_box(room)]))
    return Scene(environment=ENVIRONMENT, room_size_m=room, objects=cars, sessions=truths)
