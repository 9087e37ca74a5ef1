"""Typed answers per query type, computed from memory (never from an LLM): the models of `ltmem.models`
(`ANSWER_MODELS`, one per type) that `ltmem ask --json`, `answer_query` and the evaluation share.

The composer calls the query tools' functions (`ltmem.tools.queries`) directly, on typed results, and keeps
each call and its compact JSON (what an agent would have read: `ltmem ask` counts its tokens). A description
that fits several tracks is answered for each of them, unless a narrowing phrase picks some (`narrow`,
`ltmem.memory.candidates`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any

from pydantic import Field

from ..errors import InputError, NotFoundError
from ..memory import queries as q
from ..memory.candidates import Narrowing, narrowed, nearest_static, parse_narrowing, position
from ..models import (
    ANSWER_MODELS,
    ASK_TYPES,
    PER_OBJECT_TYPES,
    STATE_CHANGES,
    AskToolCall,
    AskType,
    BoolValue,
    ChangeView,
    CountValue,
    DisappearanceValue,
    EventAtValue,
    EventType,
    EventView,
    IntegrityStatus,
    InventoryItem,
    InventoryValue,
    LeaderValue,
    LocationValue,
    MissingItem,
    MissingSetValue,
    ObjectRefView,
    PositionRow,
    PresenceValue,
    QueryAnswer,
    SessionDiffValue,
    SessionPick,
    SessionsValue,
    SessionValue,
    Stability,
    StableSetValue,
    Status,
    TrajectoryValue,
    _Body,
)
from . import queries as tq
from .memory import Memory, Snapshot

SESSIONS_NEEDED = {
    "event_at": 1,
    "moved_at": 1,
    "present_at": 1,
    "reappeared_at": 1,
    "stayed_at": 1,
    "same_location": 2,
    "present_during": 2,
    "session_diff": 1,
}
"""Types that need session numbers, and how many at least."""
MAX_SESSIONS = {**SESSIONS_NEEDED, "current_location": 1, "inventory": 1, "session_diff": 2, "sessions": 1}
"""How many session numbers a type takes at most (the others take none)."""
NEEDS_OBJECT = PER_OBJECT_TYPES
COUNTS_A_LABEL = frozenset({"inventory"})
"""Aggregate types that take an object as a filter: the label counted."""
INVENTORY_LISTED = 50
"""An inventory lists this many objects at most (its `count` counts all)."""
RANKED = 3
"""A ranking answer reads this many leaders first, and more while they may still tie (up to MAX_RANKED)."""
MAX_RANKED = 500

Handler = Callable[["Composer", Any, list[int]], tuple[_Body, str]]


def _name(label: str) -> str:
    return label if label[:1].isupper() else f"the {label}"


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


def _fmt(p: Sequence[float] | None) -> str:
    return "unknown" if p is None else "(" + ", ".join(f"{v:.2f}" for v in p) + ")"


def _yes(value: bool) -> str:
    return "Yes" if value else "No"


def _session_names(ks: Sequence[int]) -> str:
    return ", ".join(f"S{k}" for k in ks) if ks else "none"


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _joined(names: Sequence[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


@dataclass
class Composer:
    """Answers one typed query from the query functions; records every call and its result."""

    memory: Memory
    environment: str | None = None
    calls: list[AskToolCall] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    """The compact JSON of every tool result read, in order."""

    def call(self, fn: Callable[..., Any], **args: Any) -> Any:
        args = {k: v for k, v in args.items() if v is not None}
        if self.environment is not None:
            args.setdefault("environment", self.environment)
        self.calls.append(AskToolCall(name=fn.__name__, args=args))
        result = fn(self.memory, **args)
        self.outputs.append(result.model_dump_json(exclude_none=True))
        return result

    def answer(
        self, qtype: str, obj: str | None = None, sessions: Sequence[int] = (), narrow: str | None = None
    ) -> QueryAnswer:
        """The typed answer; raises InputError when the object or sessions are missing or too many."""
        if qtype not in ASK_TYPES:
            raise InputError(f"unknown query type {qtype!r}; types: {', '.join(ASK_TYPES)}", field="type")
        model = ANSWER_MODELS[qtype]
        if qtype in NEEDS_OBJECT and not obj:
            raise InputError(f"a {qtype} question needs an object (which object?)", field="object")
        need, most = SESSIONS_NEEDED.get(qtype, 0), MAX_SESSIONS.get(qtype, 0)
        if len(sessions) < need:
            raise InputError(f"a {qtype} question needs {need} session number(s)", field="sessions")
        if len(sessions) > most:
            raise InputError(f"a {qtype} question takes at most {most} session number(s)", field="sessions")
        snap = self.memory.snapshot(self.environment)
        for k in sessions:
            self.memory.check_session(snap, k)
        handler: Handler = getattr(type(self), f"_{qtype}")
        if qtype not in NEEDS_OBJECT:
            # an inventory may count one label ("How many cars ...?"); the other aggregate types take no object
            body, text = handler(self, obj if qtype in COUNTS_A_LABEL else None, list(sessions))
            return model(type=qtype, answer=body, text=text)
        assert obj is not None
        return self._per_object(model, handler, snap, obj, list(sessions), parse_narrowing(narrow))

    # -- several candidates -------------------------------------------------------------------

    def _per_object(
        self,
        model: type[QueryAnswer],
        handler: Handler,
        snap: Snapshot,
        obj: str,
        sessions: list[int],
        narrow: Narrowing | None,
    ) -> QueryAnswer:
        qtype = model.model_fields["type"].default
        tracks = self.memory.candidates(snap, obj)
        if len(tracks) == 1:
            body, text = handler(self, tracks[0], sessions)
            return model(type=qtype, answer=body, text=text)
        picked = self._narrowed(snap, tracks, narrow) if narrow else tracks
        if not picked:
            phrase = narrow.phrase if narrow else ""
            raise NotFoundError(f"none of the {len(tracks)} objects that '{obj}' fits is '{phrase}'")
        narrowed = len(picked) < len(tracks)
        listed = {t.track_id: self._candidate(snap, t, chosen=narrowed and t in picked) for t in tracks}
        answers = []
        for t in picked:
            body, text = handler(self, t, sessions)
            answers.append(body)
            listed[t.track_id].update(answer=body, text=text)
        by = narrow.phrase if narrow and narrowed else None
        if len(picked) == 1:
            others = ", ".join(k for k in listed if k != picked[0].track_id)
            text = f"{listed[picked[0].track_id]['text'].rstrip('.')} ({picked[0].track_id}; the others: {others})."
            return model(type=qtype, answer=answers[0], text=text, candidates=list(listed.values()), narrowed_by=by)
        head = f"'{obj}' fits {_plural(len(tracks), 'object')}" + (f", {len(picked)} of them {by}" if by else "")
        parts = [
            f"{c['track_id']}" + (f" (near the {c['near']})" if c["near"] else "") + f": {c['text']}"
            for c in listed.values()
            if "text" in c
        ]
        same = all(b == answers[0] for b in answers)
        return model(
            type=qtype,
            answer=answers[0] if same else None,
            text=head + ". " + " ".join(parts),
            candidates=list(listed.values()),
            narrowed_by=by,
        )

    def _narrowed(self, snap: Snapshot, tracks: list[Any], narrow: Narrowing) -> list[Any]:
        anchors = [a for a in self.memory.candidates(snap, narrow.anchor or "")] if narrow.kind == "near" else []
        picked = narrowed(tracks, narrow, [a for a in anchors if a not in tracks])
        if narrow.kind == "near" and not picked:
            raise NotFoundError(f"'{narrow.anchor}' has no known position to be near")
        return picked

    def _candidate(self, snap: Snapshot, track: Any, chosen: bool) -> dict[str, Any]:
        """A `Candidate` (as its fields: the answer model validates it into its own body type)."""

        def is_static(t: Any) -> bool:
            stable = q.stability(t.volatility, snap.config.volatility) is Stability.STATIC
            return Status(t.status) is Status.PRESENT and stable

        return {
            "track_id": track.track_id,
            "label": track.label,
            "position": q.rounded(position(track)),
            "near": nearest_static(track, snap.tracks, is_static),
            "chosen": chosen,
        }

    # -- reads ----------------------------------------------------------------------------------

    def _live(self, track: Any, session: int | None = None) -> Any:
        res = self.call(tq.get_live, object=track.track_id, as_of_session=session)
        return res.objects[0] if res.objects else None

    def _events(
        self, track: Any, types: Sequence[EventType] | None = None, session: int | None = None, none: bool = False
    ) -> list[EventView]:
        res = self.call(
            tq.list_events,
            object=track.track_id,
            types=list(types) if types else None,
            session_from=session,
            session_to=session,
            include_none=none or None,
            limit=500,
        )
        return list(res.events)

    def _first_session(self) -> int:
        res = self.call(tq.list_sessions, limit=1)
        return res.sessions[0].index if res.sessions else 1

    # -- Delta ------------------------------------------------------------------------------------

    def _first_appearance(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        session = min((e.session for e in self._events(t, [EventType.APPEAR])), default=None)
        verb = f"first appeared in Session {session}" if session else "never appeared"
        return SessionValue(session=session), f"{_cap(_name(t.label))} {verb}."

    def _last_move(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        res = self.call(tq.list_events, object=t.track_id, types=[EventType.MOVE], order="newest", limit=1)
        session = max((e.session for e in res.events), default=None)
        verb = f"last moved in Session {session}" if session else "never moved"
        return SessionValue(session=session), f"{_cap(_name(t.label))} {verb}."

    def _event_here(self, t: Any, k: int) -> EventView | None:
        events = [e for e in self._events(t, session=k, none=True) if e.type is not EventType.ALIGNMENT_FAILURE]
        changes = [e for e in events if e.type is not EventType.NONE]
        picked = changes or events
        return picked[0] if picked else None

    def _event_at(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        k, name = s[0], _name(t.label)
        e = self._event_here(t, k)
        if e is None or e.type is EventType.NONE:
            live = self._live(t, k)
            here = live.position if live is not None and live.status is Status.PRESENT else None
            stayed = f"; it stayed at {_fmt(here)}." if here else "."
            return _event_at(k, "NONE", here, here), (f"At Session {k}, nothing changed for {name}{stayed}")
        src, dst = e.previous_position, e.position
        if e.type is EventType.APPEAR:
            src = None
        elif e.type is EventType.DISAPPEAR:
            src, dst = src or dst, None
        verbs = {
            EventType.APPEAR: f"{name} appeared at {_fmt(dst)}",
            EventType.MOVE: f"{name} moved from {_fmt(src)} to {_fmt(dst)}",
            EventType.DISAPPEAR: f"{name} disappeared (last seen at {_fmt(src)})",
            EventType.REAPPEAR: f"{name} reappeared at {_fmt(dst)}",
        }
        body = _event_at(k, e.type.value, src, dst)
        return body, f"At Session {k}, {verbs[e.type]}."

    def _happened(self, t: Any, kind: EventType, k: int) -> bool:
        return any(e.type is kind for e in self._events(t, [kind], session=k))

    def _moved_at(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        moved = self._happened(t, EventType.MOVE, s[0])
        verb = "moved" if moved else "did not move"
        return BoolValue(value=moved), f"{_yes(moved)}: {_name(t.label)} {verb} at Session {s[0]}."

    def _reappeared_at(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        back = self._happened(t, EventType.REAPPEAR, s[0])
        verb = "came back" if back else "did not come back"
        return BoolValue(value=back), f"{_yes(back)}: {_name(t.label)} {verb} at Session {s[0]}."

    def _present_at(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        live = self._live(t, s[0])
        present = live is not None and live.status is Status.PRESENT
        where = f" at {_fmt(live.position)}" if present else ""
        verb = "was there" if present else "was not there"
        return BoolValue(value=present), f"{_yes(present)}: {_name(t.label)} {verb} at Session {s[0]}{where}."

    def _stayed_at(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        e = self._event_here(t, s[0])
        if e is None:  # not seen there: it stayed only if it was still present (outside the session's coverage)
            live = self._live(t, s[0])
            stayed = live is not None and live.status is Status.PRESENT
        else:  # a NONE is a sighting within the motion tolerance
            stayed = e.type is EventType.NONE
        verb = "stayed in place" if stayed else "did not stay in place"
        return BoolValue(value=stayed), f"{_yes(stayed)}: {_name(t.label)} {verb} at Session {s[0]}."

    def _same_location(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        a, b = s[0], s[1]
        res = self.call(tq.compare_sessions, object=t.track_id, session_a=a, session_b=b)
        d = res.distance_m
        detail = f"{d:.2f} m apart, tolerance {res.tolerance_m:.2f} m" if d is not None else "not in both"
        verb = "was" if res.same_location else "was not"
        return BoolValue(value=res.same_location), (
            f"{_yes(res.same_location)}: {_name(t.label)} {verb} in the same location in S{a} and S{b} ({detail})."
        )

    def _trajectory(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        res = self.call(tq.get_trajectory, object=t.track_id, limit=500)
        rows = [PositionRow(session=p.session, present=p.present, position=p.position) for p in res.points]
        parts = [f"S{r.session} {_fmt(r.position) if r.present else 'absent'}" for r in rows]
        return TrajectoryValue(positions=rows), f"{_cap(_name(t.label))}: " + "; ".join(parts) + "."

    def _disappearance(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        events = self._events(t, [EventType.DISAPPEAR, EventType.REAPPEAR])
        gone, back = q.disappearances(events)
        now = t.status == Status.PRESENT
        name = _cap(_name(t.label))
        if not gone:
            text = f"{name} never went missing."
        else:
            text = f"{name} went missing in {_session_names(gone)}"
            text += f" and came back in {_session_names(back)}" if back else ""
            text += "; it is here now." if now else "; it has not come back."
        return DisappearanceValue(sessions=gone, reappeared=back, present_now=now), text

    def _present_during(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        a, b = min(s), max(s)
        inside = [k for k in self.memory.snapshot(self.environment).session_indices if a <= k <= b]
        # presence changes only with these events (a MOVE is of a present object)
        kinds = [EventType.APPEAR, EventType.DISAPPEAR, EventType.REAPPEAR]
        res = self.call(tq.list_events, object=t.track_id, types=kinds, session_to=b, limit=500)
        present, absent = q.presence_over(res.events, inside)
        every = not absent
        name = _name(t.label)
        if every:
            text = f"Yes: {name} was there in every session from S{a} to S{b}."
        elif not present:
            text = f"No: {name} was not there in any session from S{a} to S{b}."
        else:
            text = f"Not throughout: {name} was there in {_session_names(present)}, not in {_session_names(absent)}."
        return PresenceValue(session_from=a, session_to=b, value=every, present=present, absent=absent), text

    def _last_seen(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        live = self._live(t)
        k = live.last_seen_session if live is not None else None
        name = _cap(_name(t.label))
        if k is None:
            return SessionValue(session=None), f"{name} was never seen."
        where = f", at {_fmt(live.position)}" if live.position is not None else ""
        state = "; it is still there" if live.status is Status.PRESENT else f"; status now: {live.status}"
        return SessionValue(session=k), f"{name} was last seen in Session {k}{where}{state}."

    def _missing_set(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        # gone: seen gone and not seen back (an object outside the latest coverage is unobserved, not gone)
        res = self.call(tq.get_live, limit=500)
        gone = [o for o in res.objects if o.status is Status.ABSENT]
        since: dict[str, int] = {}
        if gone:
            ev = self.call(tq.list_events, types=[EventType.DISAPPEAR], order="newest", limit=500)
            for e in ev.events:
                if e.track_id is not None:
                    since.setdefault(e.track_id, e.session)
        items = []
        for o in gone:
            if o.track_id not in since:  # beyond the page read: its own events say when
                own = self.call(tq.list_events, object=o.track_id, types=[EventType.DISAPPEAR], order="newest", limit=1)
                since[o.track_id] = own.events[0].session if own.events else (o.last_seen_session or 0) + 1
            items.append(MissingItem(object=o.label, track_id=o.track_id, session=since[o.track_id]))
        items.sort(key=lambda i: (i.session, i.track_id or ""))
        if not items:
            return MissingSetValue(objects=[]), "Nothing is missing: no object was seen gone without coming back."
        names = [f"the {i.object} ({i.track_id}, gone since Session {i.session})" for i in items]
        verb = "is" if len(items) == 1 else "are"
        return MissingSetValue(objects=items), f"{_plural(len(items), 'object')} {verb} missing: {_joined(names)}."

    # -- Meta / Live ------------------------------------------------------------------------------

    def _move_count(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        live = self._live(t)
        n = int(live.move_count or 0) if live is not None else 0
        return CountValue(count=n), f"{_cap(_name(t.label))} moved {_plural(n, 'time')}."

    def _current_location(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        k = s[0] if s else None
        live = self._live(t, k)
        if live is None:
            return LocationValue(position=None, as_of_session=k), (
                f"{_cap(_name(t.label))} had not appeared by Session {k}."
            )
        as_of = k if k is not None else live.last_seen_session
        state = "" if live.status is Status.PRESENT else f" (status: {live.status}; last known position)"
        return LocationValue(position=live.position, as_of_session=as_of), (
            f"{_cap(_name(t.label))}: at {_fmt(live.position)} as of Session {as_of}{state}."
        )

    def _landmark(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        live = self._live(t)
        if live is None:
            return BoolValue(value=False), f"No: {_name(t.label)} is not in the memory now."
        # its state changes, but for appearing in the first session (present from the start)
        changed = int(live.change_count or 0) - int(t.created_session == self._first_session())
        ok = live.status is Status.PRESENT and not changed and live.stability is not Stability.VOLATILE
        v = live.volatility
        if ok:
            return BoolValue(value=True), (
                f"Yes. Volatility {v:.2f} ({live.stability}), never changed; use it at {_fmt(live.position)}."
            )
        why = f"{_plural(changed, 'state change')}" if changed else f"status {live.status}, {live.stability}"
        return BoolValue(value=False), f"No: {_name(t.label)} is not a reliable landmark ({why}; volatility {v:.2f})."

    def _ranked(self, more: Callable[[Any, Any], bool], **args: Any) -> list[Any]:
        """A ranking's head, read a few at a time until it holds every tie (`more(leader, last)`: the last entry
        read may still tie), so that a clear leader costs few tokens."""
        n = RANKED
        while True:
            tracks = list(self.call(tq.volatility_rank, top_n=n, **args).tracks)
            if len(tracks) < n or not more(tracks[0], tracks[-1]) or n >= MAX_RANKED:
                return tracks
            n *= 4

    def _most_moved(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        tracks = self._ranked(lambda a, b: a.move_count == b.move_count, by="moves", order="most")
        if not tracks:
            return LeaderValue(object="", track_id=None, count=0), "The memory holds no objects."
        tied = q.tied_leaders(tracks, lambda e: e.move_count)
        top, n = tied[0], tied[0].move_count
        body = LeaderValue(object=top.label, track_id=top.track_id, count=n, ties=_refs(tied[1:]))
        return body, _leader_text(tied, _plural(n, "move"))

    def _most_stable(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        # the least-changed object present now; an APPEAR in the first session is no change, so an entry one
        # change behind the leader may still tie with it
        tracks = self._ranked(
            lambda a, b: b.change_count <= a.change_count + 1, by="changes", order="least", status=Status.PRESENT
        )
        if not tracks:
            return LeaderValue(object="", track_id=None, count=0), "The memory holds no objects."
        first = self._first_session()

        def changes(e: Any) -> int:
            return int(e.change_count) - int(e.first_session == first)

        ranked = sorted(tracks, key=changes)  # stable: keeps the rank's order among equals
        tied = q.tied_leaders(ranked, changes)
        top, n = tied[0], changes(tied[0])
        body = LeaderValue(object=top.label, track_id=top.track_id, count=n, ties=_refs(tied[1:]))
        return body, _leader_text(tied, _plural(n, "state change"))

    def _stable_set(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        res = self.call(tq.volatility_rank, by="moves", order="least", top_n=500)
        fewest, tracks = q.fewest_moves(res.tracks)
        objects = _refs(tracks)
        if fewest is None:
            return StableSetValue(moves=None, objects=[]), "The memory holds no objects."
        names = [f"the {o.object} ({o.track_id})" for o in objects]
        if fewest == 0:
            text = f"{_plural(len(objects), 'object')} never moved: {_joined(names)}."
        else:
            text = f"Every object moved; the fewest moves ({fewest}): {_joined(names)}."
        return StableSetValue(moves=fewest, objects=objects), text

    def _inventory(self, label: str | None, s: list[int]) -> tuple[_Body, str]:
        k = s[0] if s else None
        res = self.call(tq.get_live, as_of_session=k, limit=500)
        here = [o for o in res.objects if o.status is Status.PRESENT]
        if label is not None:  # the tracks the label names (its synonyms too), as an object reference resolves it
            fits = {t.track_id for t in self.memory.candidates(self.memory.snapshot(self.environment), label)}
            here = [o for o in here if o.track_id in fits]
        items = [InventoryItem(track_id=o.track_id, label=o.label, position=o.position) for o in here]
        listed = items[:INVENTORY_LISTED]
        more = len(items) - len(listed)
        when = f"at Session {res.as_of_session}" if k is not None else f"now (Session {res.as_of_session})"
        names = _joined([f"{i.label} ({i.track_id})" for i in listed]) if listed else "nothing"
        key = q.label_key(label) if label is not None else None
        text = f"{_plural(len(items), key or 'object')} {when}: {names}" + (f" and {more} more." if more else ".")
        return InventoryValue(
            as_of_session=res.as_of_session, count=len(items), objects=listed, omitted=more, label=key
        ), text

    def _sessions(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        views, cursor = [], None
        while True:  # every page: a lifelong memory may hold more sessions than one page
            res = self.call(tq.list_sessions, limit=500, cursor=cursor)
            views += res.sessions
            if (cursor := res.next_cursor) is None:
                break

        def having(status: IntegrityStatus) -> list[int]:
            return [v.index for v in views if v.integrity is not None and v.integrity.status is status]

        held, realigned = having(IntegrityStatus.HELD), having(IntegrityStatus.REALIGNED)
        first, last = (views[0].index, views[-1].index) if views else (None, None)
        named = next((v for v in views if s and v.index == s[0]), None)
        status = named.integrity.status if named is not None and named.integrity is not None else None
        body = SessionsValue(
            count=len(views),
            first=first,
            last=last,
            held=held,
            realigned=realigned,
            unverifiable=having(IntegrityStatus.UNVERIFIABLE),
            session=named.index if named is not None else None,
            status=status,
        )
        if not views:
            return body, "No session has been recorded."
        text = f"{_plural(len(views), 'session')}, S{first} to S{last}"
        if views[-1].recorded_at:
            text += f" (the last recorded at {views[-1].recorded_at})"
        text += f"; held as misaligned: {_session_names(held)}"
        if realigned:
            text += f"; realigned: {_session_names(realigned)}"
        if named is not None:
            off = ""
            if named.integrity is not None and named.integrity.shift_m is not None:
                off = f", frame off by {named.integrity.shift_m:.2f} m and {named.integrity.yaw_deg or 0.0:.1f} deg"
            seen = _plural(named.observations, "observation")
            text += f". Session {named.index}: {status or 'not checked'}{off}, {seen}"
        return body, text + "."

    def _session_diff(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        # two sessions: what changed after the first, up to the second; one: what changed in it
        after, upto = (min(s), max(s)) if len(set(s)) > 1 else (s[0] - 1, s[0])
        res = self.call(tq.list_events, types=list(STATE_CHANGES), session_from=after + 1, session_to=upto, limit=500)
        grouped = q.changes_between(res.events, after, upto)
        changes = {
            kind.value: [
                ChangeView(
                    track_id=e.track_id,
                    label=e.label,
                    session=e.session,
                    position=e.previous_position if kind is EventType.DISAPPEAR else e.position,
                )
                for e in events
            ]
            for kind, events in grouped.items()
        }
        total = sum(len(v) for v in changes.values())
        span = f"between S{after} and S{upto}" if after >= 1 else f"up to S{upto}"
        if not total:
            text = f"Nothing changed {span}."
        else:
            parts = [
                f"{_plural(len(v), kind.lower())}: " + ", ".join(f"{c.label} ({c.track_id}, S{c.session})" for c in v)
                for kind, v in changes.items()
            ]
            text = f"{_plural(total, 'change')} {span}. " + "; ".join(parts) + "."
        return SessionDiffValue(session_from=after, session_to=upto, total=total, changes=changes), text

    def _session_pick(self, busiest: bool) -> tuple[_Body, str]:
        res = self.call(tq.session_stats, top_labels=1, limit=500)
        session = res.busiest_session if busiest else res.quietest_session
        ties = (res.busiest_ties if busiest else res.quietest_ties) or []
        rows = {r.session: r for r in res.sessions}
        if session is None or session not in rows:
            return SessionPick(session=None), "The memory holds no sessions."
        word = "most" if busiest else "fewest"
        picked = [session, *ties]
        described = [f"Session {k}{_when(rows[k].metadata, rows[k].recorded_at)}" for k in picked if k in rows]
        n = rows[session].total
        if ties:
            text = f"A tie: {_joined(described)} had the {word} objects observed ({n} each)."
        else:
            text = f"{described[0]}: the {word} objects observed ({n})."
        return SessionPick(session=session, ties=ties), text

    def _busiest_session(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        return self._session_pick(busiest=True)

    def _quietest_session(self, t: Any, s: list[int]) -> tuple[_Body, str]:
        return self._session_pick(busiest=False)


def _event_at(session: int, event: str, src: Sequence[float] | None, dst: Sequence[float] | None) -> EventAtValue:
    return EventAtValue.model_validate({"session": session, "event": event, "from": src, "to": dst})


def _refs(entries: Sequence[Any]) -> list[ObjectRefView]:
    return [ObjectRefView(object=e.label, track_id=e.track_id) for e in entries]


def _leader_text(tied: Sequence[Any], count: str) -> str:
    if len(tied) == 1:
        return f"The {tied[0].label} ({tied[0].track_id}, {count})."
    names = [f"the {e.label} ({e.track_id})" for e in tied]
    return f"A tie of {len(tied)}, {count} each: {_joined(names)}."


def _when(metadata: dict[str, Any] | None, recorded_at: str | None) -> str:
    """A session's plain metadata values (weekday, time) in words; nested data (matrices, perception details)
    is never printed."""
    plain = [f"{k} {v}" for k, v in (metadata or {}).items() if isinstance(v, str | int | float) and len(str(v)) <= 40]
    if plain:
        return f" ({', '.join(plain[:3])})"
    return f" ({recorded_at})" if recorded_at else ""


def answer_query(
    memory: Memory,
    type: AskType,
    object: Annotated[str | None, Field(description="label or track id", max_length=200)] = None,
    sessions: Annotated[list[Annotated[int, Field(ge=1)]] | None, Field(max_length=2)] = None,
    environment: Annotated[str | None, Field(description="environment; omit when there is one")] = None,
    narrow: Annotated[
        str | None,
        Field(
            description="which of several objects with that label: a track id, 'the other', 'near the sofa', "
            "'the one that moved'",
            max_length=200,
        ),
    ] = None,
) -> QueryAnswer:
    """The exact typed answer to one query type, computed from memory; `sessions`: one for the *_at types and
    session_diff (what changed in it), two for same_location, present_during (a range) and session_diff (after
    the first, up to the second), none or one for current_location and inventory. An object that several
    tracks fit is answered per candidate (`candidates`), or for those `narrow` picks; for inventory, `object` is
    the label counted (every object when omitted)."""
    return Composer(memory, environment).answer(type, object, sessions or [], narrow)
