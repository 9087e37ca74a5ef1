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

The result has the shape of `ltmem.export/v1` (tracks with observation ids, events), so the same metrics
score it. It answers no event-history or frequency question.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

GEOMETRIC_THRESHOLD_M = 0.5
"""Displacement beyond which the geometric baseline calls a change (the no-volatility ablation's threshold)."""

Vec3 = tuple[float, float, float]


@dataclass
class _Entry:
    track_id: str
    label: str
    position: Vec3
    observation_ids: list[str] = field(default_factory=list)


def _inside(point: Vec3, boxes: Sequence[Sequence[float]]) -> bool:
    if not boxes:
        return True
    return any(all(b[k] <= point[k] <= b[k + 3] for k in range(3)) for b in boxes)


def _pairs(obs: list[dict[str, Any]], entries: list[_Entry], max_m: float) -> list[tuple[int, int]]:
    if not obs or not entries:
        return []
    cost = np.array([[math.dist(o["centroid"], e.position) for e in entries] for o in obs])
    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if cost[r, c] <= max_m]


def geometric_export(documents: Sequence[dict[str, Any]], threshold_m: float = GEOMETRIC_THRESHOLD_M) -> dict[str, Any]:
    """Run the geometric baseline over `ltmem.session/v1` documents (any environments, any order)."""
    by_env: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for doc in documents:
        by_env[doc["environment"]].append(doc)
    tracks: list[dict[str, Any]] = []
    events: list[dict[str, Any]] = []
    for env, docs in sorted(by_env.items()):
        docs.sort(key=lambda d: d["session"]["index"])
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
                kind: str, entry: _Entry, obs: dict[str, Any] | None, previous: Vec3 | None, env: str = env,
                session: int = session,
            ) -> None:
                position = entry.position if kind != "DISAPPEAR" else None
                events.append(
                    {
                        "environment": env,
                        "track_id": entry.track_id,
                        "session": session,
                        "type": kind,
                        "observation_id": obs["id"] if obs else None,
                        "position": list(position) if position else None,
                        "previous_position": list(previous) if previous else None,
                        "displacement_m": math.dist(previous, position) if previous and position else None,
                    }
                )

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
        tracks += [
            {"environment": env, "track_id": e.track_id, "label": e.label, "observation_ids": e.observation_ids}
            for e in every
        ]
    events.sort(key=lambda ev: (ev["environment"], ev["session"], ev["track_id"]))
    return {"schema": "ltmem.export/v1", "baseline": "geometric", "tracks": tracks, "events": events}
