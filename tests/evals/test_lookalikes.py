"""Look-alike replays of the authors' labs: two objects observed under one label, the authors' events still the
truth (the replays themselves skip without the demo data)."""

from __future__ import annotations

from pathlib import Path

from ltmem.evals import ltmem_demo
from ltmem.evals.lookalikes import format_look_alikes, pairs, summarise
from ltmem.evals.replay import documents, relabelled, replay_environment


def test_every_pair_of_a_labs_objects_is_replayed_once() -> None:
    memory = {"objects": {"sofa": {}, "chair": {}, "printer": {}}}
    assert pairs(memory) == [("chair", "printer"), ("chair", "sofa"), ("printer", "sofa")]


def test_relabelling_renames_only_the_named_objects_and_leaves_the_documents_as_they_were() -> None:
    docs = [
        {
            "session": {"index": 1},
            "observations": [
                {"id": "s1/sofa", "label": "sofa", "centroid": [1.0, 0.0, 0.0], "embedding": [1.0, 0.0]},
                {"id": "s1/chair", "label": "chair", "centroid": [0.0, 2.0, 0.0]},
            ],
        }
    ]
    out = relabelled(docs, {"sofa": "chair"})
    assert [o["label"] for o in out[0]["observations"]] == ["chair", "chair"]
    assert out[0]["observations"][0] == {**docs[0]["observations"][0], "label": "chair"}
    assert out[0]["observations"][1] == docs[0]["observations"][1]
    assert [o["label"] for o in docs[0]["observations"]] == ["sofa", "chair"]


def _row(env: str, a: str, b: str, image: float, none: float, tracks: int = 10) -> dict[str, object]:
    return {
        "environment": env,
        "objects": [a, b],
        "label": a,
        "image": {"f1": image, "tracks": tracks, "held": []},
        "none": {"f1": none, "tracks": 10, "held": []},
    }


def test_the_summary_counts_the_pairs_where_images_agree_less_and_names_the_worst() -> None:
    rows = [
        _row("lab-l", "chair", "sofa", 0.80, 0.88, tracks=11),
        _row("lab-l", "chair", "printer", 0.88, 0.88),
        _row("lab-l", "printer", "sofa", 0.90, 0.85),
        _row("lab-l", "bin", "sofa", 0.70, 0.72, tracks=12),
    ]
    s = summarise(rows, {"lab-l": 10, "lab-s": 10})["lab-l"]
    assert (s["pairs"], s["image_worse"], s["image_better"], s["max_tracks_image"]) == (4, 2, 1, 12)
    assert s["worst"]["objects"] == ["chair", "sofa"]
    assert abs(s["worst"]["gap"] + 0.08) < 1e-9
    assert abs(s["f1_image"] - 0.82) < 1e-9 and abs(s["f1_none"] - 0.8325) < 1e-9
    text = format_look_alikes({"pairs": rows, "summary": summarise(rows, {"lab-l": 10})})
    assert "2 / 1" in text and "chair + sofa as 'chair': 0.800 against 0.880 (11 tracks)" in text
    assert "printer + sofa" not in text.split("label + geometry:")[1]  # only the pairs that lost are listed


def test_two_unmoved_objects_of_one_label_are_never_confused(demo_data: Path, tmp_path: Path) -> None:
    # The printer and the sofa never move (their run): under one label, each stays its own track, so the replay
    # agrees with the authors exactly as the plain replay does, with images and without.
    for mode in ("image", "none"):
        plain = replay_environment("lab-l", demo_data, tmp_path / f"plain-{mode}", mode, questions=False)
        docs = relabelled(documents("lab-l", demo_data, mode), {"sofa": "printer"})
        alike = replay_environment("lab-l", demo_data, tmp_path / f"alike-{mode}", mode, docs, questions=False)
        assert alike["tracks"] == plain["tracks"] == len(ltmem_demo.load_memory("lab-l", demo_data)["objects"])
        assert alike["event_agreement"] == plain["event_agreement"]


def test_the_look_alike_plot_is_a_png_per_run(tmp_path: Path) -> None:
    from ltmem.evals.plots import plot_look_alikes

    rows = [_row("lab-s", "fridge", "sofa", 0.80, 0.83), _row("lab-l", "chair", "sofa", 0.88, 0.88)]
    path = plot_look_alikes({"pairs": rows, "summary": summarise(rows, {"lab-s": 10, "lab-l": 10})}, tmp_path / "p.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
