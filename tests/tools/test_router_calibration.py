"""The router's confidence threshold is the calibration's result on the held-out questions, not a chosen number,
and it separates them: in-scope questions kept, out-of-scope ones refused."""

from __future__ import annotations

from ltmem.tools.calibration import best_threshold, calibrate
from ltmem.tools.router import CONFIDENCE_MIN


def test_the_shipped_threshold_is_what_calibration_gives() -> None:
    c = calibrate()
    assert CONFIDENCE_MIN == c.threshold
    assert c.in_scope_kept >= 0.95 and c.out_of_scope_refused >= 0.9


def test_the_threshold_misjudges_the_fewest_questions_and_prefers_answering_on_ties() -> None:
    assert best_threshold([0.9, 0.8, 0.7], [0.2, 0.3]) == 0.5  # between the two sets
    # one in-scope question scores below both out-of-scope ones: refusing it beats answering them
    assert best_threshold([0.9, 0.8, 0.1], [0.4, 0.5]) == 0.65
    # equally good cuts: the lowest (answer rather than refuse)
    assert best_threshold([0.9, 0.5], [0.7, 0.1]) == 0.3
    # each question counts once: three in-scope questions outweigh one out-of-scope question among them
    assert best_threshold([0.9, 0.8, 0.6, 0.55, 0.5], [0.58, 0.2]) == 0.35
