"""Question-answer pairs with exact structured answers, generated from a simulated scene's truth.

Answer schemas by `type` (the same shapes `ltmem ask --json` returns):
- `first_appearance`, `last_move`, `last_seen`, `busiest_session`, `quietest_session`: {"session": int | null}
- `sessions`: {"count": int, "held": [int]}: the sessions recorded, and the misaligned ones (held)
- `event_at`: {"session": int, "event": "APPEAR|DISAPPEAR|MOVE|NONE|REAPPEAR", "from": [x,y,z] | null,
  "to": [x,y,z] | null}; `from` is the previous position (MOVE, REAPPEAR, DISAPPEAR), `to` the new one (APPEAR,
  MOVE, REAPPEAR); for NONE both are the current position, or null when absent.
- `moved_at`, `present_at`, `reappeared_at`, `stayed_at`, `same_location`, `landmark`: {"value": bool}
- `move_count`: {"count": int}
- `most_moved`, `most_stable`: {"object": label, "track_id": null, "count": int}. most_moved counts MOVEs and
  is asked only when one object leads; most_stable counts state changes among the objects present in the last
  session (a late APPEAR, MOVE, DISAPPEAR, REAPPEAR) and lists tied objects' answers in the item's `accept`.
- `current_location`: {"position": [x,y,z], "as_of_session": int} (the last session that observed it)
- `trajectory`: {"positions": [{"session": int, "present": bool, "position": [x,y,z] | null}]} (every session)
Positions are true positions rounded to 2 decimals, asked only about objects that one observation locates
within 0.3 m (see lab_questions). Per-object questions name only objects whose label is unique in the scene,
never a misaligned session, and never a session in which the object was present but outside the coverage
(no memory could know).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..models import ASK_TYPES, Vec3
from . import catalog
from .groundtruth import observed, placements_by_object
from .scene import Scene

QA_TYPES = ASK_TYPES

TEMPLATES: dict[str, tuple[str, ...]] = {
    "first_appearance": (
        "In which session did the {obj} turn up for the first time?",
        "What was the first session that included the {obj}?",
        "When was the {obj} spotted for the first time?",
    ),
    "event_at": (
        "What became of the {obj} in Session {t}?",
        "Tell me what the {obj} went through at S{t}.",
        "Which change, if any, did the {obj} undergo in Session {t}?",
    ),
    "moved_at": (
        "Was the {obj} carried somewhere else in Session {t}?",
        "Did the {obj} get moved to a new spot at S{t}?",
        "Did someone pick the {obj} up and set it down elsewhere in Session {t}?",
    ),
    "present_at": (
        "Did the scene hold the {obj} during Session {t}?",
        "Did the robot come across the {obj} in S{t}?",
        "At Session {t}, did the map contain the {obj}?",
    ),
    "reappeared_at": (
        "After being away, was the {obj} back in Session {t}?",
        "Did the {obj} turn up again at S{t} after an absence?",
        "Was Session {t} the one in which the {obj} was brought back?",
    ),
    "stayed_at": (
        "Was the {obj} left untouched in Session {t}?",
        "At S{t}, did the {obj} occupy its earlier position?",
        "Did the {obj} keep its previous spot in Session {t}?",
    ),
    "same_location": (
        "Did the {obj} occupy an identical spot in S{a} and S{b}?",
        "Were the positions of the {obj} in Session {a} and Session {b} identical?",
        "Comparing Session {a} with Session {b}, was the {obj} at an identical position?",
    ),
    "landmark": (
        "Is the {obj} something the robot can find its way by?",
        "Would the {obj} be trustworthy for the robot to localise against?",
        "Can the robot rely on the {obj} as a fixed point of its map?",
    ),
    "move_count": (
        "On how many occasions was the {obj} relocated?",
        "What is the total number of relocations of the {obj}?",
        "How many separate times did someone carry the {obj} elsewhere?",
    ),
    "most_moved": (
        "Which object was relocated more often than any other?",
        "What gets carried from place to place the most?",
        "Which item changed its spot the largest number of times?",
    ),
    "most_stable": (
        "Which object changed the fewest times?",
        "Which item was disturbed on the fewest occasions?",
        "Which thing sits most reliably in one spot?",
    ),
    "last_move": (
        "In which session was the {obj} moved for the last time?",
        "When was the {obj} last carried elsewhere?",
        "At which point did the {obj} change its spot for the last time?",
    ),
    "current_location": (
        "Where would I find the {obj} at this point?",
        "Where does the {obj} sit today?",
        "Which position does the {obj} occupy these days?",
    ),
    "trajectory": (
        "List every place the {obj} has occupied, one session after another.",
        "Where was the {obj} in each of the sessions?",
        "Give the complete record of the {obj}'s positions through time.",
    ),
    "session_diff": (
        "Between Session {a} and Session {b}, which objects were added, taken away or shifted?",
        "List every alteration in the room between S{a} and S{b}.",
        "Which objects arrived, left or were shifted after S{a} and by S{b}?",
    ),
    "inventory": (
        "What number of items does the room hold right now?",
        "Give me a tally of the items around on the newest visit.",
        "What does the room contain as of the newest session?",
    ),
    "disappearance": (
        "At which visits was the {obj} nowhere to be seen?",
        "When did the {obj} go astray?",
        "In what sessions did the {obj} drop out of sight for good or for a while?",
    ),
    "stable_set": (
        "Which objects stayed put from the first visit to the last?",
        "List the items that nobody ever shifted.",
        "Name the items that kept exactly the same place from start to finish.",
    ),
    "present_during": (
        "Was the {obj} around for all of Sessions {a} to {b}?",
        "From S{a} through S{b}, could the {obj} be seen at every visit?",
        "Did the {obj} stay in the room without a break between Session {a} and Session {b}?",
    ),
    "last_seen": (
        "At which session did the robot observe the {obj} for the final time?",
        "Which visit was the final one on which the {obj} was spotted?",
        "When did the {obj} come into view for the final time?",
    ),
    "sessions": (
        "How many recordings of the room does the memory hold, and were any of them out of alignment?",
        "Which visits did the frame check reject?",
        "Over how many visits has the robot mapped this place, and which ones were discarded as misregistered?",
    ),
    "missing_set": (
        "What has left the room for good?",
        "What does the room lack today that it once had?",
        "Which objects were taken out of the room for good?",
    ),
    "busiest_session": (
        "When was the car park at its busiest?",
        "Which session was the busiest one for the car park?",
        "Which session had the largest number of parked cars?",
        "At which visit were nearly all bays taken?",
        "When would a driver have struggled most to park?",
    ),
    "quietest_session": (
        "When was the car park at its quietest?",
        "Which session was the quietest one for parking?",
        "Which session had the smallest number of parked cars?",
        "At which visit were the most bays free?",
        "When would I have had the best chance of a free space?",
    ),
}
"""Wordings per type, written independently of the router (`tools/router.py`): none equals a router prototype
once filled, and no router cue phrase occurs in exactly one wording (tests/evals/test_qa.py checks both)."""

QUOTAS: dict[str, int] = {
    "first_appearance": 4,
    "event_at": 8,
    "moved_at": 5,
    "present_at": 4,
    "reappeared_at": 3,
    "stayed_at": 4,
    "same_location": 3,
    "landmark": 4,
    "move_count": 4,
    "most_moved": 1,
    "most_stable": 1,
    "last_move": 3,
    "current_location": 3,
    "trajectory": 3,
    "session_diff": 3,
    "inventory": 1,
    "disappearance": 3,
    "stable_set": 1,
    "present_during": 3,
    "last_seen": 3,
    "missing_set": 1,
    "sessions": 1,
}
SINCE_WORDING = "Since Session {a}, what has been added, removed or shifted?"
"""A session diff up to the last session ("since")."""
HELD_PER_SESSION = 2
"""Questions naming each misaligned (held) session: did an object move then (by the truth's convention a change
there is dated to the next verified session, so no), and was an object there."""
TWIN_QUESTIONS = 2
"""Questions about a label that several objects share, answered per candidate (where each is, how often each
moved)."""


def r2(p: Vec3 | None) -> list[float] | None:
    return None if p is None else [round(float(x), 2) for x in p]


class _Facts:
    """The truth the questions are asked about, per object and session."""

    def __init__(self, scene: Scene, events: list[dict[str, Any]]) -> None:
        self.scene = scene
        self.T = len(scene.sessions)
        self.misaligned = {s.index for s in scene.sessions if s.misalignment is not None}
        self.regular = [s.index for s in scene.sessions if s.index not in self.misaligned]
        self.pos: dict[str, dict[int, Vec3 | None]] = {o.id: {} for o in scene.objects}
        self.seen: dict[str, dict[int, bool]] = {o.id: {} for o in scene.objects}
        for s in scene.sessions:
            now = placements_by_object(s)
            for o in scene.objects:
                p = now.get(o.id)
                self.pos[o.id][s.index] = p.position if p else None
                self.seen[o.id][s.index] = p is not None and observed(s, p.position) and s.misalignment is None
        self.events = {(e["object"], e["session"]): e for e in events}
        self.by_object: dict[str, list[dict[str, Any]]] = {o.id: [] for o in scene.objects}
        for e in events:
            self.by_object[e["object"]].append(e)
        labels = [o.label for o in scene.objects]
        self.label = {o.id: o.label for o in scene.objects}
        self.cls = {o.id: o.volatility_class for o in scene.objects}
        self.unique = [o.id for o in scene.objects if labels.count(o.label) == 1]

    def event(self, oid: str, t: int) -> str:
        e = self.events.get((oid, t))
        return str(e["type"]) if e else "NONE"

    def previous(self, t: int) -> int | None:
        earlier = [s for s in self.regular if s < t]
        return earlier[-1] if earlier else None

    def askable(self, oid: str, t: int) -> bool:
        """A session a question may name for this object: regular, and observed wherever the object was."""
        return t not in self.misaligned and (self.pos[oid][t] is None or self.seen[oid][t])

    def moves(self, oid: str) -> list[int]:
        return [e["session"] for e in self.by_object[oid] if e["type"] == "MOVE"]

    def changes(self, oid: str) -> int:
        """State changes other than being there from session 1 on (a late APPEAR counts)."""
        return sum(1 for e in self.by_object[oid] if e["type"] != "APPEAR" or e["session"] > 1)

    def first(self, oid: str) -> int | None:
        return next((t for t in range(1, self.T + 1) if self.pos[oid][t] is not None), None)


def _pick(rng: np.random.Generator, items: list[Any], k: int) -> list[Any]:
    if k <= 0 or not items:
        return []
    idx = rng.choice(len(items), size=min(k, len(items)), replace=False)
    return [items[int(i)] for i in sorted(idx)]


def _balanced(rng: np.random.Generator, yes: list[Any], no: list[Any], k: int) -> list[Any]:
    """k items, half from `yes`, half from `no` (as far as each list allows)."""
    a = _pick(rng, yes, (k + 1) // 2)
    b = _pick(rng, no, k - len(a))
    if len(a) + len(b) < k:
        a = _pick(rng, yes, k - len(b))
    return a + b


def lab_questions(
    rng: np.random.Generator, scene: Scene, events: list[dict[str, Any]], *, noise: float = 1.0
) -> list[dict[str, Any]]:
    """About QUOTAS' worth of questions over every per-object and frequency type.

    Answers holding positions (event_at, current_location, trajectory) are compared within 0.3 m, so they are
    asked only about objects that one observation locates that well at this `noise`
    (catalog.POSITION_QA_SIGMA_M); large objects still get every yes/no and count question."""
    f = _Facts(scene, events)
    out: list[dict[str, Any]] = []
    precise = {o.id for o in scene.objects if catalog.position_sigma_m(o.size_m, noise) <= catalog.POSITION_QA_SIGMA_M}

    def ask(
        qtype: str,
        answer: dict[str, Any],
        accept: list[dict[str, Any]] | None = None,
        wording: str | None = None,
        tied: list[str] | None = None,
        **slots: Any,
    ) -> None:
        wording = wording or TEMPLATES[qtype][int(rng.integers(len(TEMPLATES[qtype])))]
        if "obj" in slots:
            slots["obj"] = f.label[slots["obj"]]
        item: dict[str, Any] = {"id": "", "question": wording.format(**slots), "type": qtype, "answer": answer}
        if accept:
            item["accept"] = accept
        if tied:
            item["tied"] = tied
        out.append(item)

    U = f.unique
    pairs = [(o, t) for o in U for t in f.regular if f.askable(o, t)]

    # first appearance: late arrivals first
    late = [o for o in U if (f.first(o) or 1) > 1]
    early = [o for o in U if o not in late and f.first(o) is not None]
    for o in _pick(rng, late, 2) + _pick(rng, early, QUOTAS["first_appearance"] - min(2, len(late))):
        ask("first_appearance", {"session": f.first(o)}, obj=o)

    # event at a session: mostly real events, a few NONE
    def event_answer(o: str, t: int) -> dict[str, Any]:
        kind = f.event(o, t)
        e = f.events.get((o, t))
        if e is None:
            here = r2(f.pos[o][t])
            return {"session": t, "event": "NONE", "from": here, "to": here}
        return {"session": t, "event": kind, "from": r2(e["previous_position"]), "to": r2(e["position"])}

    first_seen = {o: f.first(o) for o in U}
    with_event = [(o, t) for o, t in pairs if f.event(o, t) != "NONE" and o in precise]
    quiet = [
        (o, t)
        for o, t in pairs
        if f.event(o, t) == "NONE" and (first_seen[o] or f.T + 1) <= t and (o in precise or f.pos[o][t] is None)
    ]
    n_none = 2
    for o, t in _pick(rng, with_event, QUOTAS["event_at"] - n_none) + _pick(rng, quiet, n_none):
        ask("event_at", event_answer(o, t), obj=o, t=t)

    def stayed_or_moved(o: str, t: int) -> bool:
        prev = f.previous(t)
        return prev is not None and f.pos[o][t] is not None and f.pos[o][prev] is not None

    both = [(o, t) for o, t in pairs if stayed_or_moved(o, t)]
    moved = [p for p in both if f.event(*p) == "MOVE"]
    for o, t in _balanced(rng, moved, [p for p in both if p not in moved], QUOTAS["moved_at"]):
        ask("moved_at", {"value": f.event(o, t) == "MOVE"}, obj=o, t=t)

    present = [(o, t) for o, t in pairs if f.pos[o][t] is not None]
    absent = [(o, t) for o, t in pairs if f.pos[o][t] is None]
    for o, t in _balanced(rng, present, absent, QUOTAS["present_at"]):
        ask("present_at", {"value": f.pos[o][t] is not None}, obj=o, t=t)

    back = [(o, t) for o, t in pairs if f.event(o, t) == "REAPPEAR"]
    not_back = [(o, t) for o, t in present if f.event(o, t) != "REAPPEAR" and t > 1 and f.cls[o] == "volatile"]
    for o, t in _balanced(rng, back, not_back, QUOTAS["reappeared_at"]):
        ask("reappeared_at", {"value": f.event(o, t) == "REAPPEAR"}, obj=o, t=t)

    stayed = [p for p in both if f.event(*p) == "NONE"]
    for o, t in _balanced(rng, stayed, [p for p in both if p not in stayed], QUOTAS["stayed_at"]):
        ask("stayed_at", {"value": f.event(o, t) == "NONE"}, obj=o, t=t)

    spans = [
        (o, a, b)
        for o in U
        for i, a in enumerate(f.regular)
        for b in f.regular[i + 1 :]
        if f.seen[o][a] and f.seen[o][b]
    ]

    def apart(o: str, a: int, b: int) -> float:
        pa, pb = f.pos[o][a], f.pos[o][b]
        return math.inf if pa is None or pb is None else math.dist(pa, pb)

    def same(o: str, a: int, b: int) -> bool:
        return apart(o, a, b) < 1e-6

    # an object that left and came back near (not exactly to) its old place is no fair question
    same_yes = [s for s in spans if same(*s)]
    same_no = [s for s in spans if apart(*s) >= catalog.MIN_MOVE_M["volatile"]]
    for o, a, b in _balanced(rng, same_no, same_yes, QUOTAS["same_location"]):
        ask("same_location", {"value": same(o, a, b)}, obj=o, a=a, b=b)

    last = f.T

    def landmark(o: str) -> bool:
        return f.cls[o] == "static" and f.changes(o) == 0 and f.pos[o][last] is not None

    good = [o for o in U if landmark(o)]
    bad = [o for o in U if f.changes(o) > 0]
    for o in _balanced(rng, good, bad, QUOTAS["landmark"]):
        ask("landmark", {"value": landmark(o)}, obj=o)

    movers = [o for o in U if f.moves(o)]
    still = [o for o in U if not f.moves(o) and f.first(o) is not None]
    for o in _pick(rng, movers, QUOTAS["move_count"] - 1) + _pick(rng, still, 1):
        ask("move_count", {"count": len(f.moves(o))}, obj=o)

    counts = {o.id: len(f.moves(o.id)) for o in scene.objects}
    top = max(counts.values(), default=0)
    leaders = list(dict.fromkeys(f.label[o] for o, c in counts.items() if c == top))
    if top > 0:  # a tie is asked too: any leader answers, and every tied one must be stated (`tied`)
        answers = [{"object": label, "track_id": None, "count": top} for label in leaders]
        ask("most_moved", answers[0], accept=answers[1:], tied=leaders if len(leaders) > 1 else None)

    now = [o.id for o in scene.objects if f.pos[o.id][last] is not None]
    if now:
        fewest = min(f.changes(o) for o in now)
        rank = {"static": 0, "semi-static": 1, "volatile": 2}
        winners = sorted((o for o in now if f.changes(o) == fewest), key=lambda o: (rank[f.cls[o]], f.label[o]))
        labels = list(dict.fromkeys(f.label[o] for o in winners))
        answers = [{"object": label, "track_id": None, "count": fewest} for label in labels]
        ask("most_stable", answers[0], accept=answers[1:], tied=labels if len(labels) > 1 else None)

    for o in _pick(rng, movers, QUOTAS["last_move"] - 1) + _pick(rng, still, 1):
        ask("last_move", {"session": max(f.moves(o), default=None)}, obj=o)

    located = [o for o in U if f.pos[o][last] is not None and any(f.seen[o].values()) and o in precise]
    for o in _pick(rng, located, QUOTAS["current_location"]):
        as_of = max(t for t, seen in f.seen[o].items() if seen)  # where it was last seen: all a robot can know
        ask("current_location", {"position": r2(f.pos[o][as_of]), "as_of_session": as_of}, obj=o)

    def always_seen(o: str) -> bool:
        return all(f.seen[o][t] for t in f.regular if f.pos[o][t] is not None)

    moving = [o for o in U if f.changes(o) > 0 and o in precise]
    mobile = [o for o in moving if always_seen(o)] or moving
    for o in _pick(rng, mobile, QUOTAS["trajectory"]):
        # What a robot could know at each session: where it last saw the object (a session that could not see it,
        # unobserved or misaligned, carries the last sighting; the event log dates a change to its next sighting).
        rows: list[dict[str, Any]] = []
        known: tuple[bool, Vec3 | None] = (False, None)
        for t in range(1, last + 1):
            if f.seen[o].get(t) or (f.pos[o][t] is None and t in f.regular):
                known = (f.pos[o][t] is not None, f.pos[o][t])
            rows.append({"session": t, "present": known[0], "position": r2(known[1])})
        ask("trajectory", {"positions": rows}, obj=o)

    _more_questions(rng, f, ask, precise)
    for i, item in enumerate(out, start=1):
        item["id"] = f"q{i:03d}"
    return out


def _more_questions(rng: np.random.Generator, f: _Facts, ask: Callable[..., None], precise: set[str]) -> None:
    """Beyond the paper's taxonomy and its easy cases: the types people also ask (session diff, inventory,
    disappearance, stable set, presence over a range), sessions the integrity check held, and labels that
    several objects share."""
    U, last = f.unique, f.T
    regular = f.regular

    # session diff: every state change after Sa up to Sb, grouped by type (labels and places, no track ids)
    spans = [(a, b) for i, a in enumerate(regular) for b in regular[i + 1 : i + 4]]
    spans += [(a, last) for a in regular[-4:-1] if (a, last) not in spans]
    for a, b in _pick(rng, spans, QUOTAS["session_diff"]):
        changes: dict[str, list[dict[str, Any]]] = {}
        for o in f.scene.objects:
            for e in f.by_object[o.id]:
                if a < e["session"] <= b:
                    where = e["position"] if e["type"] != "DISAPPEAR" else e["previous_position"]
                    row = {"label": o.label, "session": e["session"], "position": r2(where)}
                    changes.setdefault(e["type"], []).append(row)
        total = sum(len(v) for v in changes.values())
        since = b == last and rng.random() < 0.5  # "since Sa": up to the last session
        ask(
            "session_diff",
            {"session_from": a, "session_to": b, "total": total, "changes": changes},
            wording=SINCE_WORDING.format(a=a) if since else None,
            a=a,
            b=b,
        )

    # inventory: how many objects are there as of the last session (the memory's last known state of each)
    known_now = [o.id for o in f.scene.objects if _last_known(f, o.id, last)[0]]
    for _ in range(QUOTAS["inventory"]):
        ask("inventory", {"as_of_session": last, "count": len(known_now)})

    # disappearance: the sessions an object went missing in (half of the objects asked about never did)
    gone = [o for o in U if any(e["type"] == "DISAPPEAR" for e in f.by_object[o])]
    kept = [o for o in U if o not in gone and f.first(o) is not None]
    for o in _balanced(rng, gone, kept, QUOTAS["disappearance"]):
        sessions = [e["session"] for e in f.by_object[o] if e["type"] == "DISAPPEAR"]
        back = [e["session"] for e in f.by_object[o] if e["type"] == "REAPPEAR"]
        ask(
            "disappearance",
            {"sessions": sessions, "reappeared": back, "present_now": _last_known(f, o, last)[0]},
            obj=o,
        )

    # stable set: every object with the fewest moves (all of them, tied)
    seen_once = [o.id for o in f.scene.objects if f.first(o.id) is not None]
    if seen_once:
        fewest = min(len(f.moves(o)) for o in seen_once)
        tied = [{"object": f.label[o], "track_id": None} for o in seen_once if len(f.moves(o)) == fewest]
        for _ in range(QUOTAS["stable_set"]):
            ask("stable_set", {"moves": fewest, "objects": tied})

    # presence over a range of sessions the robot could see the object in
    ranges = [
        (o, a, b)
        for o in U
        for i, a in enumerate(regular)
        for b in regular[i + 2 : i + 5]
        if all(f.askable(o, t) for t in range(a, b + 1))
    ]
    there = [r for r in ranges if all(f.pos[r[0]][t] is not None for t in range(r[1], r[2] + 1))]
    for o, a, b in _balanced(rng, there, [r for r in ranges if r not in there], QUOTAS["present_during"]):
        value = all(f.pos[o][t] is not None for t in range(a, b + 1))
        ask("present_during", {"session_from": a, "session_to": b, "value": value}, obj=o, a=a, b=b)

    # held sessions: nothing is dated to a misaligned session; whether an object was there is still known
    for t in sorted(f.misaligned):
        known = [o for o in U if f.first(o) is not None and f.first(o) < t]  # type: ignore[operator]
        for o in _pick(rng, known, HELD_PER_SESSION // 2):
            ask("moved_at", {"value": False}, obj=o, t=t)
        for o in _pick(rng, known, HELD_PER_SESSION - HELD_PER_SESSION // 2):
            ask("present_at", {"value": f.pos[o][t] is not None}, obj=o, t=t)

    # shared labels (twins, repeated classes): the answer is one per candidate
    by_label: dict[str, list[str]] = {}
    for o in f.scene.objects:
        if f.first(o.id) is not None:
            by_label.setdefault(o.label, []).append(o.id)
    shared = [ids for ids in by_label.values() if len(ids) > 1]
    for ids in _pick(rng, shared, TWIN_QUESTIONS):
        if all(o in precise and any(f.seen[o].values()) for o in ids) and rng.random() < 0.5:
            rows = []
            for o in ids:
                as_of = max(t for t, seen in f.seen[o].items() if seen)
                rows.append({"position": r2(f.pos[o][as_of]), "as_of_session": as_of})
            ask("current_location", {"candidates": rows}, obj=ids[0])
        else:
            ask("move_count", {"candidates": [{"count": len(f.moves(o))} for o in ids]}, obj=ids[0])

    # last seen: the last session that observed the object (its last sighting is all a robot can know)
    sighted = [o for o in U if any(f.seen[o].values())]
    for o in _pick(rng, sighted, QUOTAS["last_seen"]):
        ask("last_seen", {"session": max(t for t, seen in f.seen[o].items() if seen)}, obj=o)

    # missing set: every object whose latest presence event is a DISAPPEAR, with its session (empty: none)
    missing = []
    for o in f.scene.objects:
        presence = [e for e in f.by_object[o.id] if e["type"] in ("APPEAR", "DISAPPEAR", "REAPPEAR")]
        if presence and presence[-1]["type"] == "DISAPPEAR":
            missing.append({"object": o.label, "track_id": None, "session": presence[-1]["session"]})
    for _ in range(QUOTAS["missing_set"]):
        ask("missing_set", {"objects": missing})

    # sessions: how many, and which were misaligned (the integrity check should have held exactly those)
    for _ in range(QUOTAS["sessions"]):
        ask("sessions", {"count": f.T, "held": sorted(f.misaligned)})


def _last_known(f: _Facts, oid: str, t: int) -> tuple[bool, Vec3 | None]:
    """Whether the object was there, as of session t, by what the robot last saw of it (or of its place)."""
    for s in range(t, 0, -1):
        if f.seen[oid].get(s):
            return True, f.pos[oid][s]
        if s in f.regular and f.pos[oid][s] is None and f.first(oid) is not None and f.first(oid) <= s:  # type: ignore[operator]
            return False, None
    return False, None


def parking_questions(rng: np.random.Generator, scene: Scene) -> list[dict[str, Any]]:
    """Spatial statistics: the busiest and the quietest session, each in several wordings."""
    counts = {s.index: len(s.placements) for s in scene.sessions}
    out: list[dict[str, Any]] = []
    if len(counts) < 2:
        return out
    pick: dict[str, Callable[[], int]] = {
        "busiest_session": lambda: max(counts, key=lambda t: (counts[t], -t)),
        "quietest_session": lambda: min(counts, key=lambda t: (counts[t], t)),
    }
    for qtype, best in pick.items():
        top = counts[best()]
        tied = sorted(t for t, c in counts.items() if c == top)  # a tie is asked too: every tied session stated
        wordings = TEMPLATES[qtype]
        for i in rng.permutation(len(wordings)):
            answer = {"session": best()}
            item: dict[str, Any] = {"id": "", "question": wordings[int(i)], "type": qtype, "answer": answer}
            if len(tied) > 1:
                item["accept"] = [{"session": t} for t in tied if t != best()]
                item["tied"] = tied
            out.append(item)
    for i, item in enumerate(out, start=1):
        item["id"] = f"q{i:03d}"
    return out
