"""Scene simulator: a multi-session environment with known ground truth (`ltmem simulate`).

`simulate(seed, ...)` builds a `Scene` (ltmem.evals.scene), observes it once per session as
`ltmem.session/v1` documents and derives the ground truth (`ltmem.groundtruth/v1`, documented in
ltmem.evals.groundtruth) with its QA pairs (ltmem.evals.qa). Everything comes from one
`numpy.random.default_rng(seed)`: the same arguments give byte-identical files.

The lab scene (environment "lab-sim", room 8 x 6 x 3 m, larger for many objects):
- static objects never move; semi-static ones move 1-2 times by 1.0-2.5 m; volatile ones move often
  (0.6-3 m), disappear and reappear (in place or elsewhere); some objects appear late.
- Position noise grows with size (`catalog.position_sigma_m`: 0.04 m + 0.08 x the largest horizontal extent,
  0.02-0.04 m for objects under 0.5 m), with rare 0.3-0.5 m offsets of large static objects.
- Embeddings have cosine ~0.95 to the truth, ~0.7 between different objects of one label and 0.995 between
  twins, which stay >= 2 m apart.
- Some sessions leave a region of the room unobserved (`coverage` lists what was observed); nothing inside it is
  observed, and (unless `unobserved_changes`) no change is ever scripted where it could not be seen.
- Misaligned sessions (never session 1 or 2) repeat the previous placements, observed through a rigid offset
  (0.5-0.8 m translation plus a small yaw about the origin).
The stress options (ltmem.evals.variations.Variations) change these rules one by one: appearance noise, a
clip-like embedder, label variants, the misalignment's shift and yaw, move distances, changes where the robot
could not see them or inside a misaligned session, twins of differing volatility.
The parking scene is described in ltmem.evals.parking.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from ltmem.errors import InputError
from ltmem.evals import catalog
from ltmem.evals.catalog import CatalogEntry
from ltmem.evals.groundtruth import build_ground_truth, derive_events, observed
from ltmem.evals.qa import lab_questions, parking_questions
from ltmem.evals.scene import Box6, Misalignment, Placement, Scene, SceneObject, SessionTruth, Vec3
from ltmem.evals.variations import Embed, Embedder, Variations, default_embed

SESSION_SCHEMA = "ltmem.session/v1"
LAB_ENVIRONMENT = "lab-sim"
PARKING_ENVIRONMENT = "parking"
SCENES = ("lab", "parking")
ROOM_HEIGHT_M = 3.0
COVERAGE_MARGIN_M = 1.0
START = datetime(2026, 3, 2)  # a Monday
WEEKDAYS = ("Mon", "Tue", "Wed", "Thu", "Fri", "Sat", "Sun")
TIMES_OF_DAY: dict[str, tuple[int, int]] = {"morning": (8, 11), "afternoon": (13, 16), "evening": (18, 21)}

P_OCCLUDED_SESSION = 0.35
"""Chance that a session (from session 2 on) leaves a region unobserved, at occlusion = 1."""
P_LARGE_OFFSET = 0.05
"""Chance that the observed centroid of a large static object (footprint >= 1 m) is off by LARGE_OFFSET_M in a
session (noise = 1): a partial view of a sofa or a shelf."""
LARGE_OFFSET_M = (0.2, 1.2)
"""Range of such an offset: it straddles the motion tolerances, so a fixed threshold is sometimes tripped by it."""
P_VOLATILE_MOVE = 0.35
MOST_MOVED_SHARE = 0.6
"""One volatile object (the brown basket when present) never disappears and moves in this share of the sessions;
every other volatile object moves at most two times fewer, so that "which moved most" has one answer."""
P_VOLATILE_DISAPPEAR = 0.1
P_VOLATILE_REAPPEAR = 0.5
P_REAPPEAR_IN_PLACE = 0.4
P_HIDDEN_CHANGE = 0.6
"""With `unobserved_changes`: chance that a movable object lying in a session's unobserved region changes
there (a volatile one disappears or moves, a semi-static one moves) beyond its scheduled moves."""


@dataclass
class SimulationResult:
    scene: Scene
    sessions: list[dict[str, Any]]
    """One `ltmem.session/v1` document per session, in index order."""
    ground_truth: dict[str, Any]
    """The `ltmem.groundtruth/v1` document."""
    seed: int = 0


@dataclass
class _Region:
    """An unobserved axis-aligned rectangle of the floor plan (all heights)."""

    x0: float
    y0: float
    x1: float
    y1: float

    def contains(self, p: Vec3) -> bool:
        return self.x0 < p[0] < self.x1 and self.y0 < p[1] < self.y1

    def clearance(self, p: Vec3) -> float:
        """Distance from p to the region's boundary."""
        if self.contains(p):
            return min(p[0] - self.x0, self.x1 - p[0], p[1] - self.y0, self.y1 - p[1])
        dx = max(self.x0 - p[0], 0.0, p[0] - self.x1)
        dy = max(self.y0 - p[1], 0.0, p[1] - self.y1)
        return math.hypot(dx, dy)


def full_box(room: Vec3) -> Box6:
    m = COVERAGE_MARGIN_M
    return (-m, -m, -m, room[0] + m, room[1] + m, room[2] + m)


def coverage_boxes(room: Vec3, region: _Region | None) -> list[Box6]:
    """The room (plus a margin) minus the unobserved region, as up to four boxes."""
    full = full_box(room)
    if region is None:
        return [full]
    x0, y0, z0, x1, y1, z1 = full
    rx0, ry0, rx1, ry1 = max(region.x0, x0), max(region.y0, y0), min(region.x1, x1), min(region.y1, y1)
    boxes: list[Box6] = []
    if rx0 > x0:
        boxes.append((x0, y0, z0, rx0, y1, z1))
    if rx1 < x1:
        boxes.append((rx1, y0, z0, x1, y1, z1))
    if ry0 > y0:
        boxes.append((rx0, y0, z0, rx1, ry0, z1))
    if ry1 < y1:
        boxes.append((rx0, ry1, z0, rx1, y1, z1))
    return [tuple(round(v, 4) for v in b) for b in boxes]  # type: ignore[misc]


def session_calendar(rng: np.random.Generator, sessions: int) -> list[tuple[str, dict[str, Any]]]:
    """(recorded_at, metadata) per session: increasing times one to three days apart."""
    out = []
    day = START
    for i in range(sessions):
        if i:
            day += timedelta(days=int(rng.integers(1, 4)))
        tod = str(rng.choice(list(TIMES_OF_DAY)))
        out.append(stamp(rng, day, tod))
    return out


def stamp(rng: np.random.Generator, day: datetime, tod: str) -> tuple[str, dict[str, Any]]:
    lo, hi = TIMES_OF_DAY[tod]
    at = day.replace(hour=int(rng.integers(lo, hi)), minute=5 * int(rng.integers(0, 12)))
    return at.strftime("%Y-%m-%dT%H:%M:00Z"), {"weekday": WEEKDAYS[at.weekday()], "time_of_day": tod}


def random_misalignment(
    rng: np.random.Generator,
    shift_m: float | None = None,
    yaw_deg: float | None = None,
    centre: Vec3 = (0.0, 0.0, 0.0),
) -> Misalignment:
    """A 0.5-0.8 m translation plus a 0.3-1 degree yaw about the origin; or, when `shift_m` or `yaw_deg` is
    given, exactly that translation (random horizontal direction) and that yaw about `centre` (random sign),
    the other one zero. Both draw the same random numbers."""
    angle = rng.uniform(0.0, 2 * math.pi)
    norm = rng.uniform(0.5, 0.8)
    magnitude = math.radians(rng.uniform(0.3, 1.0))
    sign = 1 if rng.random() < 0.5 else -1
    yaw = magnitude * sign
    dz = float(rng.normal(0.0, 0.02))
    if shift_m is None and yaw_deg is None:
        return Misalignment(translation_m=(norm * math.cos(angle), norm * math.sin(angle), dz), yaw_rad=yaw)
    norm, yaw = shift_m or 0.0, math.radians(yaw_deg or 0.0) * sign
    c, s = math.cos(yaw), math.sin(yaw)
    # R (p - centre) + centre + shift  =  R p + (centre - R centre + shift)
    tx = centre[0] - (c * centre[0] - s * centre[1]) + norm * math.cos(angle)
    ty = centre[1] - (s * centre[0] + c * centre[1]) + norm * math.sin(angle)
    return Misalignment(translation_m=(tx, ty, 0.0), yaw_rad=yaw)


def apply_misalignment(m: Misalignment, p: Vec3) -> Vec3:
    c, s = math.cos(m.yaw_rad), math.sin(m.yaw_rad)
    t = m.translation_m
    return (c * p[0] - s * p[1] + t[0], s * p[0] + c * p[1] + t[1], p[2] + t[2])


def choose_misaligned(rng: np.random.Generator, sessions: int, count: int) -> list[int]:
    """`count` non-adjacent sessions from 3..T (avoiding the last one when there is room)."""
    if count <= 0:
        return []
    last = sessions - 1 if sessions >= 4 else sessions
    pool = list(range(3, last + 1))
    for _ in range(200):
        picked = sorted(int(x) for x in rng.choice(pool, size=count, replace=False)) if len(pool) >= count else []
        if picked and all(b - a >= 2 for a, b in zip(picked, picked[1:], strict=False)):
            return picked
    raise InputError(
        f"cannot place {count} misaligned session(s) among {sessions} sessions "
        "(never session 1 or 2, never two in a row)",
        field="misaligned",
    )


# ---------------------------------------------------------------------------------------------
# The lab scene
# ---------------------------------------------------------------------------------------------


@dataclass
class _Plan:
    """What the script intends for one object."""

    entry: CatalogEntry
    obj: SceneObject
    appear_session: int = 1
    move_sessions: list[int] = field(default_factory=list)
    """Semi-static: sessions it should move at (deferred to the next feasible session)."""
    p_move: float = 0.0
    p_disappear: float = 0.0
    max_moves: int = 10**9
    most_moved: bool = False
    forced_disappear: int | None = None
    forced_reappear: int | None = None
    twin: str | None = None


class _LabBuilder:
    def __init__(
        self,
        rng: np.random.Generator,
        n_objects: int,
        n_sessions: int,
        noise: float,
        occlusion: float,
        dim: int,
        variations: Variations | None = None,
        clip: catalog.ClipBasis | None = None,
    ) -> None:
        self.rng = rng
        self.var = variations or Variations()
        self.clip = clip
        self.pending: set[str] = set()
        """Objects changed where the session could not see (or inside a misaligned session), not yet seen since."""
        self.reveal = False
        """Whether the next regular session must observe the whole room (to reveal a hidden change)."""
        self.T = n_sessions
        self.noise = noise
        self.occlusion = occlusion
        self.dim = dim
        scale = math.sqrt(max(1.0, n_objects / 16))
        self.room: Vec3 = (round(8.0 * scale, 2), round(6.0 * scale, 2), ROOM_HEIGHT_M)
        self.plans: dict[str, _Plan] = {}
        self.gone_from: dict[str, Placement] = {}
        self.moves: dict[str, int] = {}
        """MOVEs so far per object (a reappearance elsewhere goes through _move but is no MOVE)."""

    # -- composition ---------------------------------------------------------------------------

    def compose(self, n_objects: int, n_twins: int) -> None:
        rng = self.rng
        if n_twins > len(catalog.TWIN_CATALOG):
            raise InputError(f"at most {len(catalog.TWIN_CATALOG)} twin pairs are supported", field="twins")
        singles = n_objects - 2 * n_twins
        if singles < 3:
            raise InputError(f"{n_objects} objects leave fewer than 3 besides {n_twins} twin pair(s)", field="objects")
        dup_pairs = 1 if singles >= 10 else 0
        singles -= 2 * dup_pairs
        n_static = max(1, round(0.4 * singles))
        n_semi = max(1, round(0.25 * singles))
        n_vol = singles - n_static - n_semi
        dup_label = str(rng.choice(catalog.DUPLICATE_LABELS)) if dup_pairs else None
        entries: list[tuple[CatalogEntry, str | None]] = []  # (entry, twin group)
        for cls, count in (("static", n_static), ("semi-static", n_semi), ("volatile", n_vol)):
            pool = [e for e in catalog.LAB_CATALOG if e.volatility_class == cls and e.label != dup_label]
            order = [pool[int(i)] for i in rng.permutation(len(pool))]
            while len(order) < count:  # more objects than labels: repeat labels
                order.append(pool[int(rng.integers(len(pool)))])
            entries += [(e, None) for e in order[:count]]
        if dup_label:
            entries += [(catalog.by_label(dup_label), None)] * 2
        twin_pool = [catalog.TWIN_CATALOG[int(i)] for i in rng.permutation(len(catalog.TWIN_CATALOG))]
        for k in range(n_twins):
            if self.var.twins_mixed:  # one twin never moves, the other is volatile
                entries += [(replace(twin_pool[k], volatility_class=c), f"twin{k}") for c in ("static", "volatile")]
            else:
                entries += [(twin_pool[k], f"twin{k}")] * 2

        label_vec: dict[str, np.ndarray] = {}
        twin_vec: dict[str, np.ndarray] = {}
        shuffled = [entries[int(i)] for i in rng.permutation(len(entries))]
        twin_ids: dict[str, list[str]] = {}
        for n, (entry, twin) in enumerate(shuffled, start=1):
            oid = f"obj{n:02d}"
            raw = catalog.random_unit(rng, self.dim)
            shared = label_vec.setdefault(entry.label, raw if self.clip is None else self.clip.label_residual(raw))
            if twin and twin in twin_vec:
                appearance = catalog.mix_appearance(rng, twin_vec[twin], catalog.TWIN_COS**2)  # cosine exactly TWIN_COS
            else:
                if self.clip is not None:
                    appearance = self.clip.object_vector(rng, shared)
                else:
                    appearance = catalog.mix_appearance(rng, shared, catalog.LABEL_COS)
                if twin:
                    twin_vec[twin] = appearance
            if twin:
                twin_ids.setdefault(twin, []).append(oid)
            self.plans[oid] = _Plan(entry=entry, obj=catalog.make_object(entry, oid, appearance))
        for a, b in twin_ids.values():
            self.plans[a].twin, self.plans[b].twin = b, a
        self._script()

    def _unique_label(self, oid: str) -> bool:
        label = self.plans[oid].obj.label
        return sum(1 for p in self.plans.values() if p.obj.label == label) == 1

    def _script(self) -> None:
        rng, T = self.rng, self.T
        eligible = list(range(2, T + 1))
        volatile = [o for o, p in self.plans.items() if p.obj.volatility_class == "volatile"]
        for plan in self.plans.values():
            cls = plan.obj.volatility_class
            if cls == "semi-static" and eligible:
                k = min(len(eligible), int(rng.integers(1, 3)))
                plan.move_sessions = sorted(int(x) for x in rng.choice(eligible, size=k, replace=False))
            elif cls == "volatile":
                plan.p_move, plan.p_disappear = P_VOLATILE_MOVE, P_VOLATILE_DISAPPEAR
        singles = [o for o in volatile if self._unique_label(o)]
        if singles:
            preferred = [o for o in singles if self.plans[o].obj.label == "brown basket"]
            mover = preferred[0] if preferred else singles[int(rng.integers(len(singles)))]
            plan = self.plans[mover]
            k = min(len(eligible), max(2, round(MOST_MOVED_SHARE * len(eligible))))
            plan.most_moved, plan.p_move, plan.p_disappear = True, 0.0, 0.0
            plan.move_sessions = sorted(int(x) for x in rng.choice(eligible, size=k, replace=False))
            for other in volatile:
                if other != mover:
                    self.plans[other].max_moves = max(1, k - 2)
            wanderers = [o for o in singles if o != mover] or singles
            wanderer = wanderers[int(rng.integers(len(wanderers)))]
            if T >= 5:
                d = int(rng.integers(3, T - 1))
                self.plans[wanderer].forced_disappear = d
                self.plans[wanderer].forced_reappear = min(T, d + int(rng.integers(1, 3)))
        # late appearances: scissors if present, else random non-static, non-twin objects
        candidates = [
            o
            for o, p in self.plans.items()
            if p.obj.volatility_class != "static"
            and p.twin is None
            and not p.most_moved
            and p.forced_disappear is None
        ]
        n_late = min(len(candidates), max(1, round(0.15 * len(self.plans)))) if T >= 3 else 0
        scissors = [o for o in candidates if self.plans[o].obj.label == "scissors"]
        rest = [o for o in candidates if o not in scissors]
        rest = [rest[int(i)] for i in rng.permutation(len(rest))]
        for oid in (scissors + rest)[:n_late]:
            plan = self.plans[oid]
            plan.appear_session = int(rng.integers(2, max(3, T // 2 + 1) + 1))
            later = list(range(plan.appear_session + 1, T + 1))
            if plan.move_sessions and later:
                k = min(len(later), len(plan.move_sessions))
                plan.move_sessions = sorted(int(x) for x in rng.choice(later, size=k, replace=False))
            else:
                plan.move_sessions = []

    # -- geometry -----------------------------------------------------------------------------

    def _margin(self, oid: str) -> float:
        """Clearance an object's centre keeps from the boundary of an unobserved region."""
        return 0.3 + min(0.9, 2.5 * catalog.position_sigma_m(self.plans[oid].obj.size_m, self.noise))

    def _free(
        self,
        oid: str,
        pos: Vec3,
        yaw: float,
        state: dict[str, Placement],
        region: _Region | None,
        old: Vec3 | None = None,
        hidden: bool = False,
    ) -> bool:
        """Whether `pos` is free for the object: in the room, clear of others, and observable in the session
        (`hidden`: inside the unobserved region instead), in both cases clear of the region's boundary."""
        obj = self.plans[oid].obj
        r = catalog.footprint_radius_m(obj.size_m)
        X, Y, _ = self.room
        hx, hy, _ = (v / 2 + 0.01 for v in _aabb(obj.size_m, yaw))
        if not (hx <= pos[0] <= X - hx and hy <= pos[1] <= Y - hy):
            return False
        if region is not None and (region.contains(pos) != hidden or region.clearance(pos) < self._margin(oid)):
            return False
        twin = self.plans[oid].twin
        for other, placement in state.items():
            if other == oid:
                continue
            o = self.plans[other].obj
            d = math.dist(pos[:2], placement.position[:2])
            if d < r + catalog.footprint_radius_m(o.size_m) + 0.05:
                return False
            if o.label == obj.label and d < 1.2:
                return False
            if other == twin:
                if d < 2.0:
                    return False
                if old is not None and d < math.dist(pos[:2], old[:2]) + 1.0:
                    return False
        return True

    def _sample(self, oid: str) -> tuple[Vec3, float]:
        rng = self.rng
        plan = self.plans[oid]
        sx, sy, sz = plan.obj.size_m
        X, Y, _ = self.room
        if plan.entry.mount == "wall":
            wall = int(rng.integers(4))
            z = 1.5 if sy <= 0.1 else sz / 2
            along_x = rng.uniform(sx / 2 + 0.05, X - sx / 2 - 0.05)
            along_y = rng.uniform(sx / 2 + 0.05, Y - sx / 2 - 0.05)
            if wall == 0:
                return (along_x, sy / 2 + 0.02, z), 0.0
            if wall == 1:
                return (along_x, Y - sy / 2 - 0.02, z), math.pi
            if wall == 2:
                return (sy / 2 + 0.02, along_y, z), math.pi / 2
            return (X - sy / 2 - 0.02, along_y, z), -math.pi / 2
        z = sz / 2 + (catalog.TABLE_HEIGHT_M if plan.entry.mount == "table" else 0.0)
        return (rng.uniform(0, X), rng.uniform(0, Y), z), rng.uniform(-math.pi, math.pi)

    def _place(self, oid: str, state: dict[str, Placement], region: _Region | None) -> bool:
        for _ in range(300):
            pos, yaw = self._sample(oid)
            if self._free(oid, pos, yaw, state, region):
                state[oid] = _placement(oid, pos, yaw)
                return True
        return False

    def _move(
        self, oid: str, state: dict[str, Placement], region: _Region | None, min_d: float | None = None,
        hidden: bool = False,
    ) -> bool:
        """Move a present object by a scripted distance to a free place (`hidden`: inside the unobserved region)."""
        rng = self.rng
        cls = self.plans[oid].obj.volatility_class
        old = state[oid]
        if self.var.move_range_m is not None:
            lo, hi = self.var.move_range_m
        else:
            lo = catalog.MIN_MOVE_M[cls] if min_d is None else min_d
            hi = max(lo + 0.5, catalog.MAX_MOVE_M[cls])
        for _ in range(200):
            angle, d = rng.uniform(-math.pi, math.pi), rng.uniform(lo, hi)
            pos = (old.position[0] + d * math.cos(angle), old.position[1] + d * math.sin(angle), old.position[2])
            yaw = rng.uniform(-math.pi, math.pi)
            if self._free(oid, pos, yaw, state, region, old=old.position, hidden=hidden):
                state[oid] = _placement(oid, pos, yaw)
                self.moves[oid] = self.moves.get(oid, 0) + 1
                return True
        return False

    def _observable(self, oid: str, pos: Vec3, region: _Region | None) -> bool:
        return region is None or (not region.contains(pos) and region.clearance(pos) >= self._margin(oid))

    def _choose_region(self, state: dict[str, Placement]) -> _Region | None:
        rng = self.rng
        X, Y, _ = self.room
        far = 100.0
        for _ in range(60):
            fx, fy = rng.uniform(0.25, 0.45), rng.uniform(0.3, 0.6)
            side = int(rng.integers(6))
            if side == 0:
                region = _Region(-far, -far, fx * X, far)
            elif side == 1:
                region = _Region((1 - fx) * X, -far, far, far)
            elif side == 2:
                region = _Region(-far, -far, far, fx * Y)
            elif side == 3:
                region = _Region(-far, (1 - fx) * Y, far, far)
            else:  # a corner
                xs = (-far, fx * X) if rng.random() < 0.5 else ((1 - fx) * X, far)
                ys = (-far, fy * Y) if side == 4 else ((1 - fy) * Y, far)
                region = _Region(xs[0], ys[0], xs[1], ys[1])
            inside = [o for o, p in state.items() if region.contains(p.position)]
            if inside and all(region.clearance(p.position) >= self._margin(o) for o, p in state.items()):
                return region
        return None

    # -- sessions -----------------------------------------------------------------------------

    def build(self, n_misaligned: int) -> Scene:
        rng, T = self.rng, self.T
        misaligned = set(choose_misaligned(rng, T, n_misaligned))
        calendar = session_calendar(rng, T)
        truths: list[SessionTruth] = []
        state: dict[str, Placement] = {}
        centre: Vec3 = (self.room[0] / 2, self.room[1] / 2, 0.0)
        for t in range(1, T + 1):
            recorded_at, metadata = calendar[t - 1]
            if t in misaligned:
                if self.var.change_in_misaligned:
                    self._change_unseen(state)
                offset = (
                    random_misalignment(rng, self.var.misalign_shift_m, self.var.misalign_yaw_deg, centre)
                    if self.var.misalign_set
                    else random_misalignment(rng)
                )
                truths.append(
                    SessionTruth(
                        index=t,
                        id=f"S{t}",
                        recorded_at=recorded_at,
                        metadata=metadata,
                        placements=sorted(state.values(), key=lambda p: p.object_id),
                        coverage=coverage_boxes(self.room, None),
                        misalignment=offset,
                    )
                )
                continue
            region = None
            reveal, self.reveal = self.reveal, False
            held_back, self.pending = (self.pending, set()) if reveal else (set(), self.pending)
            if t >= 2 and not reveal and rng.random() < min(0.9, P_OCCLUDED_SESSION * self.occlusion):
                region = self._choose_region(state)
            if t == 1:
                first = sorted(
                    (o for o, p in self.plans.items() if p.appear_session == 1),
                    key=lambda o: (self.plans[o].entry.mount != "wall", -max(self.plans[o].obj.size_m[:2]), o),
                )
                for oid in first:
                    if not self._place(oid, state, None):
                        raise InputError(f"the room is too crowded for {len(self.plans)} objects", field="objects")
            else:
                for i in rng.permutation(len(self.plans)):
                    oid = sorted(self.plans)[int(i)]
                    if oid not in held_back:  # a hidden change is seen as it was before anything else happens
                        self._step(oid, t, state, region)
            truths.append(
                SessionTruth(
                    index=t,
                    id=f"S{t}",
                    recorded_at=recorded_at,
                    metadata=metadata,
                    placements=sorted(state.values(), key=lambda p: p.object_id),
                    coverage=coverage_boxes(self.room, region),
                )
            )
        objects = [self.plans[o].obj for o in sorted(self.plans)]
        return Scene(environment=LAB_ENVIRONMENT, room_size_m=self.room, objects=objects, sessions=truths)

    def _change_unseen(self, state: dict[str, Placement]) -> None:
        """Inside a misaligned session: move one present movable object (the truth dates it to the next regular
        session, which then observes the whole room)."""
        movable = [
            o for o in sorted(state) if self.plans[o].obj.volatility_class != "static" and not self.plans[o].most_moved
        ]
        for i in self.rng.permutation(len(movable)):
            oid = movable[int(i)]
            if self._move(oid, state, None):
                self.pending.add(oid)
                self.reveal = True
                return

    def _hidden_change(self, oid: str, t: int, state: dict[str, Placement], region: _Region) -> None:
        """With `unobserved_changes`, for a movable object inside the unobserved region: maybe change it there
        (its scheduled moves, or by P_HIDDEN_CHANGE a disappearance or a move of a volatile object, an extra move
        of a semi-static one)."""
        rng = self.rng
        plan = self.plans[oid]
        due = sum(1 for s in plan.move_sessions if s <= t) - self.moves.get(oid, 0)
        changed = False
        if due > 0:
            changed = self._move(oid, state, region, hidden=True)
        elif not plan.most_moved and rng.random() < P_HIDDEN_CHANGE:
            if plan.obj.volatility_class == "volatile" and rng.random() < 0.5:
                self.gone_from[oid] = state.pop(oid)
                plan.forced_disappear = None
                changed = True
            elif self.moves.get(oid, 0) < plan.max_moves:
                changed = self._move(oid, state, region, hidden=True)
        if changed:
            self.pending.add(oid)
            self.reveal = True

    def _step(self, oid: str, t: int, state: dict[str, Placement], region: _Region | None) -> None:
        rng = self.rng
        plan = self.plans[oid]
        cls = plan.obj.volatility_class
        if oid not in state and oid not in self.gone_from:
            if t >= plan.appear_session:
                self._place(oid, state, region)  # deferred to the next session when it fails
            return
        if cls == "static":
            return
        if self.var.unobserved_changes and region is not None and oid in state and region.contains(state[oid].position):
            self._hidden_change(oid, t, state, region)  # nothing else happens where the session cannot see
            return
        if cls == "semi-static" or plan.most_moved:
            # scheduled moves not yet made (one that met an unobservable or misaligned session comes later)
            due = sum(1 for s in plan.move_sessions if s <= t) - self.moves.get(oid, 0)
            if due > 0 and self._observable(oid, state[oid].position, region):
                self._move(oid, state, region)
            return
        if oid in state:  # volatile, present
            here = self._observable(oid, state[oid].position, region)
            forced = plan.forced_disappear is not None and t >= plan.forced_disappear
            if here and (forced or (plan.forced_disappear is None and rng.random() < plan.p_disappear)):
                self.gone_from[oid] = state.pop(oid)
                if forced:
                    plan.forced_disappear = None
                return
            if here and self.moves.get(oid, 0) < plan.max_moves and rng.random() < plan.p_move:
                self._move(oid, state, region)
            return
        # volatile, absent after a disappearance
        forced = plan.forced_reappear is not None and t >= plan.forced_reappear
        if not (forced or (plan.forced_reappear is None and rng.random() < P_VOLATILE_REAPPEAR)):
            return
        old = self.gone_from[oid]
        if not self._observable(oid, old.position, region):
            return  # every change keeps both of its places in view
        back = False
        if rng.random() < P_REAPPEAR_IN_PLACE and self._free(oid, old.position, old.yaw_rad, state, region):
            state[oid] = old
            back = True
        else:
            state[oid] = old  # a temporary anchor for _move, which keeps it >= 0.6 m away
            back = self._move(oid, state, region)
            if back:
                self.moves[oid] -= 1
            else:
                del state[oid]
        if back:
            del self.gone_from[oid]
            plan.forced_reappear = None


def _placement(oid: str, pos: Vec3, yaw: float) -> Placement:
    rounded = (round(pos[0], 4), round(pos[1], 4), round(pos[2], 4))
    return Placement(object_id=oid, position=rounded, yaw_rad=round(yaw, 4))


# ---------------------------------------------------------------------------------------------
# Observing a scene
# ---------------------------------------------------------------------------------------------


def _aabb(size: Vec3, yaw: float) -> Vec3:
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return (c * size[0] + s * size[1], s * size[0] + c * size[1], size[2])


_SHAPE_FILL = {"box": 1.0, "cylinder": math.pi / 4, "sphere": math.pi / 6}


def observe_scene(
    rng: np.random.Generator,
    scene: Scene,
    noise: float,
    *,
    embed: Embed | None = None,
    relabel: Callable[[str], str] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """Session documents for every session of `scene`, and the observation -> object map. `embed` draws the
    observed embeddings (default: perturbed to catalog.observation_cos(noise)); `relabel` names each
    observation's object (default: its label)."""
    docs: list[dict[str, Any]] = []
    truth: dict[str, str] = {}
    objects = {o.id: o for o in scene.objects}
    embed = embed or default_embed(noise)
    for session in scene.sessions:
        rows: list[tuple[str, dict[str, Any]]] = []
        for placement in session.placements:
            if not observed(session, placement.position):
                continue
            obj = objects[placement.object_id]
            row = _observation(rng, obj, placement, session.misalignment, noise, embed)
            if relabel is not None:
                row["label"] = relabel(obj.label)
            rows.append((obj.id, row))
        observations = []
        for k, i in enumerate(rng.permutation(len(rows))):
            oid, row = rows[int(i)]
            obs_id = f"{session.id}/o{k}"
            truth[obs_id] = oid
            observations.append({"id": obs_id, **row})
        docs.append(
            {
                "schema": SESSION_SCHEMA,
                "environment": scene.environment,
                "session": {
                    "index": session.index,
                    "id": session.id,
                    "recorded_at": session.recorded_at,
                    "metadata": dict(session.metadata),
                },
                "coverage": {"boxes": [[round(v, 4) for v in box] for box in session.coverage]},
                "observations": observations,
            }
        )
    return docs, truth


def _observation(
    rng: np.random.Generator,
    obj: SceneObject,
    placement: Placement,
    misalignment: Misalignment | None,
    noise: float,
    embed: Embed,
) -> dict[str, Any]:
    sigma, sigma_z = catalog.position_sigma_m(obj.size_m, noise), catalog.vertical_sigma_m(obj.size_m, noise)
    dx, dy = rng.normal(0.0, sigma, size=2) if sigma > 0 else (0.0, 0.0)
    dz = float(rng.normal(0.0, sigma_z)) if sigma_z > 0 else 0.0
    large = max(obj.size_m[0], obj.size_m[1]) >= 1.0
    if obj.volatility_class == "static" and large and rng.random() < P_LARGE_OFFSET * min(noise, 1):
        angle, d = rng.uniform(-math.pi, math.pi), noise * rng.uniform(*LARGE_OFFSET_M)
        dx, dy = dx + d * math.cos(angle), dy + d * math.sin(angle)
    p = placement.position
    centroid: Vec3 = (p[0] + float(dx), p[1] + float(dy), p[2] + dz)
    if misalignment is not None:
        centroid = apply_misalignment(misalignment, centroid)
    box = _aabb(obj.size_m, placement.yaw_rad)
    shrink = 1.0 - noise * rng.uniform(0.0, 0.2, size=3)
    extent = [max(0.005, b * max(0.5, float(f))) for b, f in zip(box, shrink, strict=True)]
    volume = _SHAPE_FILL[obj.shape] * extent[0] * extent[1] * extent[2]
    embedding = embed(rng, np.asarray(obj.appearance))
    largest = max(obj.size_m)
    confidence = float(np.clip(rng.normal(0.93 if largest >= 0.3 else 0.85, 0.04), 0.3, 0.999))
    frames = int(round(6 + 25 * min(largest, 1.5))) + int(rng.integers(0, 10))
    return {
        "label": obj.label,
        "centroid": [round(v, 4) for v in centroid],
        "volume": round(volume, 5),
        "extent": [round(v, 4) for v in extent],
        "embedding": [round(float(v), 4) for v in embedding],
        "confidence": round(confidence, 3),
        "frames": frames,
    }


# ---------------------------------------------------------------------------------------------
# Entry points
# ---------------------------------------------------------------------------------------------


def simulate(
    seed: int,
    *,
    scene: str = "lab",
    objects: int | None = None,
    sessions: int = 10,
    noise: float = 1.0,
    occlusion: float = 1.0,
    misaligned: int = 1,
    twins: int = 1,
    embedding_dim: int = 32,
    appearance_cos: float | None = None,
    embedder: Embedder = "default",
    label_variants: float = 0.0,
    misalign_shift_m: float | None = None,
    misalign_yaw_deg: float | None = None,
    move_range_m: tuple[float, float] | None = None,
    unobserved_changes: bool = True,
    change_in_misaligned: bool = True,
    twins_mixed: bool = False,
) -> SimulationResult:
    """Simulate `sessions` visits to an environment; reproducible from `seed`.

    `objects` is the number of objects in the lab (default 12, twins included) or of parking slots (default 36).
    `noise` scales position, size and appearance noise; `occlusion` the chance that a session leaves part of the
    room unobserved; `misaligned` is the number of misaligned sessions and `twins` of identical pairs (lab only:
    the parking scene is fully observed and aligned). The remaining options stress the lab scene (lab only; see
    `Variations`); at their defaults the output is the simulator's usual one.
    """
    variations = Variations(
        appearance_cos=appearance_cos,
        embedder=embedder,
        label_variants=label_variants,
        misalign_shift_m=misalign_shift_m,
        misalign_yaw_deg=misalign_yaw_deg,
        move_range_m=move_range_m,
        unobserved_changes=unobserved_changes,
        change_in_misaligned=change_in_misaligned,
        twins_mixed=twins_mixed,
    )
    variations.validate()
    if scene not in SCENES:
        raise InputError(f"unknown scene {scene!r}; choose one of {', '.join(SCENES)}", field="scene")
    if not 1 <= sessions <= 999:
        raise InputError("sessions must be between 1 and 999", field="sessions")
    if noise < 0 or not math.isfinite(noise):
        raise InputError("noise must be a finite number >= 0", field="noise")
    if occlusion < 0 or not math.isfinite(occlusion):
        raise InputError("occlusion must be a finite number >= 0", field="occlusion")
    if misaligned < 0 or twins < 0:
        raise InputError("misaligned and twins must be >= 0", field="misaligned" if misaligned < 0 else "twins")
    if not 4 <= embedding_dim <= 4096:
        raise InputError("embedding dimension must be between 4 and 4096", field="embedding_dim")
    rng = np.random.default_rng(seed)
    if scene == "parking":
        from ltmem.evals.parking import build_parking_scene

        if variations != Variations():
            raise InputError("the stress options apply to the lab scene only", field="scene")
        built = build_parking_scene(rng, slots=objects or 36, sessions=sessions, dim=embedding_dim)
        docs, obs_truth = observe_scene(rng, built, noise)
        events = derive_events(built)
        qa = parking_questions(rng, built)
    else:
        n_objects = 12 if objects is None else objects
        if not 4 <= n_objects <= 500:
            raise InputError("a lab scene holds between 4 and 500 objects", field="objects")
        clip = variations.clip_basis(seed, embedding_dim)
        basis = clip[0] if clip else None
        builder = _LabBuilder(rng, n_objects, sessions, noise, occlusion, embedding_dim, variations, basis)
        builder.compose(n_objects, twins)
        built = builder.build(misaligned)
        docs, obs_truth = observe_scene(
            rng,
            built,
            noise,
            embed=variations.embed(noise, clip),
            relabel=variations.relabeler(seed),
        )
        events = derive_events(built)
        qa = lab_questions(rng, built, events, noise=noise)
    truth = build_ground_truth(built, obs_truth, events, qa)
    return SimulationResult(scene=built, sessions=docs, ground_truth=truth, seed=seed)


def session_filename(environment: str, index: int, total: int) -> str:
    return f"{environment}-s{index:0{max(2, len(str(total)))}d}.json"


def readable_json(document: dict[str, Any]) -> str:
    """JSON with one line per top-level field, list item or mapping entry: diffable and easy to skim."""

    def compact(value: Any) -> str:
        return json.dumps(value, separators=(", ", ": "), ensure_ascii=False)

    lines = []
    for key, value in document.items():
        if isinstance(value, list) and any(isinstance(v, list | dict) for v in value):
            body = ",\n".join(f"  {compact(v)}" for v in value)
            lines.append(f"{compact(key)}: [\n{body}\n ]")
        elif isinstance(value, dict) and value:
            body = ",\n".join(f"  {compact(k)}: {compact(v)}" for k, v in value.items())
            lines.append(f"{compact(key)}: {{\n{body}\n }}")
        else:
            lines.append(f"{compact(key)}: {compact(value)}")
    return "{\n " + ",\n ".join(lines) + "\n}\n"


def write_simulation(result: SimulationResult, out_dir: str | Path) -> list[Path]:
    """Write `out_dir/sessions/<env>-sNN.json` and `out_dir/ground_truth.json`; returns the paths written.

    Session files of the same environment left in `sessions/` by an earlier, longer run are removed, so that
    the folder holds exactly this simulation."""
    out = Path(out_dir)
    folder = out / "sessions"
    folder.mkdir(parents=True, exist_ok=True)
    env = result.scene.environment
    total = len(result.sessions)
    written: list[Path] = []
    for doc in result.sessions:
        path = folder / session_filename(env, doc["session"]["index"], total)
        path.write_text(json.dumps(doc, separators=(",", ":")) + "\n", encoding="utf-8")
        written.append(path)
    pattern = re.compile(rf"^{re.escape(env)}-s\d+\.json$")
    for stale in folder.iterdir():
        if pattern.match(stale.name) and stale not in written:
            stale.unlink()
    gt = out / "ground_truth.json"
    gt.write_text(readable_json(result.ground_truth), encoding="utf-8")
    written.append(gt)
    return written


def summary(result: SimulationResult) -> dict[str, Any]:
    """Counts for a one-screen report: sessions, objects, observations, events by type, QA by type."""
    gt = result.ground_truth
    events: dict[str, int] = {}
    for e in gt["events"]:
        events[e["type"]] = events.get(e["type"], 0) + 1
    qa: dict[str, int] = {}
    for q in gt["qa"]:
        qa[q["type"]] = qa.get(q["type"], 0) + 1
    return {
        "environment": gt["environment"],
        "sessions": gt["sessions"],
        "objects": len(gt["objects"]),
        "observations": len(gt["observations"]),
        "events": dict(sorted(events.items())),
        "misaligned_sessions": gt["misaligned_sessions"],
        "partial_coverage_sessions": [s["index"] for s in gt["session_info"] if s["partial_coverage"]],
        "qa": len(gt["qa"]),
        "qa_by_type": dict(sorted(qa.items())),
    }
