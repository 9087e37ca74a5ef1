"""Ground truth of a simulated scene, format `ltmem.groundtruth/v1` (schemas/groundtruth.v1.json).

One JSON document per scenario, written beside its `sessions/` folder as `ground_truth.json`:

```json
{"schema": "ltmem.groundtruth/v1", "environment": "lab-sim", "sessions": 10,
 "objects": [{"id": "obj03", "label": "robot dog", "volatility_class": "semi-static",
              "positions": [[1.2, 3.4, 0.25], null, ...]}],
 "observations": {"S3/o7": "obj03", ...},
 "events": [{"object": "obj03", "session": 6, "type": "MOVE",
             "position": [4.1, 2.0, 0.25], "previous_position": [1.2, 3.4, 0.25]}],
 "misaligned_sessions": [5],
 "session_info": [{"index": 1, "id": "S1", "recorded_at": "...", "metadata": {...},
                   "present": 12, "observed": 12, "partial_coverage": false}],
 "qa": [{"id": "q001", "question": "When did the scissors first appear?", "type": "first_appearance",
         "answer": {"session": 3}}]}
```

- `sessions` is T; sessions are 1-based. `objects[].positions[t-1]` is the true position in session t (null when
  absent): the physical truth, also in misaligned sessions (where observations are offset) and in sessions where
  the object lay outside the coverage.
- `observations` maps every observation id of every session file to the object that produced it.
- `events` lists every state change and nothing else (NONE left out), derived from the placements as an ideal
  observer of the sessions would date them: per object, the last observed state (a position, or absent) is
  compared with what each session observes. APPEAR (first observed presence), MOVE (observed at another place
  than last observed), DISAPPEAR (absent, or elsewhere unobserved, while the place where it was last observed
  is inside the coverage), REAPPEAR (observed again after a DISAPPEAR, in place or elsewhere); an object whose
  place the session did not observe keeps its last observed state. So a change scripted where the robot could
  not see it (`unobserved_changes`) is dated to the first later session that observes it, and misaligned
  sessions hold no events: the session after one is compared with the state before it (a change made inside a
  misaligned session is dated to the next regular session). At the simulator's default options every change is
  scripted where both the old and the new position are inside the session's coverage, so each event falls in
  the session of the change. `position` / `previous_position` are the true positions (null where absent),
  rounded to 4 decimals.
- `misaligned_sessions`: sessions whose observations are offset by a rigid transform with no real change.
- `qa`: questions with exact structured answers (one schema per `type`; see `ltmem.evals.qa`). An item may carry
  `accept`: a list of other answers that are equally correct (ties, e.g. several objects that never changed for
  "Which object is the most stable?"); a consumer that wants only unambiguous questions skips those items.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from ..models import Vec3
from .scene import Box6, Placement, Scene, SessionTruth

GROUNDTRUTH_SCHEMA = "ltmem.groundtruth/v1"


def placements_by_object(session: SessionTruth) -> dict[str, Placement]:
    return {p.object_id: p for p in session.placements}


def in_boxes(point: Vec3, boxes: Iterable[Box6]) -> bool:
    boxes = list(boxes)
    if not boxes:
        return True
    return any(all(box[k] <= point[k] <= box[k + 3] for k in range(3)) for box in boxes)


def observed(session: SessionTruth, point: Vec3) -> bool:
    """Whether `point` (world frame) lies inside the part of the space that `session` observed."""
    return in_boxes(point, session.coverage)


def distance(a: Vec3, b: Vec3) -> float:
    return math.dist(a, b)


def rounded(v: Vec3 | None, digits: int = 4) -> list[float] | None:
    return None if v is None else [round(float(x), digits) for x in v]


def positions(scene: Scene, object_id: str) -> list[Vec3 | None]:
    """True position of one object per session (index t-1), None where absent."""
    out: list[Vec3 | None] = []
    for session in scene.sessions:
        p = placements_by_object(session).get(object_id)
        out.append(p.position if p else None)
    return out


def derive_events(scene: Scene) -> list[dict[str, Any]]:
    """Every state change of every object, in session order then object order (see module docstring)."""
    events: list[dict[str, Any]] = []
    last: dict[str, Vec3 | None] = {}
    """Per object: where a regular session last observed it (None: observed absent); missing: never seen."""
    gone_from: dict[str, Vec3] = {}
    for session in scene.sessions:
        if session.misalignment is not None:
            continue
        now = placements_by_object(session)
        for obj in scene.objects:
            placement = now.get(obj.id)
            pos = placement.position if placement and observed(session, placement.position) else None
            kind: str | None = None
            previous: Vec3 | None = None
            if obj.id not in last:
                if pos is None:
                    continue
                kind = "APPEAR"
            else:
                before = last[obj.id]
                if before is not None and pos is not None and distance(before, pos) > 1e-9:
                    kind, previous = "MOVE", before
                elif before is not None and pos is None:
                    if not observed(session, before):
                        continue  # neither the object nor its last place in view: nothing known has changed
                    kind, previous = "DISAPPEAR", before
                    gone_from[obj.id] = before
                elif before is None and pos is not None:
                    kind, previous = "REAPPEAR", gone_from.get(obj.id)
            last[obj.id] = pos
            if kind:
                events.append(
                    {
                        "object": obj.id,
                        "session": session.index,
                        "type": kind,
                        "position": rounded(pos),
                        "previous_position": rounded(previous),
                    }
                )
    return events


def session_info(scene: Scene) -> list[dict[str, Any]]:
    out = []
    for s in scene.sessions:
        seen = sum(1 for p in s.placements if observed(s, p.position))
        out.append(
            {
                "index": s.index,
                "id": s.id,
                "recorded_at": s.recorded_at,
                "metadata": dict(s.metadata),
                "present": len(s.placements),
                "observed": seen,
                "partial_coverage": seen < len(s.placements),
            }
        )
    return out


def build_ground_truth(
    scene: Scene,
    observations: dict[str, str],
    events: list[dict[str, Any]],
    qa: list[dict[str, Any]],
) -> dict[str, Any]:
    return {
        "schema": GROUNDTRUTH_SCHEMA,
        "environment": scene.environment,
        "sessions": len(scene.sessions),
        "room_size_m": list(scene.room_size_m),
        "objects": [
            {
                "id": obj.id,
                "label": obj.label,
                "volatility_class": obj.volatility_class,
                "positions": [rounded(p) for p in positions(scene, obj.id)],
            }
            for obj in scene.objects
        ],
        "observations": observations,
        "events": events,
        "misaligned_sessions": [s.index for s in scene.sessions if s.misalignment is not None],
        "session_info": session_info(scene),
        "qa": qa,
    }
