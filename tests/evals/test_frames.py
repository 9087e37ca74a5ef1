"""A scene written y up is remembered as the same scene written z up: the memory learns its vertical axis."""

from __future__ import annotations

from pathlib import Path

from ltmem.evals import scoring
from ltmem.evals.simulate import simulate, write_simulation


def test_a_y_up_scene_is_remembered_as_its_z_up_self(tmp_path: Path) -> None:
    runs = {}
    for up in ("z", "y"):
        write_simulation(simulate(2, misalign_yaw_deg=6.0, up_axis=up), tmp_path / up)
        scenario = scoring.load_scenario(tmp_path / up)
        runs[up] = scoring.run_method(scenario, "full", tmp_path / f"mem-{up}", use_chroma=False, questions=False)
    z, y = runs["z"], runs["y"]
    misaligned = set(simulate(2, misalign_yaw_deg=6.0).ground_truth["misaligned_sessions"])
    held = {up: {s["index"] for s in run.export["sessions"] if s["held"]} for up, run in runs.items()}
    # The yaw turns about y in the y-up frame and is held there as it is in the z-up one.
    assert held["y"] == held["z"] == misaligned
    assert y.events.f1 == z.events.f1
    assert [(e["type"], e["session"]) for e in y.export["events"]] == [
        (e["type"], e["session"]) for e in z.export["events"]
    ]
