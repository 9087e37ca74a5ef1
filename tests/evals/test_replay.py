"""Replay of the authors' demo memories with visual embeddings: the agreement report (skips without the data)."""

from __future__ import annotations

from pathlib import Path

from ltmem.evals import ltmem_demo
from ltmem.evals.plots import write_replay_plots
from ltmem.evals.replay import authors_truth, format_report, replay_environment


def test_authors_output_becomes_ground_truth_with_their_events(demo_data: Path) -> None:
    truth = authors_truth("lab-s", ltmem_demo.load_memory("lab-s", demo_data))
    dog = sorted((e["session"], e["type"]) for e in truth["events"] if e["object"] == "robot dog")
    assert dog == [(1, "APPEAR"), (6, "MOVE"), (9, "MOVE")]
    assert truth["observations"]["s1/robot-dog"] == "robot dog"


def test_lab_l_replay_reports_agreement_moves_volatility_and_the_papers_claims(demo_data: Path, tmp_path: Path) -> None:
    report = replay_environment("lab-l", demo_data, tmp_path / "mem", "image")
    agreement = report["event_agreement"]
    assert agreement["theirs"] == 26
    assert 0.0 < agreement["f1"] <= 1.0
    assert {o["object"] for o in report["objects"]} >= {"brown basket", "printer", "scissor"}
    assert all(o["moves_theirs"] >= 0 and o["moves_ours"] >= 0 for o in report["objects"])
    assert report["volatility_spearman"] is not None and -1.0 <= report["volatility_spearman"] <= 1.0
    claims = {q["claim"]: q for q in report["qualitative"]}
    assert set(claims) == {"scissors first appear at session 3", "brown basket moved most",
                           "printer is a usable landmark"}
    assert claims["printer is a usable landmark"]["agrees"]
    for d in report["disagreements"]:
        assert d["theirs"] != d["ours"]
    text = format_report({"environments": [report]})
    assert "lab-l (visual embeddings from the frames): event agreement F1" in text
    written = write_replay_plots({"environments": [report]}, tmp_path / "plots")
    assert [p.name for p in written] == ["replay-volatility.png"]
    assert written[0].read_bytes().startswith(b"\x89PNG")
