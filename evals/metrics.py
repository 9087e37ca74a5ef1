"""Scoring a memory against ground truth (ltmem.groundtruth/v1).

Event F1: each track is scored as the ground-truth object that gave most of its observations (ties to
the smaller object id); predicted and true events are compared as sets of (object, session, type) over
APPEAR, DISAPPEAR, MOVE, REAPPEAR. Identity purity: the share of observations whose track maps to their
own object; fragmentation: tracks per ground-truth object that has any.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import dataclass
from typing import Any

SCORED = ("APPEAR", "DISAPPEAR", "MOVE", "REAPPEAR")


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
    return EventScore(p, r, f1, tp, len(predicted), len(actual), tuple(sorted(actual - predicted)),
                      tuple(sorted(predicted - actual)))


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
