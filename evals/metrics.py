"""Scoring a memory against ground truth (ltmem.groundtruth/v1).

Event F1: each track is scored as the ground-truth object that gave most of its observations (ties to
the smaller object id); predicted and true events are compared as sets of (object, session, type) over
APPEAR, DISAPPEAR, MOVE, REAPPEAR. Identity purity: the share of observations whose track maps to their
own object; fragmentation: tracks per ground-truth object that has any.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from dataclasses import dataclass
from typing import Any

from ..models import ASK_TYPES, QUERY_TYPES, STATE_CHANGES

SCORED: tuple[str, ...] = tuple(t.value for t in STATE_CHANGES)


@dataclass(frozen=True)
class EventScore:
    precision: float
    recall: float
    f1: float
    true_positives: int
    predicted: int
    actual: int
    missed: tuple[tuple[str, int, str], ...]
    spurious: tuple[tuple[str, int, str], ...]


def track_to_object(export: dict[str, Any], ground_truth: dict[str, Any]) -> dict[str, str]:
    """Majority ground-truth object of each track (tracks of one environment)."""
    truth = ground_truth["observations"]
    out = {}
    for t in export["tracks"]:
        votes = Counter(truth[o] for o in t["observation_ids"] if o in truth)
        if votes:
            best = max(votes.values())
            out[t["track_id"]] = min(o for o, n in votes.items() if n == best)
    return out


def event_score(export: dict[str, Any], ground_truth: dict[str, Any]) -> EventScore:
    env = ground_truth["environment"]
    export = {
        "tracks": [t for t in export["tracks"] if t.get("environment", env) == env],
        "events": [e for e in export["events"] if e.get("environment", env) == env],
    }
    mapping = track_to_object(export, ground_truth)
    predicted = {
        (mapping.get(e["track_id"], f"?{e['track_id']}"), e["session"], e["type"])
        for e in export["events"]
        if e["type"] in SCORED and e["track_id"]
    }
    actual = {(e["object"], e["session"], e["type"]) for e in ground_truth["events"] if e["type"] in SCORED}
    tp = len(predicted & actual)
    p = tp / len(predicted) if predicted else 1.0
    r = tp / len(actual) if actual else 1.0
    f1 = 2 * p * r / (p + r) if p + r else 0.0
    return EventScore(
        p, r, f1, tp, len(predicted), len(actual), tuple(sorted(actual - predicted)), tuple(sorted(predicted - actual))
    )


def identity_scores(export: dict[str, Any], ground_truth: dict[str, Any]) -> dict[str, float]:
    truth = ground_truth["observations"]
    mapping = track_to_object(export, ground_truth)
    total = pure = 0
    tracks_per_object: dict[str, set[str]] = defaultdict(set)
    for t in export["tracks"]:
        for o in t["observation_ids"]:
            if o in truth:
                total += 1
                pure += mapping.get(t["track_id"]) == truth[o]
                tracks_per_object[truth[o]].add(t["track_id"])
    frag = sum(len(v) for v in tracks_per_object.values()) / len(tracks_per_object) if tracks_per_object else 0.0
    return {"purity": pure / total if total else 0.0, "fragmentation": frag}


# -- question answering --------------------------------------------------------------------------------------------

QA_EVENT_TYPES = (
    "first_appearance",
    "event_at",
    "moved_at",
    "present_at",
    "reappeared_at",
    "stayed_at",
    "same_location",
    "last_move",
    "trajectory",
)
"""Event-history questions (answered from the Delta memory): QA-Event."""
QA_FREQ_TYPES = ("move_count", "most_moved", "most_stable")
"""Frequency questions (counts, most moved, most stable; Meta memory): QA-Freq."""
QA_LIVE_TYPES = ("current_location", "landmark")
"""Current-state questions (Live memory), reported as QA-Live."""
QA_STATS_TYPES = ("busiest_session", "quietest_session")
"""Spatial-statistics questions (per-session counts), reported as QA-Stats."""
QA_MORE_TYPES = tuple(t for t in ASK_TYPES if t not in QUERY_TYPES)
"""Questions beyond the paper's taxonomy that people also ask, reported as QA-More (not compared with the paper)."""
QA_CATEGORIES: dict[str, tuple[str, ...]] = {
    "qa_event": QA_EVENT_TYPES,
    "qa_freq": QA_FREQ_TYPES,
    "qa_live": QA_LIVE_TYPES,
    "qa_stats": QA_STATS_TYPES,
    "qa_more": QA_MORE_TYPES,
}
POSITION_TOLERANCE_M = 0.3
"""Two positions match when their Euclidean distance is at most this."""
IGNORED_KEYS = frozenset({"track_id", "ties"})
"""Answer fields that are not compared: a memory's own track ids (the ground truth has none), and the ties a
ranking answer states beside its leader (the ground truth lists tied leaders in an item's `accept`)."""


def qa_category(qtype: str) -> str | None:
    """The metric a question type counts towards (`qa_event`, `qa_freq`, `qa_live`, `qa_stats`), or None."""
    for name, types in QA_CATEGORIES.items():
        if qtype in types:
            return name
    return None


def _is_position(value: Any) -> bool:
    return (
        isinstance(value, list)
        and len(value) == 3
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )


def values_match(got: Any, expected: Any, tolerance_m: float = POSITION_TOLERANCE_M) -> bool:
    """Structural match of an answer against the expected one: every field the expected answer holds must match
    (fields it does not hold are not asked about; `track_id` is never compared); [x, y, z] positions match within
    `tolerance_m` (Euclidean); a list of records (candidates, tied objects, changes) matches as a set, one record
    to one; other lists match in order. Booleans never equal numbers; ints and floats compare by value."""
    if _is_position(expected):
        if not _is_position(got):
            return False
        return math.dist([float(v) for v in got], [float(v) for v in expected]) <= tolerance_m + 1e-9
    if isinstance(expected, dict):
        if not isinstance(got, dict):
            return False
        keys = set(expected) - IGNORED_KEYS
        return all(k in got and values_match(got[k], expected[k], tolerance_m) for k in keys)
    if isinstance(expected, list):
        if not isinstance(got, list) or len(got) != len(expected):
            return False
        if expected and all(isinstance(e, dict) for e in expected):
            return _same_records(got, expected, tolerance_m)
        return all(values_match(g, e, tolerance_m) for g, e in zip(got, expected, strict=True))
    if isinstance(expected, bool) or isinstance(got, bool):
        return type(got) is type(expected) and got == expected
    return bool(got == expected)


def _same_records(got: list[Any], expected: list[Any], tolerance_m: float) -> bool:
    """One-to-one: every expected record matched by a distinct answer record (small lists: a search is cheap)."""
    used = [False] * len(got)

    def place(i: int) -> bool:
        if i == len(expected):
            return True
        for j, g in enumerate(got):
            if not used[j] and values_match(g, expected[i], tolerance_m):
                used[j] = True
                if place(i + 1):
                    return True
                used[j] = False
        return False

    return place(0)


def _leaders(got: Any) -> set[Any]:
    """A ranking answer's leader and the ties it states (labels, or session indices)."""
    if not isinstance(got, dict):
        return set()
    first = got.get("object", got.get("session"))
    ties = [t.get("object") if isinstance(t, dict) else t for t in got.get("ties") or []]
    return {first, *ties}


def scored_answer(result: Any) -> Any:
    """What an `ltmem ask` result is scored as: its answer, or, for a label several tracks share, the set of
    the candidates' answers (`{"candidates": [...]}`)."""
    doc = result.model_dump(mode="json") if hasattr(result, "model_dump") else dict(result)
    candidates = doc.get("candidates")
    return {"candidates": [c.get("answer") for c in candidates]} if candidates else doc.get("answer")


def answer_correct(got: Any, item: dict[str, Any], tolerance_m: float = POSITION_TOLERANCE_M) -> bool:
    """Whether an answer matches a ground-truth QA item's `answer` or any answer in its `accept` list; a ranking
    with tied leaders (`tied`) must state every one of them, and no other."""
    if got is None:
        return False
    if item.get("tied") and _leaders(got) != set(item["tied"]):
        return False
    return any(values_match(got, a, tolerance_m) for a in [item["answer"], *item.get("accept", [])])


@dataclass(frozen=True)
class QaScore:
    correct: int
    total: int

    @property
    def accuracy(self) -> float | None:
        return self.correct / self.total if self.total else None


def qa_scores(items: list[dict[str, Any]], answers: dict[str, Any]) -> dict[str, QaScore]:
    """Accuracy per category over ground-truth QA items; `answers` maps item id to the answer (None: wrong)."""
    counts: dict[str, list[int]] = {name: [0, 0] for name in QA_CATEGORIES}
    for item in items:
        cat = qa_category(item["type"])
        if cat is None:
            continue
        counts[cat][1] += 1
        counts[cat][0] += answer_correct(answers.get(item["id"]), item)
    return {name: QaScore(c, t) for name, (c, t) in counts.items()}


def qa_scores_by_type(items: list[dict[str, Any]], answers: dict[str, Any]) -> dict[str, QaScore]:
    """Accuracy per query type (only the types asked), over the same items and answers as `qa_scores`."""
    counts: dict[str, list[int]] = {}
    for item in items:
        if qa_category(item["type"]) is None:
            continue
        c = counts.setdefault(item["type"], [0, 0])
        c[1] += 1
        c[0] += answer_correct(answers.get(item["id"]), item)
    return {qtype: QaScore(c, t) for qtype, (c, t) in counts.items()}
