"""The query tools: typed functions over a `Memory` (resolve the object, call the core query, return the model).

Each function's first parameter is the memory; the rest are the tool's inputs (their type hints are the input
schema, the docstring's first paragraph the description) and the return annotation is the output schema.
Errors are raised (NotFoundError, AmbiguousError, InputError) with a message saying what exists.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field

from ..config import Config
from ..errors import InputError
from ..memory import queries as q
from ..memory.policy import tolerance_m
from ..models import (
    EventPage,
    EventType,
    EventView,
    FindResult,
    HypothesisView,
    IntegrityView,
    LiveResult,
    MemorySummary,
    ObjectCandidate,
    ObjectState,
    SessionComparison,
    SessionCounts,
    SessionList,
    SessionState,
    SessionStats,
    SessionView,
    Status,
    TrajectoryPoint,
    TrajectoryResult,
    VolatilityEntry,
    VolatilityRank,
)
from .memory import Memory

ObjectRef = Annotated[str, Field(description="track id or description, e.g. 'robot dog'", max_length=200)]
OptionalObject = Annotated[str | None, Field(description="track id or description; omit for all", max_length=200)]
Environment = Annotated[str | None, Field(description="environment; omit when there is one", max_length=200)]
SessionIndex = Annotated[int, Field(ge=1, description="session index (1-based)")]
OptionalSession = Annotated[int | None, Field(ge=1, description="session index (1-based)")]
Cursor = Annotated[str | None, Field(description="next_cursor of the previous page", max_length=100)]
PageLimit = Annotated[int, Field(ge=1, le=500, description="items per page")]
IncludePerception = Annotated[
    bool, Field(description="keep the perception block of session metadata (alignment, embedder; large)")
]
PERCEPTION_KEY = "perception"
"""The session-metadata key that `ltmem perceive` writes its alignment and embedder details under."""


def event_id(event: Any) -> int:
    """An event's position in the Delta log."""
    return int(event.id)


def _r(value: float | None, digits: int = 3) -> float | None:
    return None if value is None else round(float(value), digits) + 0.0


def _state(config: Config, track: Any, counts: bool = True) -> ObjectState:
    """`counts`: with the last session seen and the move and change counts (one object's state; a page of all
    objects leaves them out, as volatility_rank ranks by them)."""
    hyps = getattr(track, "hypotheses", None) or []
    views = [HypothesisView(position=q.rounded(h.position) or [], confidence=round(h.confidence, 3)) for h in hyps]
    return ObjectState(
        track_id=track.track_id,
        label=track.label,
        status=Status(track.status),
        position=q.rounded(q.best_position(track.position, hyps)),
        hypotheses=views if len(views) > 1 else None,
        last_seen_session=track.last_seen_session if counts else None,
        volatility=round(track.volatility, 3),
        stability=q.stability(track.volatility, config.volatility),
        move_count=track.move_count if counts else None,
        change_count=track.change_count if counts else None,
    )


def _entry(config: Config, track: Any) -> VolatilityEntry:
    return VolatilityEntry(
        track_id=track.track_id,
        label=track.label,
        volatility=round(track.volatility, 3),
        move_count=track.move_count,
        change_count=track.change_count,
        stability=q.stability(track.volatility, config.volatility),
        first_session=getattr(track, "created_session", None),
    )


def _offset(cursor: str | None, prefix: str) -> int:
    if cursor is None:
        return 0
    if not cursor.startswith(prefix) or not cursor[len(prefix) :].isdigit():
        raise InputError(f"invalid cursor {cursor!r}: pass the next_cursor of the previous page", field="cursor")
    return int(cursor[len(prefix) :])


def get_live(
    memory: Memory,
    object: OptionalObject = None,
    environment: Environment = None,
    as_of_session: OptionalSession = None,
    limit: Annotated[int, Field(ge=1, le=500, description="objects per page (all objects)")] = 50,
    cursor: Cursor = None,
) -> LiveResult:
    """Current state of one object (status, position, hypotheses, volatility, last session seen, move and
    change counts) or a page of all (without the counts: volatility_rank ranks by them); `as_of_session`: the
    state at that session."""
    snap = memory.snapshot(environment)
    last = snap.last_session or 0
    if as_of_session is not None:
        memory.check_session(snap, as_of_session, "as_of_session")
    tracks = [memory.resolve(snap, object)] if object is not None else snap.tracks
    start = _offset(cursor, "o:") if object is None else 0
    page = tracks[start : start + limit]
    next_cursor = f"o:{start + limit}" if start + limit < len(tracks) else None
    if as_of_session is None or as_of_session == last:
        objects = [_state(snap.config, t, counts=object is not None) for t in page]
        return LiveResult(environment=snap.environment, as_of_session=last, objects=objects, next_cursor=next_cursor)
    per_track: dict[str, list[Any]] = {}
    for t in page:  # one indexed query per track of the page: cheaper than the whole log up to the session
        per_track[t.track_id] = memory.store.events(snap.environment, track_id=t.track_id, session_to=as_of_session)
    objects = []
    for t in page:
        st = q.state_at(per_track.get(t.track_id, []), as_of_session)
        if not st.existed:
            continue
        objects.append(
            ObjectState(
                track_id=t.track_id,
                label=t.label,
                status=Status.PRESENT if st.present else Status.ABSENT,
                position=q.rounded(st.position),
                volatility=round(t.volatility, 3),
                stability=q.stability(t.volatility, snap.config.volatility),
            )
        )
    return LiveResult(
        environment=snap.environment, as_of_session=as_of_session, objects=objects, next_cursor=next_cursor
    )


def list_events(
    memory: Memory,
    object: OptionalObject = None,
    types: Annotated[list[EventType] | None, Field(description="event types to keep")] = None,
    session_from: OptionalSession = None,
    session_to: OptionalSession = None,
    environment: Environment = None,
    limit: Annotated[int, Field(ge=1, le=500, description="events per page")] = 50,
    cursor: Cursor = None,
    include_none: Annotated[bool, Field(description="also the NONE events (an object seen unchanged)")] = False,
    order: Annotated[Literal["oldest", "newest"], Field(description="oldest first, or newest first")] = "oldest",
) -> EventPage:
    """Delta memory: events (APPEAR, DISAPPEAR, MOVE, REAPPEAR, ALIGNMENT_FAILURE; NONE only with
    `include_none` or in `types`), oldest first (or newest: `order`, e.g. with `limit` 1 for the latest move);
    pass `next_cursor` back as `cursor` for the next page."""
    snap = memory.snapshot(environment)
    track = memory.resolve(snap, object) if object is not None else None
    after = _offset(cursor, "e:") if cursor is not None else None
    if not types and not include_none:
        # NONE is one event per object per session: most of the log, and no change at all
        types = [t for t in EventType if t is not EventType.NONE]
    events = memory.store.events(
        snap.environment,
        track_id=track.track_id if track is not None else None,
        types=list(types) if types else None,
        session_from=session_from,
        session_to=session_to,
        after_id=after,
        limit=limit + 1,
        newest_first=order == "newest",
    )
    more = len(events) > limit
    events = events[:limit]
    views = [
        EventView(
            id=event_id(e),
            session=e.session,
            type=e.type,
            # one object's page names it once, in the page (tokens: agents pay per repeated field)
            track_id=None if track is not None else e.track_id,
            label=None if track is not None or e.track_id not in snap.by_id else snap.by_id[e.track_id].label,
            position=q.rounded(e.position),
            previous_position=q.rounded(e.previous_position),
            displacement_m=_r(e.displacement_m),
        )
        for e in events
    ]
    next_cursor = f"e:{event_id(events[-1])}" if more and events else None
    return EventPage(
        environment=snap.environment,
        track_id=track.track_id if track is not None else None,
        label=track.label if track is not None else None,
        events=views,
        next_cursor=next_cursor,
    )


def get_trajectory(
    memory: Memory, object: ObjectRef, environment: Environment = None, limit: PageLimit = 50, cursor: Cursor = None
) -> TrajectoryResult:
    """Where one object was across all sessions: per session whether present, its position and its event;
    `total` points in all, paged (`next_cursor`)."""
    snap = memory.snapshot(environment)
    track = memory.resolve(snap, object)
    start = _offset(cursor, "p:")
    page = snap.session_indices[start : start + limit]
    events = memory.store.events(snap.environment, track_id=track.track_id, session_to=page[-1] if page else None)
    points = [
        TrajectoryPoint(
            session=st.session,
            present=st.present,
            position=q.rounded(st.position) if st.present else None,
            event=st.event,
        )
        for st in q.replay(events, page)
    ]
    return TrajectoryResult(
        environment=snap.environment,
        track_id=track.track_id,
        label=track.label,
        points=points,
        total=len(snap.session_indices),
        next_cursor=_next(start, limit, len(snap.session_indices)),
    )


def volatility_rank(
    memory: Memory,
    top_n: Annotated[int, Field(ge=1, le=500)] = 10,
    order: Literal["most", "least"] = "most",
    label: Annotated[str | None, Field(description="only tracks with this label", max_length=200)] = None,
    environment: Environment = None,
    by: Annotated[Literal["volatility", "moves", "changes"], Field(description="rank key")] = "volatility",
    status: Annotated[Status | None, Field(description="only tracks with this current status")] = None,
) -> VolatilityRank:
    """Meta memory: objects ranked by volatility (0 never moves, 1 moves every visit), move count or change
    count, with a stability class (static / semi-static / volatile)."""
    snap = memory.snapshot(environment)
    if label is not None:
        memory.check_label(snap, label)
    ranked = memory.ranked(snap, by, order == "most")
    if status is not None or label is not None:
        key = q.label_key(label) if label is not None else None
        ranked = [
            t
            for t in ranked
            if (status is None or Status(t.status) is status) and (key is None or q.label_key(t.label) == key)
        ]
    return VolatilityRank(
        environment=snap.environment, by=by, order=order, tracks=[_entry(snap.config, t) for t in ranked[:top_n]]
    )


def compare_sessions(
    memory: Memory,
    object: ObjectRef,
    session_a: SessionIndex,
    session_b: SessionIndex,
    environment: Environment = None,
) -> SessionComparison:
    """Was the object in the same place in two sessions: both states, their distance and the track's
    volatility-conditioned tolerance."""
    snap = memory.snapshot(environment)
    memory.check_session(snap, session_a, "session_a")
    memory.check_session(snap, session_b, "session_b")
    track = memory.resolve(snap, object)
    events = memory.store.events(snap.environment, track_id=track.track_id)
    a, b = q.state_at(events, session_a), q.state_at(events, session_b)
    tolerance = tolerance_m(snap.config, track.volatility, track.residuals_m, snap.environment_sigma_m())
    distance = None
    if a.present and b.present and a.position is not None and b.position is not None:
        distance = q.distance_m(a.position, b.position)
    return SessionComparison(
        environment=snap.environment,
        track_id=track.track_id,
        label=track.label,
        session_a=_session_state(a),
        session_b=_session_state(b),
        same_location=distance is not None and distance <= tolerance,
        distance_m=_r(distance),
        tolerance_m=round(tolerance, 3),
    )


def _session_state(st: q.StateAt) -> SessionState:
    return SessionState(session=st.session, present=st.present, position=q.rounded(st.position) if st.present else None)


def find_objects(
    memory: Memory,
    query: Annotated[
        str, Field(min_length=1, max_length=300, description="e.g. 'the green chair', 'chair near the printer'")
    ],
    top_k: Annotated[int, Field(ge=1, le=50)] = 5,
    environment: Environment = None,
) -> FindResult:
    """Resolve a description to candidate objects with scores in [0, 1] (semantic label match; "X near Y"
    ranks X by distance to Y)."""
    snap = memory.snapshot(environment)
    candidates = [
        ObjectCandidate(
            track_id=t.track_id,
            label=t.label,
            score=round(score, 3),
            status=Status(t.status),
            position=q.rounded(q.best_position(t.position, getattr(t, "hypotheses", None))),
        )
        for t, score in memory.find(snap, query, top_k)
    ]
    return FindResult(environment=snap.environment, query=query, candidates=candidates)


def session_stats(
    memory: Memory,
    label: Annotated[str | None, Field(description="count only this label", max_length=200)] = None,
    environment: Environment = None,
    top_labels: Annotated[int, Field(ge=1, le=1000, description="labels listed per session, most seen first")] = 20,
    limit: PageLimit = 50,
    cursor: Cursor = None,
    include_perception: IncludePerception = False,
) -> SessionStats:
    """Meta memory: per-session observation counts per label with each session's metadata (occupancy over
    time, e.g. parked cars), plus the busiest and quietest session and their ties over all sessions; `total`
    counts every label; sessions paged (`next_cursor`)."""
    snap = memory.snapshot(environment)
    if label:
        memory.check_label(snap, label)
    counts = memory.label_counts(snap)
    totals = q.session_totals(counts, label)
    key = q.label_key(label) if label else None
    rows = []
    start = _offset(cursor, "p:")
    for s in snap.sessions[start : start + limit]:
        per = counts.get(s.index, {})
        if key is not None:
            per = {lab: n for lab, n in per.items() if q.label_key(lab) == key}
        rows.append(
            SessionCounts(
                session=s.index,
                id=s.id,
                recorded_at=s.recorded_at,
                metadata=_metadata(s.metadata, include_perception),
                held=s.held,
                integrity=IntegrityView.of(s.integrity),
                total=totals.get(s.index, 0),
                counts=dict(sorted(per.items(), key=lambda kv: (-kv[1], kv[0]))[:top_labels]),
            )
        )
    usable = {s.index: totals.get(s.index, 0) for s in snap.sessions if not s.held}
    busiest, quietest = q.session_leaders(usable, most=True), q.session_leaders(usable, most=False)
    return SessionStats(
        environment=snap.environment,
        label=label,
        sessions=rows,
        busiest_session=busiest[0] if busiest else None,
        busiest_ties=busiest[1:] or None,
        quietest_session=quietest[0] if quietest else None,
        quietest_ties=quietest[1:] or None,
        total_sessions=len(snap.sessions),
        next_cursor=_next(start, limit, len(snap.sessions)),
    )


def list_sessions(
    memory: Memory,
    environment: Environment = None,
    limit: PageLimit = 50,
    cursor: Cursor = None,
    include_perception: IncludePerception = False,
) -> SessionList:
    """The sessions (visits) of an environment: index, id, time, metadata, whether held, observations;
    `total` sessions in all, paged (`next_cursor`)."""
    snap = memory.snapshot(environment)
    start = _offset(cursor, "p:")
    return SessionList(
        environment=snap.environment,
        sessions=[
            SessionView(
                index=s.index,
                id=s.id,
                recorded_at=s.recorded_at,
                metadata=_metadata(s.metadata, include_perception),
                held=s.held,
                integrity=IntegrityView.of(s.integrity),
                observations=s.observations,
            )
            for s in snap.sessions[start : start + limit]
        ],
        total=len(snap.sessions),
        next_cursor=_next(start, limit, len(snap.sessions)),
    )


def _metadata(metadata: dict[str, Any] | None, include_perception: bool) -> dict[str, Any] | None:
    """A session's metadata without the perception block (frames, poses, matrices) unless asked for it."""
    if not metadata:
        return None
    kept = metadata if include_perception else {k: v for k, v in metadata.items() if k != PERCEPTION_KEY}
    return kept or None


def _next(start: int, limit: int, total: int) -> str | None:
    return f"p:{start + limit}" if start + limit < total else None


def memory_summary(memory: Memory, environment: Environment = None) -> MemorySummary:
    """Overview of one environment: environments, sessions, tracks per status and label, event counts,
    the most volatile and the most stable objects."""
    snap = memory.snapshot(environment)
    if snap._summary is None:
        status_counts: dict[str, int] = {}
        labels: dict[str, int] = {}
        for t in snap.tracks:
            status_counts[str(Status(t.status))] = status_counts.get(str(Status(t.status)), 0) + 1
            labels[t.label] = labels.get(t.label, 0) + 1
        snap._summary = {
            "status_counts": status_counts,
            "labels": dict(sorted(labels.items(), key=lambda kv: (-kv[1], kv[0]))[:50]),
            "most_volatile": [_entry(snap.config, t) for t in memory.ranked(snap, "volatility", True)[:3]],
            "most_stable": [_entry(snap.config, t) for t in memory.ranked(snap, "volatility", False)[:3]],
        }
    held = [s.index for s in snap.sessions if s.held]
    return MemorySummary(
        environment=snap.environment,
        environments=memory.store.environments(),
        sessions=len(snap.sessions),
        first_session=snap.sessions[0].index if snap.sessions else None,
        last_session=snap.last_session,
        held_sessions=held or None,
        tracks=len(snap.tracks),
        event_counts=memory.event_counts(snap),
        **snap._summary,
    )
