"""Calibrating the router's confidence threshold (`router.CONFIDENCE_MIN`) on held-out questions.

The router's score for a question is its winning type's prototype similarity plus cue bonus. Scored on the
held-out in-scope questions of `router_data` (written apart from the prototypes and from the tests' wordings)
and on out-of-scope ones, the threshold is the score that best separates the two sets: the one that misjudges
the fewest held-out questions (in-scope ones refused plus out-of-scope ones kept), the lowest such score on ties
(answering is preferred to refusing). Each question counts once, so the sets' sizes weigh them as the questions a
memory is asked do: mostly in scope. Balanced accuracy, used before, let one out-of-scope question near the
in-scope scores ("Tell me a joke about robots.", 0.585) outweigh three in-scope ones and raise the threshold from
0.48 to 0.59 when a router change lifted one in-scope score past it. `python -m ltmem.tools.calibration` prints
it with both rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .embedding import TextEmbedder, get_embedder
from .router import Routed, route
from .router_data import CALIBRATION_IN_SCOPE, CALIBRATION_LABELS, CALIBRATION_OUT_OF_SCOPE, CALIBRATION_SHARED

CALIBRATION_SESSIONS = 10
"""The calibration questions' memory has sessions 1..10 (for "the last session")."""


@dataclass(frozen=True)
class Calibration:
    threshold: float
    in_scope_kept: float
    """Share of in-scope questions scoring at or above the threshold."""
    out_of_scope_refused: float
    in_scope_routed: float
    """Share of in-scope questions routed to their own type (for information: not what the threshold fits)."""


def best_threshold(inside: list[float], outside: list[float]) -> float:
    """The midpoint between two adjacent scores that misjudges the fewest questions (the lowest on ties)."""
    points = sorted(set(inside) | set(outside))
    cuts = [points[0] - 1e-3] + [(a + b) / 2 for a, b in zip(points, points[1:], strict=False)]
    best, best_errors = cuts[0], math.inf
    for cut in cuts:
        errors = sum(s < cut for s in inside) + sum(s >= cut for s in outside)
        if errors < best_errors:
            best, best_errors = cut, errors
    return best


def calibrate(embedder: TextEmbedder | None = None) -> Calibration:
    emb = embedder or get_embedder()
    labels = list(CALIBRATION_LABELS)
    shared = set(CALIBRATION_SHARED)

    def routed_one(question: str) -> Routed:
        return route(question, labels, CALIBRATION_SESSIONS, emb, shared_labels=shared)

    routed = [(routed_one(q), t) for q, t in CALIBRATION_IN_SCOPE]
    inside = [r.score for r, _ in routed]
    outside = [routed_one(q).score for q in CALIBRATION_OUT_OF_SCOPE]
    cut = round(best_threshold(inside, outside), 3)
    return Calibration(
        threshold=cut,
        in_scope_kept=sum(s >= cut for s in inside) / len(inside),
        out_of_scope_refused=sum(s < cut for s in outside) / len(outside),
        in_scope_routed=sum(r.type == t for r, t in routed) / len(routed),
    )


if __name__ == "__main__":
    c = calibrate()
    print(
        f"CONFIDENCE_MIN = {c.threshold}: in scope kept {c.in_scope_kept:.0%}, out of scope refused "
        f"{c.out_of_scope_refused:.0%}, in scope routed to its type {c.in_scope_routed:.0%} "
        f"({len(CALIBRATION_IN_SCOPE)} in scope, {len(CALIBRATION_OUT_OF_SCOPE)} out of scope)"
    )
