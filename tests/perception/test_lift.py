"""Lifting masks to 3-D objects on small rendered scenes with known truth."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ltmem.evals.render import RenderConfig, render_scene
from ltmem.evals.synthetic import make_scene
from ltmem.ingestion.session_files import validate_document
from ltmem.perception.lift import lift_recording
from ltmem.perception.observations import coverage_boxes, object_geometry, session_document
from ltmem.perception.recording import Recording

W, H, FRAMES = 240, 180, 16


@pytest.fixture(scope="module")
def single(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("single")
    scene = make_scene(objects=6, sessions=1, seed=4)
    paths = render_scene(scene, out, seed=4, width=W, height=H, frames_per_session=FRAMES)
    return paths[0], json.loads((out / "anchors.json").read_text())["sessions"][0]


@pytest.fixture(scope="module")
def fragmented(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("fragmented")
    scene = make_scene(objects=5, sessions=1, seed=6)
    cfg = RenderConfig(fragment_rate=1.0, miss_rate=0.0)
    paths = render_scene(scene, out, seed=6, width=W, height=H, frames_per_session=FRAMES, config=cfg)
    return paths[0], json.loads((out / "anchors.json").read_text())["sessions"][0]


def _errors(objects: list, truth: dict) -> list[float]:
    errs = []
    for obj in objects:
        c, _, _ = object_geometry(obj.points_local)
        t = next(o for o in truth["objects"] if o["label"] == obj.label)
        errs.append(float(np.linalg.norm(np.subtract(c, t["position"]))))
    return errs


def test_lifting_recovers_centroids_within_a_few_centimetres(single: tuple[Path, dict]) -> None:
    path, truth = single
    lifted = lift_recording(Recording(path))
    seen = [o for o in truth["objects"] if o["frames_visible"] >= 3]
    assert sorted(o.label for o in lifted.objects) == sorted(o["label"] for o in seen)
    errs = _errors(lifted.objects, truth)
    assert float(np.median(errs)) < 0.06
    assert max(errs) < 0.15


def test_fragmented_masks_merge_into_one_observation_per_object(fragmented: tuple[Path, dict]) -> None:
    path, truth = fragmented
    rec = Recording(path)
    # every visible object's mask is split in two ids with the same label in every frame
    frame = rec.frame(0)
    labels = [d.label for d in frame.detections.values()]
    assert len(labels) > len(set(labels))
    lifted = lift_recording(rec)
    labels_out = [o.label for o in lifted.objects]
    assert len(labels_out) == len(set(labels_out))
    assert set(labels_out) == {o["label"] for o in truth["objects"] if o["frames_visible"] >= 3}
    assert float(np.median(_errors(lifted.objects, truth))) < 0.06


def test_objects_record_frames_confidence_and_embedding(single: tuple[Path, dict]) -> None:
    path, _ = single
    lifted = lift_recording(Recording(path))
    for obj in lifted.objects:
        assert 1 <= len(obj.frames) <= FRAMES
        assert 0 < obj.confidence <= 1
        assert obj.embedding is not None and abs(float(np.linalg.norm(obj.embedding)) - 1) < 1e-5


def test_session_document_is_valid_and_covers_the_objects(single: tuple[Path, dict]) -> None:
    path, truth = single
    lifted = lift_recording(Recording(path))
    doc = session_document(lifted, np.eye(4))
    validate_document(doc, "generated")
    boxes = np.array(doc["coverage"]["boxes"])
    for obs in doc["observations"]:
        c = np.array(obs["centroid"])
        assert np.any(np.all((boxes[:, :3] <= c) & (c <= boxes[:, 3:]), axis=1)), obs["label"]
        assert obs["volume"] > 0 and len(obs["extent"]) == 3
    assert doc["session"]["index"] == 1 and doc["environment"] == "synthetic"


def test_coverage_excludes_space_no_ray_reached() -> None:
    origins = np.zeros((4, 3))
    ends = np.array([[2.0, 0.1, 0.1], [2.0, 0.2, 0.1], [2.0, 0.3, 0.2], [1.0, 0.1, 0.1]])
    boxes = np.array(coverage_boxes(origins, ends, voxel_m=0.5, beyond_m=0.3))
    inside = lambda p: bool(np.any(np.all((boxes[:, :3] <= p) & (p <= boxes[:, 3:]), axis=1)))  # noqa: E731
    assert inside(np.array([1.5, 0.2, 0.1])) and inside(np.array([2.2, 0.2, 0.1]))
    assert not inside(np.array([0.2, 3.0, 0.1])) and not inside(np.array([4.0, 0.2, 0.1]))


def test_low_score_detections_are_ignored(single: tuple[Path, dict]) -> None:
    from ltmem.perception.lift import LiftConfig

    path, _ = single
    lifted = lift_recording(Recording(path), config=replace(LiftConfig(), min_score=0.99))
    assert lifted.objects == []


def test_object_geometry_of_a_yawed_box_is_its_centre_and_volume() -> None:
    from ltmem.perception.geometry import rot_z

    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.5, 0.5, (4000, 3))
    face = rng.integers(0, 3, 4000)  # surface points: two visible side faces (x = -0.5, y = -0.5) and the top
    pts[face == 0, 0] = -0.5
    pts[face == 1, 1] = -0.5
    pts[face == 2, 2] = 0.5
    pts = (pts * [0.8, 0.4, 0.6]) @ rot_z(0.6).T + [2.0, 1.0, 0.3]
    c, v, e = object_geometry(pts)
    assert np.allclose(c, [2.0, 1.0, 0.3], atol=0.01)
    assert abs(v - 0.8 * 0.4 * 0.6) < 0.01
    assert e[2] == pytest.approx(0.6, abs=0.01)
