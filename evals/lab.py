"""The lab scene (environment "lab-sim"), the simulator's default (ltmem.evals.simulate describes its rules).

`LabBuilder` composes the objects from the catalogue, scripts what each one does, and plays the script session by
session into a `Scene`: placements, unobserved regions (coverage) and misaligned sessions. The stress options
(ltmem.evals.variations.Variations) change its rules one by one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from datetime import timedelta
from typing import Any

import numpy as np

from ..errors import InputError
from ..models import Vec3
from . import catalog
from .catalog import CatalogEntry
from .scene import Box6, Misalignment, Placement, Scene, SceneObject, SessionTruth
from .sessions import START, TIMES_OF_DAY, aabb, full_box, session_truth, stamp
from .variations import Variations

ENVIRONMENT = "lab-sim"
ROOM_HEIGHT_M = 3.0
P_OCCLUDED_SESSION = 0.35
"""Chance that a session (from session 2 on) leaves a region unobserved, at occlusion = 1."""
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


class LabBuilder:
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
            if p.obj.volatility_class != "static" and p.twin is None and not p.most_moved and p.forced_disappear is None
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
        hx, hy, _ = (v / 2 + 0.01 for v in aabb(obj.size_m, yaw))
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
        self,
        oid: str,
        state: dict[str, Placement],
        region: _Region | None,
        min_d: float | None = None,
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
                    session_truth(t, recorded_at, metadata, state.values(), coverage_boxes(self.room, None), offset)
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
            truths.append(session_truth(t, recorded_at, metadata, state.values(), coverage_boxes(self.room, region)))
        objects = [self.plans[o].obj for o in sorted(self.plans)]
        return Scene(environment=ENVIRONMENT, room_size_m=self.room, objects=objects, sessions=truths)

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
