"""Pure query functions over memory records (Live, Delta, Meta): no I/O, no models, no store.

Records are duck-typed: anything with the attributes of `ltmem.models.Event`, a track record (track_id, label,
volatility, move_count, change_count, status, position, hypotheses, last_seen_session) or a session record.
Positions are metres in the environment's world frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from ..models import STATE_CHANGES, EventType, Vec3

# Re-exported: the query side names labels through here, with the one key of ltmem.memory.labels.
from .labels import label_key as label_key
from .labels import normalise as normalise
from .labels import singular as singular
from .labels import squash as squash
from .volatility import stability as stability

PLACING_EVENTS = (EventType.APPEAR, EventType.REAPPEAR, EventType.MOVE)


class EventLike(Protocol):
    @property
    def session(self) -> int: ...
    @property
    def type(self) -> EventType: ...
    @property
    def position(self) -> Sequence[float] | None: ...
    @property
    def previous_position(self) -> Sequence[float] | None: ...


class TrackLike(Protocol):
    @property
    def track_id(self) -> str: ...
    @property
    def label(self) -> str: ...
    @property
    def volatility(self) -> float: ...
    @property
    def move_count(self) -> int: ...
    @property
    def change_count(self) -> int: ...


# ---------------------------------------------------------------------------------------------
# Numbers and classes
# ---------------------------------------------------------------------------------------------


def rounded(position: Sequence[float] | None, digits: int = 2) -> list[float] | None:
    """A position rounded for answers (centimetres by default); None stays None."""
    if position is None:
        return None
    return [round(float(v), digits) + 0.0 for v in position]


def distance_m(a: Sequence[float], b: Sequence[float]) -> float:
    return math.sqrt(sum((float(x) - float(y)) ** 2 for x, y in zip(a, b, strict=True)))


CHI3_MEDIAN = 1.5382
"""Median norm of a 3-D standard normal vector: turns a median displacement into a per-axis deviation."""


def environment_sigma_m(residual_lists: Iterable[Sequence[float]], min_tracks: int = 3) -> float | None:
    """The per-axis position noise typical of an environment: the median of its tracks' own estimates (tracks
    with two unchanged sessions or more). The prior of a track with little history of its own; None until
    `min_tracks` tracks have one (the paper's band is the prior then)."""
    own = sorted(sorted(r)[(len(r) - 1) // 2] / CHI3_MEDIAN for r in residual_lists if len(r) >= 2)
    return own[(len(own) - 1) // 2] if len(own) >= min_tracks else None


def best_position(position: Sequence[float] | None, hypotheses: Sequence[Any] | None) -> Sequence[float] | None:
    """The highest-confidence hypothesis answers present-state queries; else the committed position."""
    if hypotheses:
        return max(hypotheses, key=lambda h: h.confidence).position  # type: ignore[no-any-return]
    return position


# ---------------------------------------------------------------------------------------------
# Delta memory: one track's events
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StateAt:
    session: int
    present: bool
    position: Vec3 | None
    """Last known position (also when absent: where it was last seen)."""
    event: EventType | None
    """This track's event in exactly this session, if any."""
    existed: bool
    """The track had appeared at or before this session."""


def _vec(p: Sequence[float] | None) -> Vec3 | None:
    return None if p is None else (float(p[0]), float(p[1]), float(p[2]))


def replay(events: Iterable[EventLike], sessions: Sequence[int]) -> list[StateAt]:
    """The track's state at each of `sessions` (ascending), replaying its Delta log in order."""
    ordered = sorted(events, key=lambda e: e.session)
    out: list[StateAt] = []
    present = existed = False
    position: Vec3 | None = None
    i = 0
    for k in sessions:
        event_here: EventType | None = None
        while i < len(ordered) and ordered[i].session <= k:
            e = ordered[i]
            i += 1
            if e.type in PLACING_EVENTS:
                present = existed = True
                position = _vec(e.position) or position
            elif e.type is EventType.DISAPPEAR:
                present = False
                position = position or _vec(e.previous_position) or _vec(e.position)
            elif e.type is EventType.NONE and present:
                position = _vec(e.position) or position
            if e.session == k and e.type is not EventType.ALIGNMENT_FAILURE:
                if event_here is None or event_here is EventType.NONE:
                    event_here = e.type
        out.append(StateAt(k, present, position, event_here, existed))
    return out


def state_at(events: Iterable[EventLike], session: int) -> StateAt:
    return replay(events, [session])[0]


def changes_between(events: Iterable[EventLike], after: int, upto: int) -> dict[EventType, list[Any]]:
    """State changes in sessions `after` < k <= `upto`, grouped by type (types in ltmem.models.STATE_CHANGES order,
    events by session then log order); types without events are left out."""
    picked = [e for e in events if e.type in STATE_CHANGES and after < e.session <= upto]
    out: dict[EventType, list[Any]] = {}
    for kind in STATE_CHANGES:
        group = sorted((e for e in picked if e.type is kind), key=lambda e: e.session)
        if group:
            out[kind] = group
    return out


def disappearances(events: Iterable[EventLike]) -> tuple[list[int], list[int]]:
    """The sessions in which a track went missing (DISAPPEAR) and came back (REAPPEAR), ascending."""
    ordered = list(events)
    gone = sorted({e.session for e in ordered if e.type is EventType.DISAPPEAR})
    back = sorted({e.session for e in ordered if e.type is EventType.REAPPEAR})
    return gone, back


def presence_over(events: Iterable[EventLike], sessions: Sequence[int]) -> tuple[list[int], list[int]]:
    """Of `sessions` (ascending), those in which the track was present and those in which it was not."""
    states = replay(events, sessions)
    return [s.session for s in states if s.present], [s.session for s in states if not s.present]


# ---------------------------------------------------------------------------------------------
# Meta memory
# ---------------------------------------------------------------------------------------------


def rank_tracks(
    tracks: Iterable[TrackLike], *, by: str = "volatility", most: bool = True, label: str | None = None
) -> list[Any]:
    """Tracks ordered by `by` ("volatility", "moves" or "changes"), largest first when `most`; ties are broken
    by the other two keys (in the same direction) and then by track id."""
    keys = {
        "volatility": lambda t: (t.volatility, t.move_count, t.change_count),
        "moves": lambda t: (t.move_count, t.change_count, t.volatility),
        "changes": lambda t: (t.change_count, t.move_count, t.volatility),
    }
    if by not in keys:
        raise ValueError(f"unknown rank key {by!r}")
    key = keys[by]
    pool = [t for t in tracks if label is None or label_key(t.label) == label_key(label)]
    sign = -1 if most else 1
    return sorted(pool, key=lambda t: (*(sign * v for v in key(t)), t.track_id))


def tied_leaders(ranked: Sequence[Any], key: Callable[[Any], Any]) -> list[Any]:
    """The head of a ranking that shares the leader's `key` (the leader first): a ranking's ties."""
    if not ranked:
        return []
    top = key(ranked[0])
    return [r for r in ranked if key(r) == top]


def fewest_moves(tracks: Iterable[TrackLike]) -> tuple[int | None, list[Any]]:
    """The fewest moves any track made and every track that made that many, by track id."""
    pool = sorted(tracks, key=lambda t: (t.move_count, t.track_id))
    if not pool:
        return None, []
    return pool[0].move_count, [t for t in pool if t.move_count == pool[0].move_count]


def session_leaders(totals: Mapping[int, int], *, most: bool) -> list[int]:
    """Every session with the most (or fewest) observations, earliest first: the busiest or quietest and its ties."""
    if not totals:
        return []
    best = max(totals.values()) if most else min(totals.values())
    return sorted(s for s, n in totals.items() if n == best)


def session_totals(label_counts: Mapping[int, Mapping[str, int]], label: str | None = None) -> dict[int, int]:
    """Observations per session: of one label (equal label keys) or of every label."""
    out: dict[int, int] = {}
    key = label_key(label) if label else None
    for session, counts in label_counts.items():
        if key is None:
            out[session] = sum(counts.values())
        else:
            out[session] = sum(n for lab, n in counts.items() if label_key(lab) == key)
    return out


def busiest(totals: Mapping[int, int]) -> int | None:
    """The session with the most observations (earliest on ties)."""
    return min(totals, key=lambda s: (-totals[s], s)) if totals else None


def quietest(totals: Mapping[int, int]) -> int | None:
    """The session with the fewest observations (earliest on ties)."""
    return min(totals, key=lambda s: (totals[s], s)) if totals else None


# ---------------------------------------------------------------------------------------------
# Naming objects
# ---------------------------------------------------------------------------------------------


def nearest(position: Sequence[float], others: Iterable[Any], where: Callable[[Any], Sequence[float] | None]) -> Any:
    """The record of `others` whose position (`where`) is closest to `position`; None when none is placed."""
    best, best_d = None, math.inf
    for other in others:
        p = where(other)
        if p is None:
            continue
        d = distance_m(position, p)
        if d < best_d:
            best, best_d = other, d
    return best
