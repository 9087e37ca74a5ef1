"""Typed answers per query type, computed from tool results (never from an LLM): the shapes `ltmem ask --json`
returns and the evaluation compares.

- first_appearance, last_move, busiest_session, quietest_session: {"session": int | null}
- event_at: {"session", "event", "from", "to"}
- moved_at, present_at, reappeared_at, stayed_at, same_location, landmark: {"value": bool}
- move_count: {"count": int}; most_moved, most_stable: {"object", "track_id", "count"}
- current_location: {"position", "as_of_session"}; trajectory: {"positions": [{"session", "present", "position"}]}
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any

from pydantic import Field

from ltmem.errors import InputError
from ltmem.models import QUERY_TYPES, AskToolCall, EventType, QueryAnswer, QueryType, Stability
from ltmem.tools.memory import Memory

QA_TYPES = QUERY_TYPES

NEEDS_OBJECT = frozenset(QA_TYPES) - {"most_moved", "most_stable", "busiest_session", "quietest_session"}
SESSIONS_NEEDED = {
    "event_at": 1,
    "moved_at": 1,
    "present_at": 1,
    "reappeared_at": 1,
    "stayed_at": 1,
    "same_location": 2,
}
"""Types that need session numbers, and how many."""

_SESSION = {"type": ["integer", "null"]}
_POS = {"anyOf": [{"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}, {"type": "null"}]}
_BOOL = {
    "type": "object",
    "properties": {"value": {"type": "boolean"}},
    "required": ["value"],
    "additionalProperties": False,
}
_LEADER = {
    "type": "object",
    "properties": {
        "object": {"type": "string"},
        "track_id": {"type": ["string", "null"]},
        "count": {"type": "integer"},
    },
    "required": ["object", "track_id", "count"],
    "additionalProperties": False,
}


def _obj(props: dict[str, Any]) -> dict[str, Any]:
    return {"type": "object", "properties": props, "required": list(props), "additionalProperties": False}


ANSWER_SCHEMAS: dict[str, dict[str, Any]] = {
    "first_appearance": _obj({"session": _SESSION}),
    "last_move": _obj({"session": _SESSION}),
    "busiest_session": _obj({"session": _SESSION}),
    "quietest_session": _obj({"session": _SESSION}),
    "event_at": _obj(
        {
            "session": {"type": "integer"},
            "event": {"enum": ["APPEAR", "DISAPPEAR", "MOVE", "NONE", "REAPPEAR"]},
            "from": _POS,
            "to": _POS,
        }
    ),
    **{t: _BOOL for t in ("moved_at", "present_at", "reappeared_at", "stayed_at", "same_location", "landmark")},
    "move_count": _obj({"count": {"type": "integer"}}),
    "most_moved": _LEADER,
    "most_stable": _LEADER,
    "current_location": _obj({"position": _POS, "as_of_session": {"type": ["integer", "null"]}}),
    "trajectory": _obj(
        {
            "positions": {
                "type": "array",
                "items": _obj({"session": {"type": "integer"}, "present": {"type": "boolean"}, "position": _POS}),
            }
        }
    ),
}
"""One JSON Schema per query type: the exact shape of `answer`."""


def _yes(value: bool) -> str:
    return "Yes" if value else "No"


def _fmt(p: Sequence[float] | None) -> str:
    return "unknown" if p is None else "(" + ", ".join(f"{v:.2f}" for v in p) + ")"


@dataclass
class Composer:
    """Answers one typed query by calling the tools; records every call."""

    memory: Memory
    environment: str | None = None
    calls: list[AskToolCall] = field(default_factory=list)

    def call(self, name: str, **args: Any) -> dict[str, Any]:
        args = {k: v for k, v in args.items() if v is not None}
        if self.environment is not None:
            args.setdefault("environment", self.environment)
        self.calls.append(AskToolCall(name=name, args=args))
        from ltmem.tools import registry

        return registry.compact(registry.get(name)(self.memory, args))

    def answer(self, qtype: str, obj: str | None = None, sessions: Sequence[int] = ()) -> tuple[dict[str, Any], str]:
        """(answer, text) for a query type; raises InputError when the object or sessions are missing."""
        if qtype not in QA_TYPES:
            raise InputError(f"unknown query type {qtype!r}; types: {', '.join(QA_TYPES)}", field="type")
        if qtype in NEEDS_OBJECT and not obj:
            raise InputError(f"a {qtype} question needs an object (which object?)", field="object")
        need = SESSIONS_NEEDED.get(qtype, 0)
        if len(sessions) < need:
            raise InputError(f"a {qtype} question needs {need} session number(s)", field="session")
        if sessions:
            snap = self.memory.snapshot(self.environment)
            for k in sessions:
                self.memory.check_session(snap, k)
        handler = getattr(self, f"_{qtype}")
        return handler(obj, list(sessions))  # type: ignore[no-any-return]

    # -- helpers ---------------------------------------------------------------------------------

    def _live(self, obj: str, session: int | None = None) -> dict[str, Any] | None:
        res = self.call("get_live", object=obj, as_of_session=session)
        objects = res["objects"]
        return objects[0] if objects else None

    def _events(self, obj: str, types: Sequence[str] | None = None, session: int | None = None) -> list[dict[str, Any]]:
        res = self.call(
            "list_events",
            object=obj,
            types=list(types) if types else None,
            session_from=session,
            session_to=session,
            limit=500,
        )
        return list(res["events"])

    def _name(self, obj: str) -> str:
        return f"the {obj}" if not obj[:1].isupper() else obj

    # -- Delta ----------------------------------------------------------------------------------

    def _first_appearance(self, obj: str, s: list[int]) -> tuple[dict[str, Any], str]:
        events = self._events(obj, ["APPEAR"])
        session = min((e["session"] for e in events), default=None)
        text = (
            f"{self._name(obj).capitalize()} first appeared in Session {session}."
            if session
            else (f"{self._name(obj).capitalize()} never appeared.")
        )
        return {"session": session}, text

    def _last_move(self, obj: str, s: list[int]) -> tuple[dict[str, Any], str]:
        events = self._events(obj, ["MOVE"])
        session = max((e["session"] for e in events), default=None)
        text = (
            f"{self._name(obj).capitalize()} last moved in Session {session}."
            if session
            else (f"{self._name(obj).capitalize()} never moved.")
        )
        return {"session": session}, text

    def _event_here(self, obj: str, t: int) -> dict[str, Any] | None:
        events = [e for e in self._events(obj, session=t) if e["type"] != EventType.ALIGNMENT_FAILURE.value]
        changes = [e for e in events if e["type"] != "NONE"]
        picked = changes or events
        return picked[0] if picked else None

    def _event_at(self, obj: str, s: list[int]) -> tuple[dict[str, Any], str]:
        t = s[0]
        e = self._event_here(obj, t)
        name = self._name(obj)
        if e is None or e["type"] == "NONE":
            live = self._live(obj, t)
            here = live.get("position") if live and live["status"] == "present" else None
            answer = {"session": t, "event": "NONE", "from": here, "to": here}
            return answer, f"At Session {t}, nothing changed for {name}" + (
                f"; it stayed at {_fmt(here)}." if here else "."
            )
        kind = e["type"]
        src, dst = e.get("previous_position"), e.get("position")
        if kind == "APPEAR":
            src = None
        elif kind == "DISAPPEAR":
            src, dst = src or dst, None
        answer = {"session": t, "event": kind, "from": src, "to": dst}
        verbs = {
            "APPEAR": f"{name} appeared at {_fmt(dst)}",
            "MOVE": f"{name} moved from {_fmt(src)} to {_fmt(dst)}",
            "DISAPPEAR": f"{name} disappeared (last seen at {_fmt(src)})",
            "REAPPEAR": f"{name} reappeared at {_fmt(dst)}",
        }
        return answer, f"At Session {t}, {verbs[kind]}."

    def _moved_at(self, obj: str, s: list[int]) -> tuple[dict[str, Any], str]:
        t = s[0]
        moved = any(e["type"] == "MOVE" for e in self._events(obj, ["MOVE"], session=t))
        verb = "moved" if moved else "did not move"
        return {"value": moved}, f"{_yes(moved)}: {self._name(obj)} {verb} at Session {t}."

    def _reappeared_at(self, obj: str, s: list[int]) -> tuple[dict[str, Any], str]:
        t = s[0]
        back = any(e["type"] == "REAPPEAR" for e in self._events(obj, ["REAPPEAR"], session=t))
        verb = "came back" if back else "did not come back"
        return {"value": back}, f"{_yes(back)}: {self._name(obj)} {verb} at Session {t}."

    def _present_at(self, obj: str, s: list[int]) -> tuple[dict[str, Any], str]:
        t = s[0]
        live = self._live(obj, t)
        present = bool(live and live["status"] == "present")
        where = f" at {_fmt(live.get('position'))}" if present and live else ""
        verb = "was there" if present else "was not there"
        return {"value": present}, f"{_yes(present)}: {self._name(obj)} {verb} at Session {t}{where}."

    def _stayed_at(self, obj: str, s: list[int]) -> tuple[dict[str, Any], str]:
        t = s[0]
        e = self._event_here(obj, t)
        live = self._live(obj, t)
        stayed = (e is None or e["type"] == "NONE") and bool(live and live["status"] == "present")
        verb = "stayed in place" if stayed else "did not stay in place"
        return {"value": stayed}, f"{_yes(stayed)}: {self._name(obj)} {verb} at Session {t}."

    def _same_location(self, obj: str, s: list[int]) -> tuple[dict[str, Any], str]:
        a, b = s[0], s[1]
        res = self.call("compare_sessions", object=obj, session_a=a, session_b=b)
        same = bool(res["same_location"])
        d = res.get("distance_m")
        detail = f"{d:.2f} m apart, tolerance {res['tolerance_m']:.2f} m" if d is not None else "not in both"
        verb = "was" if same else "was not"
        return {
            "value": same
        }, f"{_yes(same)}: {self._name(obj)} {verb} in the same location in S{a} and S{b} ({detail})."

    def _trajectory(self, obj: str, s: list[int]) -> tuple[dict[str, Any], str]:
        res = self.call("get_trajectory", object=obj)
        rows = [
            {"session": p["session"], "present": p["present"], "position": p.get("position")} for p in res["points"]
        ]
        parts = [f"S{r['session']} {_fmt(r['position']) if r['present'] else 'absent'}" for r in rows]
        return {"positions": rows}, f"{self._name(obj).capitalize()}: " + "; ".join(parts) + "."

    # -- Meta / Live ------------------------------------------------------------------------------

    def _move_count(self, obj: str, s: list[int]) -> tuple[dict[str, Any], str]:
        live = self._live(obj)
        count = int(live.get("move_count") or 0) if live else 0
        return {"count": count}, f"{self._name(obj).capitalize()} moved {count} time{'s' if count != 1 else ''}."

    def _current_location(self, obj: str, s: list[int]) -> tuple[dict[str, Any], str]:
        t = s[0] if s else None
        live = self._live(obj, t)
        if live is None:
            return {
                "position": None,
                "as_of_session": t,
            }, f"{self._name(obj).capitalize()} had not appeared by Session {t}."
        position = live.get("position")
        as_of = t if t is not None else live.get("last_seen_session")
        state = "" if live["status"] == "present" else f" (status: {live['status']}; last known position)"
        return {"position": position, "as_of_session": as_of}, f"At {_fmt(position)} as of Session {as_of}{state}."

    def _landmark(self, obj: str, s: list[int]) -> tuple[dict[str, Any], str]:
        live = self._live(obj)
        events = self._events(obj, ["APPEAR", "DISAPPEAR", "MOVE", "REAPPEAR"])
        sessions = self.call("list_sessions")["sessions"]
        first = sessions[0]["index"] if sessions else 1
        changes = [e for e in events if e["type"] != "APPEAR" or e["session"] > first]
        if live is None:
            return {"value": False}, f"No: {self._name(obj)} is not in the memory now."
        ok = live["status"] == "present" and not changes and live["stability"] != Stability.VOLATILE
        v = live["volatility"]
        if ok:
            where = _fmt(live.get("position"))
            return {"value": True}, f"Yes. Volatility {v:.2f} ({live['stability']}), never changed; use it at {where}."
        why = f"{len(changes)} state change(s)" if changes else f"status {live['status']}, {live['stability']}"
        return {"value": False}, f"No: {self._name(obj)} is not a reliable landmark ({why}; volatility {v:.2f})."

    def _leader(self, stable: bool) -> tuple[dict[str, Any], str]:
        if stable:
            res = self.call("volatility_rank", by="changes", order="least", status="present", top_n=1)
        else:
            res = self.call("volatility_rank", by="moves", order="most", top_n=1)
        if not res["tracks"]:
            return {"object": "", "track_id": None, "count": 0}, "The memory holds no objects."
        top = res["tracks"][0]
        if not stable:
            n = top["move_count"]
            return {"object": top["label"], "track_id": top["track_id"], "count": n}, (
                f"The {top['label']} ({top['track_id']}, {n} moves)."
            )
        events = self._events(top["track_id"], ["APPEAR", "DISAPPEAR", "MOVE", "REAPPEAR"])
        sessions = self.call("list_sessions")["sessions"]
        first = sessions[0]["index"] if sessions else 1
        n = sum(1 for e in events if e["type"] != "APPEAR" or e["session"] > first)
        return {"object": top["label"], "track_id": top["track_id"], "count": n}, (
            f"The {top['label']} ({top['track_id']}): volatility {top['volatility']:.2f}, {n} state changes."
        )

    def _most_moved(self, obj: str | None, s: list[int]) -> tuple[dict[str, Any], str]:
        return self._leader(stable=False)

    def _most_stable(self, obj: str | None, s: list[int]) -> tuple[dict[str, Any], str]:
        return self._leader(stable=True)

    def _session_pick(self, busiest: bool) -> tuple[dict[str, Any], str]:
        res = self.call("session_stats")
        session = res.get("busiest_session" if busiest else "quietest_session")
        row = next((r for r in res["sessions"] if r["session"] == session), None)
        if row is None:
            return {"session": None}, "The memory holds no sessions."
        meta = row.get("metadata") or {}
        when = ", ".join(f"{k} {v}" for k, v in meta.items())
        when = f" ({when})" if when else (f" ({row['recorded_at']})" if row.get("recorded_at") else "")
        word = "most" if busiest else "fewest"
        return {"session": session}, f"Session {session}{when}: the {word} objects observed ({row['total']})."

    def _busiest_session(self, obj: str | None, s: list[int]) -> tuple[dict[str, Any], str]:
        return self._session_pick(busiest=True)

    def _quietest_session(self, obj: str | None, s: list[int]) -> tuple[dict[str, Any], str]:
        return self._session_pick(busiest=False)




def answer_query(
    memory: Memory,
    type: QueryType,
    object: Annotated[str | None, Field(description="label or track id")] = None,
    sessions: Annotated[list[Annotated[int, Field(ge=1)]] | None, Field(max_length=2)] = None,
    environment: Annotated[str | None, Field(description="environment; omit when there is one")] = None,
) -> QueryAnswer:
    """The exact typed answer to one query type, computed from memory; `sessions`: one for the *_at types,
    two for same_location, none or one for current_location."""
    composer = Composer(memory, environment)
    answer, text = composer.answer(type, object, sessions or [])
    return QueryAnswer(type=type, answer=answer, text=text)
