"""`--plots`: every PNG is written, non-empty and a real PNG, for a lab and a parking scenario."""

from __future__ import annotations

from pathlib import Path

from ltmem.evals.harness import evaluate
from ltmem.evals.plots import write_plots
from ltmem.evals.simulate import simulate, write_simulation

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_evaluation_plots_are_written_as_png_files(tmp_path: Path) -> None:
    lab, parking = tmp_path / "lab", tmp_path / "parking"
    write_simulation(simulate(2, objects=8, sessions=6), lab)
    write_simulation(simulate(2, scene="parking", sessions=5), parking)
    evaluation = evaluate([lab, parking], ["full", "geometric"], tmp_path / "work", questions=False, use_chroma=False)
    written = write_plots(evaluation, tmp_path / "plots")
    names = {p.name for p in written}
    assert {"metrics.png", "volatility.png", "timeline.png", "occupancy.png"} <= names
    assert any(n.startswith("object-") for n in names)
    for path in written:
        data = path.read_bytes()
        assert len(data) > 5000, f"{path.name} is suspiciously small"
        assert data.startswith(PNG_MAGIC), f"{path.name} is not a PNG"
