"""Replay of the authors' demo memories with visual embeddings: the agreement report (skips without the data)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ltmem.evals import ltmem_demo
from ltmem.evals.metrics import SCORED
from ltmem.evals.plots import write_replay_plots
from ltmem.evals.replay import authors_truth, format_report, replay_environment


def test_authors_output_becomes_ground_truth_with_their_events(demo_data: Path) -> None:
    truth = authors_truth("lab-s", ltmem_demo.load_memory("lab-s", demo_data))
    dog = sorted((e["session"], e["type"]) for e in truth["events"] if e["object"] == "robot dog")
    assert dog == [(1, "APPEAR"), (6, "MOVE"), (9, "MOVE")]
    assert truth["observations"]["s1/robot-dog"] == "robot dog"


def _scored(event: str | None) -> set[str]:
    """The scored state changes in one cell of an events row ("MOVE", "MOVE+APPEAR", None)."""
    return {t for t in (event or "").split("+") if t in SCORED}


def test_lab_l_replay_reports_agreement_moves_volatility_and_the_papers_claims(demo_data: Path, tmp_path: Path) -> None:
    report = replay_environment("lab-l", demo_data, tmp_path / "mem", "image")
    agreement = report["event_agreement"]
    objects = {o["object"]: o for o in report["objects"]}
    # their side comes from their file: 26 scored events, these move counts
    assert agreement["theirs"] == 26 == sum(len(_scored(e)) for o in objects.values() for e in o["events_theirs"])
    assert {name: o["moves_theirs"] for name, o in objects.items()} == {
        "brown basket": 4,
        "green chair": 1,
        "plant with white pot": 1,
        "printer": 0,
        "robot dog": 3,
        "scissor": 3,
        "silver headphone": 1,
        "sofa": 0,
        "vacuum": 0,
        "white board": 1,
    }
    # the ratios follow from the counts
    assert agreement["f1"] == pytest.approx(2 * agreement["agreed"] / (agreement["theirs"] + agreement["ours"]))
    assert agreement["precision"] == pytest.approx(agreement["agreed"] / agreement["ours"])
    assert agreement["recall"] == pytest.approx(agreement["agreed"] / agreement["theirs"])
    # measured 25 of their 26 events found, F1 0.893 (six disagreements): a floor, not the figure
    assert agreement["agreed"] >= 24 and agreement["f1"] >= 0.85
    # every (object, session) whose scored events differ is listed, and nothing else
    differ = {
        (name, k)
        for name, o in objects.items()
        for k, (theirs, ours) in enumerate(zip(o["events_theirs"], o["events_ours"], strict=True), start=1)
        if (_scored(theirs) or {"NONE"}) != (_scored(ours) or {"NONE"})
    }
    assert {(d["object"], d["session"]) for d in report["disagreements"]} == differ
    assert len(report["disagreements"]) == len(differ) <= 8
    # ours: each object's move count is the MOVEs of its events row
    for name, o in objects.items():
        assert o["moves_ours"] == sum("MOVE" in _scored(e) for e in o["events_ours"]), name
    # our volatility ranks the objects roughly as theirs does (measured rho 0.59)
    assert report["volatility_spearman"] is not None and report["volatility_spearman"] >= 0.3
    claims = {q["claim"]: q for q in report["qualitative"]}
    assert set(claims) == {
        "scissors first appear at session 3",
        "brown basket moved most",
        "printer is a usable landmark",
    }
    assert all(q["agrees"] for q in claims.values()), claims
    assert claims["scissors first appear at session 3"]["answer"] == {"session": 3}
    text = format_report({"environments": [report]})
    assert "lab-l (visual embeddings from the frames): event agreement F1" in text
    assert f"{len(differ)} event disagreements" in text
    written = write_replay_plots({"environments": [report]}, tmp_path / "plots")
    assert [p.name for p in written] == ["replay-volatility.png"]
    assert written[0].read_bytes().startswith(b"\x89PNG")
