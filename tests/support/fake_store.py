"""An in-memory fake of the store's read API (the repository pattern's fake), built from a scripted scene with
known events, so the query tools can be tested exactly. The real store is `ltmem.store.sqlite.SqliteStore`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from ltmem.errors import NotFoundError
from ltmem.models import EventType, Hypothesis, SessionRecord, Status

Vec3 = tuple[float, float, float]


@dataclass
class FakeTrack:
    track_id: str
    label: str
    created_session: int
    v0: float
    volatility: float
    move_count: int
    change_count: int
    status: Status
    position: Vec3 | None
    last_seen_session: int | None
    hypotheses: list[Hypothesis] = field(default_factory=list)


@dataclass
class FakeEvent:
    id: int
    environment: str
    session: int
    track_id: str | None
    type: EventType
    position: Vec3 | None = None
    previous_position: Vec3 | None = None
    displacement_m: float | None = None
    observation_id: str | None = None


@dataclass
class FakeStore:
    sessions_by_env: dict[str, list[SessionRecord]] = field(default_factory=dict)
    tracks_by_env: dict[str, list[FakeTrack]] = field(default_factory=dict)
    events_by_env: dict[str, list[FakeEvent]] = field(default_factory=dict)
    counts_by_env: dict[str, dict[int, dict[str, int]]] = field(default_factory=dict)
    closed: bool = False

    def environments(self) -> list[str]:
        return sorted(self.sessions_by_env)

    def resolve_environment(self, name: str | None) -> str:
        envs = self.environments()
        if name is None:
            if len(envs) == 1:
                return envs[0]
            raise NotFoundError(f"name an environment: the memory holds {', '.join(envs) or 'none'}")
        if name not in envs:
            raise NotFoundError(f"unknown environment '{name}'; known: {', '.join(envs) or 'none'}")
        return name

    def sessions(self, environment: str) -> list[SessionRecord]:
        return list(self.sessions_by_env[environment])

    def tracks(self, environment: str) -> list[FakeTrack]:
        return list(self.tracks_by_env.get(environment, []))

    def events(
        self,
        environment: str,
        *,
        track_id: str | None = None,
        types: Sequence[EventType] | None = None,
        session_from: int | None = None,
        session_to: int | None = None,
        after_id: int | None = None,
        limit: int | None = None,
    ) -> list[FakeEvent]:
        out = []
        for e in self.events_by_env.get(environment, []):
            if track_id is not None and e.track_id != track_id:
                continue
            if types and e.type not in types:
                continue
            if session_from is not None and e.session < session_from:
                continue
            if session_to is not None and e.session > session_to:
                continue
            if after_id is not None and e.id <= after_id:
                continue
            out.append(e)
            if limit is not None and len(out) >= limit:
                break
        return out

    def label_counts(self, environment: str) -> dict[int, dict[str, int]]:
        return self.counts_by_env.get(environment, {})

    def close(self) -> None:
        self.closed = True


def add_environment(
    store: FakeStore,
    environment: str,
    n_sessions: int,
    script: dict[str, tuple[str, float, dict[int, Any]]],
    metadata: dict[int, dict[str, Any]] | None = None,
) -> None:
    """`script[track_id] = (label, volatility, {session: position | "gone"})`: a position where the track is
    seen (a change of more than 0.5 m is a MOVE), "gone" where it disappears. Events and Live state follow."""
    metadata = metadata or {}
    store.sessions_by_env[environment] = [
        SessionRecord(environment=environment, index=k, id=f"S{k}", metadata=metadata.get(k, {}), observations=0)
        for k in range(1, n_sessions + 1)
    ]
    events = store.events_by_env.setdefault(environment, [])
    counts = store.counts_by_env.setdefault(environment, {k: {} for k in range(1, n_sessions + 1)})
    tracks = store.tracks_by_env.setdefault(environment, [])
    next_id = len(events) + 1
    pending: list[FakeEvent] = []
    for track_id, (label, volatility, seen) in script.items():
        present = False
        position: Vec3 | None = None
        moves = changes = 0
        last_seen = None
        created = min(seen)
        for k in range(1, n_sessions + 1):
            where = seen.get(k)
            if where is None:
                if present:
                    pending.append(FakeEvent(0, environment, k, track_id, EventType.NONE, position))
                continue
            if where == "gone":
                pending.append(FakeEvent(0, environment, k, track_id, EventType.DISAPPEAR, None, position))
                present = False
                changes += 1
                continue
            pos: Vec3 = tuple(float(v) for v in where)  # type: ignore[assignment]
            counts[k][label] = counts[k].get(label, 0) + 1
            last_seen = k
            if position is None:
                pending.append(FakeEvent(0, environment, k, track_id, EventType.APPEAR, pos))
                changes += 1
            elif not present:
                pending.append(FakeEvent(0, environment, k, track_id, EventType.REAPPEAR, pos, position))
                changes += 1
            elif sum((a - b) ** 2 for a, b in zip(pos, position, strict=True)) ** 0.5 > 0.5:
                d = sum((a - b) ** 2 for a, b in zip(pos, position, strict=True)) ** 0.5
                pending.append(FakeEvent(0, environment, k, track_id, EventType.MOVE, pos, position, d))
                moves += 1
                changes += 1
            else:
                pending.append(FakeEvent(0, environment, k, track_id, EventType.NONE, pos, position, 0.0))
            present = True
            position = pos
        tracks.append(
            FakeTrack(
                track_id,
                label,
                created,
                volatility,
                volatility,
                moves,
                changes,
                Status.PRESENT if present else Status.ABSENT,
                position,
                last_seen,
            )
        )
    pending.sort(key=lambda e: (e.session, e.track_id or ""))
    for e in pending:
        e.id = next_id
        next_id += 1
        events.append(e)
    for s in store.sessions_by_env[environment]:
        s.observations = sum(counts[s.index].values())


LAB = {
    "T0001": (
        "robot dog",
        0.45,
        {
            1: (0, 0, 0),
            2: (0, 0, 0),
            3: (0, 0, 0),
            4: (0, 0, 0),
            5: (0, 0, 0),
            6: (2, 1, 0),
            7: (2, 1, 0),
            8: (2, 1, 0),
            9: (3, 3, 0),
            10: (3, 3, 0),
        },
    ),
    "T0002": (
        "scissors",
        0.8,
        {3: (1, 1, 1), 4: (1, 1, 1), 5: (2, 2, 1), 6: (2, 2, 1), 7: "gone", 8: (1, 2, 1), 9: (1, 2, 1), 10: (1, 2, 1)},
    ),
    "T0003": (
        "brown basket",
        0.9,
        {
            1: (5, 0, 0),
            2: (5, 0, 0),
            3: (6, 0, 0),
            4: (6, 0, 0),
            5: (5, 1, 0),
            6: (4, 1, 0),
            7: (4, 1, 0),
            8: (4, 3, 0),
            9: (4, 3, 0),
            10: (4, 3, 0),
        },
    ),
    "T0004": (
        "vacuum cleaner",
        0.5,
        {1: (7, 7, 0), 2: (7, 7, 0), 3: (7, 7, 0), 4: (7, 7, 0), 5: (7, 7, 0), 6: (7, 7, 0), 7: (7, 7, 0), 8: "gone"},
    ),
    "T0005": (
        "green chair",
        0.55,
        {
            1: (2, 5, 0),
            2: (2, 5, 0),
            3: (2, 5, 0),
            4: (2, 5, 0),
            5: "gone",
            9: (2.95, 0.89, 0.25),
            10: (2.95, 0.89, 0.25),
        },
    ),
    "T0006": ("fridge", 0.02, {k: (9, 9, 0.9) for k in range(1, 11)}),
    "T0007": (
        "blue tote bag",
        0.7,
        {
            2: (1, 7, 0),
            3: (1, 7, 0),
            4: (3, 7, 0),
            5: (3, 7, 0),
            6: "gone",
            7: (0, 6, 0),
            8: (0, 6, 0),
            9: (0, 6, 0),
            10: (0, 6, 0),
        },
    ),
    "T0008": (
        "white board",
        0.3,
        {
            1: (8, 0, 1),
            2: (8, 0, 1),
            3: (8, 0, 1),
            4: (8, 2, 1),
            5: (8, 2, 1),
            6: (8, 2, 1),
            7: (8, 4, 1),
            8: (8, 4, 1),
            9: (8, 4, 1),
            10: (8, 4, 1),
        },
    ),
    "T0009": ("printer", 0.03, {k: (-1.75, 0.28, 0.5) for k in range(1, 11)}),
    "T0010": ("white chair", 0.5, {k: (6, 6, 0) for k in range(1, 11)}),
}
"""A ten-object, ten-session lab with the taxonomy's facts: the scissors first appear in S3; the robot dog moves
in S6 and S9; the brown basket moves most (4 times); the vacuum is gone from S8; the green chair comes back in
S9; the fridge is the most stable and stays in place; the white board last moved in S7."""

PARKING_CARS = {1: 12, 2: 30, 3: 25, 4: 8, 5: 40, 6: 22}
"""Cars per session in the parking lot: busiest S5, quietest S4."""


def lab_store(with_parking: bool = False) -> FakeStore:
    store = FakeStore()
    add_environment(store, "lab", 10, LAB)
    if with_parking:
        script: dict[str, tuple[str, float, dict[int, Any]]] = {}
        n = 0
        for k, cars in PARKING_CARS.items():
            for i in range(cars):
                n += 1
                seen: dict[int, Any] = {k: (float(i), 0.0, 0.0)}
                if k < 6:
                    seen[k + 1] = "gone"
                script[f"P{n:04d}"] = ("car", 0.9, seen)
        weekdays = {1: "Mon", 2: "Tue", 3: "Wed", 4: "Sun", 5: "Fri", 6: "Sat"}
        add_environment(store, "parking", 6, script, {k: {"weekday": d} for k, d in weekdays.items()})
    return store
