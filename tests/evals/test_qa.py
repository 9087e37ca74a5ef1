"""The evaluation's questions are worded independently of the router they evaluate."""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Sequence
from typing import Any

import pytest

from ltmem.evals.qa import TEMPLATES
from ltmem.evals.simulate import simulate
from ltmem.models import ASK_TYPES
from ltmem.tools import router

SEEDS = (1, 2, 3)


def normalised(text: str, labels: Sequence[str] = ()) -> str:
    """Lower case, the object named as "object", every session reference as "session n", no punctuation."""
    text = router.mask_sessions(text).lower()
    for label in sorted(labels, key=len, reverse=True):
        text = re.sub(rf"\b{re.escape(label.lower())}\b", "object", text)
    text = re.sub(r"\bsession [nm]\b", "session n", text)
    text = re.sub(r"[^a-z0-9 ]+", " ", text)
    return " ".join(text.split())


PROTOTYPES = {normalised(p): t for t, protos in router.PROTOTYPES.items() for p in protos}


@pytest.fixture(scope="module")
def generated() -> list[tuple[dict[str, Any], list[str]]]:
    """(QA item, the scene's labels) for a few lab seeds and one parking scene."""
    out = []
    for result in [simulate(seed) for seed in SEEDS] + [simulate(SEEDS[0], scene="parking")]:
        labels = sorted({o.label for o in result.scene.objects})
        out += [(item, labels) for item in result.ground_truth["qa"]]
    return out


def test_normalising_makes_a_filled_prototype_equal_its_prototype() -> None:
    assert normalised("Did the red mug move at S6?", ["red mug"]) == normalised("Did the object move at session N?")
    assert normalised("Was the mug at the same position in Session 2 as in session 7?", ["mug"]) == normalised(
        "Was the object at the same position in session N as in session M?"
    )


def test_no_generated_question_equals_a_router_prototype(generated: list[tuple[dict[str, Any], list[str]]]) -> None:
    assert {item["type"] for item, _ in generated} == set(ASK_TYPES)  # every query type was generated
    equal = [item["question"] for item, labels in generated if normalised(item["question"], labels) in PROTOTYPES]
    assert equal == []


def test_no_template_equals_a_router_prototype_once_filled() -> None:
    equal = [
        (qtype, w)
        for qtype, wordings in TEMPLATES.items()
        for w in wordings
        if normalised(w.format(obj="object", t=6, a=2, b=7)) in PROTOTYPES
    ]
    assert equal == []


def test_every_query_type_has_at_least_three_distinct_wordings() -> None:
    assert set(TEMPLATES) == set(ASK_TYPES)
    for qtype, wordings in TEMPLATES.items():
        assert len({normalised(w) for w in wordings}) >= 3, qtype


def test_no_router_cue_phrase_singles_out_one_wording() -> None:
    """A cue phrase that occurs in exactly one wording is a cue tuned to that sentence ("avoid", "count",
    "end up", "hardest" were)."""
    filled = [f" {w.format(obj='object', t=6, a=2, b=7).lower()} " for ws in TEMPLATES.values() for w in ws]
    hits = Counter(cue for cues in router.CUES.values() for cue, _ in cues for text in filled if cue in text)
    assert sorted(cue for cue, n in hits.items() if n == 1) == []
