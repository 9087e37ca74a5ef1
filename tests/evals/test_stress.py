"""The robustness suite: the naive tracker on hand-made cases, the suite's pieces, and `ltmem eval --stress`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from ltmem.cli import main
from ltmem.errors import InputError
from ltmem.evals import stress
from ltmem.evals.baselines import naive_export
from ltmem.evals.independent import generate
from ltmem.evals.metrics import event_score
from ltmem.evals.simulate import simulate, write_simulation

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _doc(index: int, observations: list[tuple[str, str, list[float]]], boxes: list[list[float]] | None = None) -> dict:
    doc: dict[str, Any] = {
        "schema": "ltmem.session/v1",
        "environment": "lab",
        "session": {"index": index, "id": f"S{index}"},
        "observations": [{"id": i, "label": label, "centroid": c} for i, label, c in observations],
    }
    if boxes is not None:
        doc["coverage"] = {"boxes": boxes}
    return doc


def _events(export: dict[str, Any]) -> list[tuple[str, int, str]]:
    return [(e["track_id"], e["session"], e["type"]) for e in export["events"]]


def test_naive_calls_a_small_displacement_none_and_one_beyond_the_threshold_a_move() -> None:
    export = naive_export(
        [
            _doc(1, [("1/a", "chair", [0, 0, 0]), ("1/b", "mug", [3, 0, 0])]),
            _doc(2, [("2/a", "chair", [0.4, 0, 0]), ("2/b", "mug", [3.6, 0, 0])]),
        ]
    )
    assert _events(export) == [
        ("N0001", 1, "APPEAR"),
        ("N0002", 1, "APPEAR"),
        ("N0001", 2, "NONE"),
        ("N0002", 2, "MOVE"),
    ]
    assert [t["observation_ids"] for t in export["tracks"]] == [["1/a", "2/a"], ["1/b", "2/b"]]
    assert (
        naive_export([_doc(1, [("1/b", "mug", [3, 0, 0])]), _doc(2, [("2/b", "mug", [3.6, 0, 0])])], threshold_m=1.0)[
            "events"
        ][-1]["type"]
        == "NONE"
    )


def test_naive_remembers_what_left_so_a_return_reappears_on_the_same_track() -> None:
    export = naive_export(
        [
            _doc(1, [("1/a", "mug", [0, 0, 0])]),
            _doc(2, []),
            _doc(3, [("3/a", "mug", [2, 0, 0])]),
            _doc(4, [("4/a", "mug", [2, 0, 0])]),
        ]
    )
    assert _events(export) == [
        ("N0001", 1, "APPEAR"),
        ("N0001", 2, "DISAPPEAR"),
        ("N0001", 3, "REAPPEAR"),
        ("N0001", 4, "NONE"),
    ]
    assert len(export["tracks"]) == 1


def test_naive_keeps_a_track_whose_place_was_not_observed() -> None:
    export = naive_export(
        [
            _doc(1, [("1/a", "mug", [0, 0, 0])]),
            _doc(2, [], boxes=[[5, 5, -1, 6, 6, 1]]),
            _doc(3, [("3/a", "mug", [0.1, 0, 0])]),
        ]
    )
    assert _events(export) == [("N0001", 1, "APPEAR"), ("N0001", 3, "NONE")]


def test_naive_pairs_nearest_first_over_present_and_absent_tracks_of_the_lower_cased_label() -> None:
    export = naive_export(
        [
            _doc(1, [("1/a", "Mug", [0, 0, 0]), ("1/b", "mug", [5, 0, 0])]),
            _doc(2, [("2/b", "MUG", [5, 0, 0])]),  # the first mug left
            # the first mug is back near its place, the second one stayed, and a third one arrives
            _doc(3, [("3/a", "mug", [0.2, 0, 0]), ("3/b", "mug", [5.1, 0, 0]), ("3/c", "mug", [9, 0, 0])]),
            _doc(4, [("4/a", "mugs", [0.2, 0, 0])]),  # another label: exact keys, no plural folding
        ]
    )
    assert _events(export) == [
        ("N0001", 1, "APPEAR"),
        ("N0002", 1, "APPEAR"),
        ("N0001", 2, "DISAPPEAR"),
        ("N0002", 2, "NONE"),
        ("N0001", 3, "REAPPEAR"),
        ("N0002", 3, "NONE"),
        ("N0003", 3, "APPEAR"),
        ("N0001", 4, "DISAPPEAR"),
        ("N0002", 4, "DISAPPEAR"),
        ("N0003", 4, "DISAPPEAR"),
        ("N0004", 4, "APPEAR"),
    ]
    assert {t["label"] for t in export["tracks"]} == {"mug", "mugs"}
    assert [s["held"] for s in export["sessions"]] == [False] * 4


def test_the_naive_export_is_scored_by_the_metrics_like_a_memory() -> None:
    result = simulate(2)
    export = naive_export(result.sessions)
    score = event_score(export, result.ground_truth)
    assert score.actual == len(result.ground_truth["events"])
    assert 0 < score.true_positives <= score.predicted
    assert {o for t in export["tracks"] for o in t["observation_ids"]} == set(result.ground_truth["observations"])


def test_no_appearance_removes_every_embedding_and_image_and_nothing_else(tmp_path: Path) -> None:
    doc = _doc(1, [("1/a", "mug", [0, 0, 0])])
    doc["observations"][0].update(embedding=[0.1, 0.2], image="crops/a.png", confidence=0.9)
    plain = stress.strip_appearance(doc)
    assert plain["observations"] == [{"id": "1/a", "label": "mug", "centroid": [0, 0, 0], "confidence": 0.9}]
    assert "embedding" in doc["observations"][0], "the input is left as it was"
    write_simulation(simulate(1, sessions=4), tmp_path / "s")
    stress._write_plain(tmp_path / "s", tmp_path / "p")
    assert (tmp_path / "p" / "ground_truth.json").read_bytes() == (tmp_path / "s" / "ground_truth.json").read_bytes()
    for path in (tmp_path / "p" / "sessions").glob("*.json"):
        assert all("embedding" not in o for o in json.loads(path.read_text())["observations"])


def test_integrity_counts_caught_misaligned_and_held_healthy_sessions() -> None:
    truth = {"environment": "lab", "sessions": 5, "misaligned_sessions": [2, 4]}
    export = {"sessions": [{"environment": "lab", "index": i, "held": i in (2, 5)} for i in range(1, 6)]}
    assert stress.integrity(export, truth) == {"misaligned": 2, "caught": 1, "healthy": 3, "healthy_held": 1}


def test_the_suite_covers_every_family_the_issue_names_with_valid_options() -> None:
    names = [f.name for f in stress.FAMILIES]
    assert names == [
        "default",
        "appearance",
        "clip-like",
        "labels",
        "shift",
        "yaw",
        "gross",
        "y up",
        "two misaligned",
        "moves",
        "unobserved",
        "twins",
        "scale",
        "noise",
        "combined",
        "independent",
        "independent frames",
    ]
    for family in stress.FAMILIES:
        assert 1 <= len(family.levels) <= 4
        assert sum(lv.quick for lv in family.levels) == 1, "--quick keeps one level per family"
        for level in family.levels:
            if level.generator == "independent":
                generate(1, **level.options)
                continue
            sessions = 6 if level.options.get("misaligned", 1) <= 2 else 10  # room for three, never in a row
            simulate(1, sessions=sessions, **level.options)  # every level's options are accepted
    assert 2 in {lv.options.get("misaligned") for f in stress.FAMILIES for lv in f.levels}
    shifts = [lv.options["misalign_shift_m"] for lv in stress.FAMILIES[4].levels]
    yaws = [lv.options["misalign_yaw_deg"] for lv in stress.FAMILIES[5].levels]
    assert (min(shifts), max(shifts), min(yaws), max(yaws)) == (0.3, 3.0, 2.0, 15.0)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str, dict[str, Any], Path]:
    out = tmp_path_factory.mktemp("stress")
    import contextlib
    import io

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        code = main(["eval", "--stress", "--quick", "--json", str(out / "s.json"), "--plots", str(out / "plots")])
    return code, buffer.getvalue(), json.loads((out / "s.json").read_text()), out / "plots" / "stress.png"


def test_cli_quick_stress_prints_one_row_per_family_level(quick_run: tuple[int, str, dict[str, Any], Path]) -> None:
    code, text, _, _ = quick_run
    assert code == 0
    lines = text.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("Family"))
    for word in ("Events", "full", "no-appearance", "naive", "Tracks/object", "Misaligned caught", "Healthy held"):
        assert word in lines[header]
    body = lines[header + 2 :]
    rows = body[: body.index("")]
    assert [r.split("  ")[0].strip() for r in rows] == [f.name for f in stress.FAMILIES]
    assert "exact retrieval" in lines[0]


def test_cli_quick_stress_writes_json_for_machines(quick_run: tuple[int, str, dict[str, Any], Path]) -> None:
    _, _, doc, _ = quick_run
    assert doc["suite"] == "ltmem.stress/v1" and doc["seeds"] == [1] and doc["quick"] is True
    assert len(doc["levels"]) == len(stress.FAMILIES)
    for level in doc["levels"]:
        assert set(level["methods"]) == set(stress.STRESS_METHODS)
        for figures in level["methods"].values():
            assert 0.0 <= figures["event_f1"] <= 1.0
            assert figures["events"]["actual"] == level["events"]
        for check in level["integrity"].values():
            assert check["caught"] <= check["misaligned"] and check["healthy_held"] <= check["healthy"]
            assert check["misaligned"] + check["healthy"] == 10
    two = next(lv for lv in doc["levels"] if lv["family"] == "two misaligned")
    assert two["integrity"]["full"]["misaligned"] == 2


def test_cli_quick_stress_writes_the_plot(quick_run: tuple[int, str, dict[str, Any], Path]) -> None:
    _, text, _, png = quick_run
    assert str(png) in text
    data = png.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 5000


def test_a_family_filter_runs_only_the_named_families(tmp_path: Path) -> None:
    report = stress.run_stress(2, quick=True, families=["yaw"], workdir=tmp_path)
    assert [(r.family, r.level, r.seeds) for r in report.results] == [("yaw", "6 deg", [1])]
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("yaw")) == [
        "yaw-6-deg-seed1",
        "yaw-6-deg-seed1-plain",
    ], "--workdir keeps the scenario folders"
    with pytest.raises(InputError, match="unknown stress family yawn"):
        stress.run_stress(1, families=["yawn"])


def test_the_suite_runs_on_the_seeds_listed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Other seeds than the figures were made on: the suite's levels met anew.
    report = stress.run_stress([7, 4, 7], families=["default"], workdir=tmp_path)
    assert [r.seeds for r in report.results] == [[7, 4]]
    assert "2 seeds per level (7, 4)" in stress.format_table(report)
    with pytest.raises(SystemExit):
        main(["eval", "--stress", "--seeds", "2-x"])
    assert "not a seed count or list: '2-x'" in capsys.readouterr().err


def test_cli_stress_rejects_scenario_folders_and_seeds_without_stress(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["eval", "--stress", str(tmp_path)]) == 1
    assert main(["eval", "--seeds", "3", str(tmp_path)]) == 1
    assert main(["eval", "--stress", "--seeds", "0"]) == 1
    assert main(["eval", "--family", "yaw", str(tmp_path)]) == 1
    assert "--seeds" in capsys.readouterr().err
