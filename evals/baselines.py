"""Baselines that share no code with the reasoning layer.

`geometric`: change detection by a distance threshold over the current map only (the paper's "Geometric
Only"). The map holds one entry per object believed present, with its last position; nothing else is kept
(no appearance, no volatility, no history of objects that left). Per session and label:

1. observations and map entries are paired one-to-one by smallest total distance (Hungarian method);
   a pair within `threshold_m` is the same object, unchanged (NONE, the position is updated);
2. the remaining observations and map entries of the label are paired again the same way, at any
   distance: each pair is a MOVE (one label, one object: the only identity cue geometry has);
3. a map entry left over whose position lies inside the session's coverage is removed (DISAPPEAR); one
   outside the coverage is kept as it is; an observation left over is a new entry (APPEAR). An object
   that comes back is therefore a new APPEAR: the map has forgotten it (temporal amnesia).

`naive`: a label-only nearest-neighbour tracker that, unlike `geometric`, remembers what left. Every track
ever made is kept, present or absent, under its exact lower-cased label. Per session and label:

1. observations and the label's tracks (present and absent alike) are paired one-to-one, nearest pair first
   (greedy over all distances, ties by order);
2. a pair with an absent track is a REAPPEAR; one with a present track beyond `threshold_m` is a MOVE, within
   it unchanged (NONE); the track takes the observation's position;
3. a present track left unpaired whose position lies inside the session's coverage is absent from now on
   (DISAPPEAR); an observation left unpaired is a new track (APPEAR).
No appearance, no volatility, no integrity check.

Both results have the shape of `ltmem.export/v1` (sessions, tracks with observation ids, events), so the same
metrics score them; no session is held. They answer no event-history or frequency question.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..models import Vec3

GEOMETRIC_THRESHOLD_M = 0.5
"""Displacement beyond which the geometric baseline calls a change (the no-volatility ablation's threshold)."""
NAIVE_THRESHOLD_M = 0.5
"""Displacement beyond which the naive tracker calls a MOVE."""


@dataclass
class _Entry:
    track_id: str
    label: str
    position: Vec3
    observation_ids: list[str] = field(default_factory=list)
    present: bool = True
    """(naive) False once the track has disappeared."""


def _inside(point: Vec3, boxes: Sequence[Sequence[float]]) -> bool:
    if not boxes:
        return True
    return any(all(b[k] <= point[k] <= b[k + 3] for k in range(3)) for b in boxes)


def _event(
    env: str, session: int, kind: str, track_id: str, at: Vec3, obs: dict[str, Any] | None, previous: Vec3 | None
) -> dict[str, Any]:
    """One export event; a DISAPPEAR has no position."""
    position = at if kind != "DISAPPEAR" else None
    return {
        "environment": env,
        "track_id": track_id,
        "session": session,
        "type": kind,
        "observation_id": obs["id"] if obs else None,
        "position": list(position) if position else None,
        "previous_position": list(previous) if previous else None,
        "displacement_m": math.dist(previous, position) if previous and position else None,
    }


def _by_environment(documents: Sequence[dict[str, Any]]) -> list[tuple[str, list[dict[str, Any]]]]:
    """Documents grouped by environment (sorted), each group in session order."""
    by_env: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for doc in documents:
        by_env[doc["environment"]].append(doc)
    return [(env, sorted(docs, key=lambda d: d["session"]["index"])) for env, docs in sorted(by_env.items())]


def _pairs(obs: list[dict[str, Any]], entries: list[_Entry], max_m: float) -> list[tuple[int, int]]:
    if not obs or not entries:
        return []
    cost = np.array([[math.dist(o["centroid"], e.position) for e in entries] for o in obs])
    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if cost[r, c] <= max_m]


def geometric_export(documents: Sequence[dict[str, Any]], threshold_m: float = GEOMETRIC_THRESHOLD_M) -> dict[str, Any]:
    """Run the geometric baseline over `ltmem.session/v1` documents (any environments, any order)."""
    tracks: list[dict[str, Any]] = []
    events: list[dict[str, Any]] = []
    for env, docs in _by_environment(documents):
        live: list[_Entry] = []
        every: list[_Entry] = []
        for doc in docs:
            session = int(doc["session"]["index"])
            boxes = (doc.get("coverage") or {}).get("boxes") or []
            by_label: dict[str, list[dict[str, Any]]] = defaultdict(list)
            for o in doc["observations"]:
                by_label[o["label"]].append(o)
            labels = sorted(set(by_label) | {e.label for e in live})
            kept: list[_Entry] = []

            def emit(
                kind: str,
                entry: _Entry,
                obs: dict[str, Any] | None,
                previous: Vec3 | None,
                env: str = env,
                session: int = session,
            ) -> None:
                events.append(_event(env, session, kind, entry.track_id, entry.position, obs, previous))

            for label in labels:
                obs = by_label.get(label, [])
                entries = [e for e in live if e.label == label]
                free_obs, free_entries = set(range(len(obs))), set(range(len(entries)))
                for stage_max, kind in ((threshold_m, "NONE"), (math.inf, "MOVE")):
                    o_idx, e_idx = sorted(free_obs), sorted(free_entries)
                    for r, c in _pairs([obs[i] for i in o_idx], [entries[j] for j in e_idx], stage_max):
                        o, e = obs[o_idx[r]], entries[e_idx[c]]
                        previous = e.position
                        e.position = tuple(float(v) for v in o["centroid"])  # type: ignore[assignment]
                        e.observation_ids.append(o["id"])
                        emit(kind, e, o, previous)
                        kept.append(e)
                        free_obs.discard(o_idx[r])
                        free_entries.discard(e_idx[c])
                for j in sorted(free_entries):
                    e = entries[j]
                    if _inside(e.position, boxes):
                        emit("DISAPPEAR", e, None, e.position)
                    else:
                        kept.append(e)
                for i in sorted(free_obs):
                    o = obs[i]
                    e = _Entry(f"G{len(every) + 1:04d}", label, tuple(float(v) for v in o["centroid"]), [o["id"]])  # type: ignore[arg-type]
                    every.append(e)
                    emit("APPEAR", e, o, None)
                    kept.append(e)
            live = kept
        tracks += _track_rows(env, every)
    return _export("geometric", documents, tracks, events)


def _track_rows(env: str, entries: list[_Entry]) -> list[dict[str, Any]]:
    return [
        {"environment": env, "track_id": e.track_id, "label": e.label, "observation_ids": e.observation_ids}
        for e in entries
    ]


def _export(
    baseline: str, documents: Sequence[dict[str, Any]], tracks: list[dict[str, Any]], events: list[dict[str, Any]]
) -> dict[str, Any]:
    """An `ltmem.export/v1`-shaped result: every session (none held), the tracks, the events in order."""
    events.sort(key=lambda ev: (ev["environment"], ev["session"], ev["track_id"]))
    sessions = [
        {
            "environment": d["environment"],
            "index": int(d["session"]["index"]),
            "id": d["session"].get("id") or f"S{d['session']['index']}",
            "recorded_at": d["session"].get("recorded_at"),
            "held": False,
        }
        for d in sorted(documents, key=lambda d: (d["environment"], d["session"]["index"]))
    ]
    return {"schema": "ltmem.export/v1", "baseline": baseline, "sessions": sessions, "tracks": tracks, "events": events}


def _nearest_pairs(obs: list[dict[str, Any]], tracks: list[_Entry]) -> list[tuple[int, int, float]]:
    """One-to-one pairs (observation, track, distance), nearest first, until one side runs out."""
    candidates = sorted(
        (math.dist(o["centroid"], t.position), i, j) for i, o in enumerate(obs) for j, t in enumerate(tracks)
    )
    used_obs: set[int] = set()
    used_tracks: set[int] = set()
    out = []
    for d, i, j in candidates:
        if i not in used_obs and j not in used_tracks:
            used_obs.add(i)
            used_tracks.add(j)
            out.append((i, j, d))
    return out


def naive_export(documents: Sequence[dict[str, Any]], threshold_m: float = NAIVE_THRESHOLD_M) -> dict[str, Any]:
    """Run the naive label-only nearest-neighbour tracker over `ltmem.session/v1` documents (any environments,
    any order)."""
    tracks: list[dict[str, Any]] = []
    events: list[dict[str, Any]] = []
    for env, docs in _by_environment(documents):
        known: list[_Entry] = []
        for doc in docs:
            session = int(doc["session"]["index"])
            boxes = (doc.get("coverage") or {}).get("boxes") or []

            def emit(
                kind: str,
                track: _Entry,
                obs: dict[str, Any] | None,
                previous: Vec3 | None,
                env: str = env,
                session: int = session,
            ) -> None:
                events.append(_event(env, session, kind, track.track_id, track.position, obs, previous))

            by_label: dict[str, list[dict[str, Any]]] = defaultdict(list)
            for o in doc["observations"]:
                # Deliberately not `ltmem.memory.labels.label_key`: the naive baseline keys tracks by the exact
                # lower-cased label (docs/evaluation.md), so "sofa" / "Sofas" / "the sofa" stay three objects.
                # It is the floor the reasoning layer's label handling is measured against; sharing that
                # handling would move the baseline's figures.
                by_label[o["label"].lower()].append(o)
            for label in sorted(set(by_label) | {t.label for t in known}):
                obs = by_label.get(label, [])
                mine = [t for t in known if t.label == label]
                paired_obs: set[int] = set()
                paired_tracks: set[int] = set()
                for i, j, d in _nearest_pairs(obs, mine):
                    o, t = obs[i], mine[j]
                    previous = t.position
                    t.position = tuple(float(v) for v in o["centroid"])  # type: ignore[assignment]
                    t.observation_ids.append(o["id"])
                    kind = "REAPPEAR" if not t.present else "MOVE" if d > threshold_m else "NONE"
                    t.present = True
                    emit(kind, t, o, previous)
                    paired_obs.add(i)
                    paired_tracks.add(j)
                for j, t in enumerate(mine):
                    if j not in paired_tracks and t.present and _inside(t.position, boxes):
                        t.present = False
                        emit("DISAPPEAR", t, None, t.position)
                for i, o in enumerate(obs):
                    if i not in paired_obs:
                        at: Vec3 = (float(o["centroid"][0]), float(o["centroid"][1]), float(o["centroid"][2]))
                        t = _Entry(f"N{len(known) + 1:04d}", label, at, [o["id"]])
                        known.append(t)
                        emit("APPEAR", t, o, None)
        tracks += _track_rows(env, known)
    return _export("naive", documents, tracks, events)
