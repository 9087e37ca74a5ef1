"""The recording format: round trip through the writer and reader; bad recordings name file and field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ltmem.errors import InputError
from ltmem.perception.geometry import make_sim3, rot_z
from ltmem.perception.recording import Intrinsics, Recording, RecordingWriter, matrix_to_tum, tum_to_matrix

INTR = Intrinsics(60.0, 60.0, 31.5, 23.5, 64, 48)


def _write(root: Path, frames: int = 2, pointmaps: bool = False) -> Path:
    w = RecordingWriter(
        root, index=2, intrinsics=INTR, environment="lab", recorded_at="2026-03-02T10:00:00Z", pointmaps=pointmaps
    )
    rng = np.random.default_rng(0)
    for i in range(frames):
        rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
        depth = np.full((48, 64), 2.0)
        ids = np.zeros((48, 64), np.uint16)
        ids[10:20, 10:30] = 7
        pose = make_sim3(rot_z(0.1 * i), (0.5 * i, 0.0, 1.0))
        if pointmaps:
            pts = np.dstack([*np.meshgrid(np.arange(64.0), np.arange(48.0)), np.full((48, 64), 2.0)])
            w.add_frame(rgb, pose, points_camera=pts, instance_ids=ids, detections={7: ("red box", 0.9)})
        else:
            w.add_frame(rgb, pose, depth_m=depth, instance_ids=ids, detections={7: ("red box", 0.9)})
    return root


def test_quaternion_round_trip() -> None:
    m = make_sim3(rot_z(2.5) @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]), (1, 2, 3))
    t, q = matrix_to_tum(m)
    assert np.allclose(tum_to_matrix(t, q), m)


def test_writer_and_reader_round_trip(tmp_path: Path) -> None:
    rec = Recording(_write(tmp_path / "s"))
    assert (rec.index, rec.environment, rec.session_id, len(rec)) == (2, "lab", "S2", 2)
    assert rec.intrinsics == INTR
    f = rec.frame(1)
    assert np.allclose(f.pose_local_from_camera, make_sim3(rot_z(0.1), (0.5, 0.0, 1.0)))
    assert f.rgb_bgr.shape == (48, 64, 3)
    assert np.allclose(f.points_camera[:, :, 2], 2.0)
    assert np.isclose(f.points_camera[23, 63, 0], (63 - 31.5) / 60 * 2.0, atol=1e-5)
    assert f.detections[7].label == "red box" and f.instance_ids is not None and (f.instance_ids == 7).sum() == 200


def test_pointmap_recording_reads_points_directly(tmp_path: Path) -> None:
    rec = Recording(_write(tmp_path / "p", pointmaps=True))
    assert rec.uses_pointmaps
    assert np.allclose(rec.read_points(0)[5, 7], [7.0, 5.0, 2.0])


def test_missing_session_json_names_the_file(tmp_path: Path) -> None:
    root = _write(tmp_path / "s")
    (root / "session.json").unlink()
    with pytest.raises(InputError, match="session.json") as exc:
        Recording(root)
    assert exc.value.file == str(root / "session.json")


def test_missing_intrinsic_names_the_field(tmp_path: Path) -> None:
    root = _write(tmp_path / "s")
    doc = json.loads((root / "session.json").read_text())
    del doc["intrinsics"]["fx"]
    (root / "session.json").write_text(json.dumps(doc))
    with pytest.raises(InputError) as exc:
        Recording(root)
    assert exc.value.field == "intrinsics.fx" and exc.value.file is not None and "session.json" in exc.value.file


def test_bad_index_names_the_field(tmp_path: Path) -> None:
    root = _write(tmp_path / "s")
    doc = json.loads((root / "session.json").read_text())
    doc["index"] = 0
    (root / "session.json").write_text(json.dumps(doc))
    with pytest.raises(InputError) as exc:
        Recording(root)
    assert exc.value.field == "index"


def test_depth_of_wrong_shape_names_file_and_shape(tmp_path: Path) -> None:
    import cv2

    root = _write(tmp_path / "s")
    cv2.imwrite(str(root / "depth" / "000001.png"), np.zeros((10, 10), np.uint16))
    rec = Recording(root)
    with pytest.raises(InputError, match=r"shape \(10, 10\)") as exc:
        rec.frame(1)
    assert exc.value.file is not None and exc.value.file.endswith("depth/000001.png") and exc.value.field == "shape"


def test_depth_that_is_not_uint16_is_rejected(tmp_path: Path) -> None:
    import cv2

    root = _write(tmp_path / "s")
    cv2.imwrite(str(root / "depth" / "000000.png"), np.zeros((48, 64), np.uint8))
    with pytest.raises(InputError, match="uint16") as exc:
        Recording(root).frame(0)
    assert exc.value.field == "dtype"


def test_pointmap_of_wrong_shape_is_rejected(tmp_path: Path) -> None:
    root = _write(tmp_path / "p", pointmaps=True)
    np.save(root / "pointmap" / "000000.npy", np.zeros((48, 64), np.float32))
    with pytest.raises(InputError, match="pointmap") as exc:
        Recording(root).read_points(0)
    assert exc.value.file is not None and exc.value.file.endswith("000000.npy")


def test_bad_pose_line_names_the_line(tmp_path: Path) -> None:
    root = _write(tmp_path / "s")
    lines = (root / "poses.txt").read_text().splitlines()
    lines[2] = "1.0 0 0 0 0 0 1"
    (root / "poses.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="8 numbers") as exc:
        Recording(root)
    assert exc.value.field == "line 3" and exc.value.file is not None and exc.value.file.endswith("poses.txt")


def test_pose_without_image_names_the_missing_file(tmp_path: Path) -> None:
    root = _write(tmp_path / "s")
    (root / "rgb" / "000001.png").unlink()
    with pytest.raises(InputError, match="pose line 2") as exc:
        Recording(root)
    assert exc.value.file is not None and exc.value.file.endswith("rgb/000001.png")


def test_mask_labels_need_a_label(tmp_path: Path) -> None:
    root = _write(tmp_path / "s")
    (root / "masks" / "000000.json").write_text(json.dumps({"7": {"score": 0.5}}))
    with pytest.raises(InputError) as exc:
        Recording(root).frame(0)
    assert exc.value.field == "7.label" and exc.value.file is not None and exc.value.file.endswith("000000.json")


def test_mask_score_out_of_range_is_rejected(tmp_path: Path) -> None:
    root = _write(tmp_path / "s")
    (root / "masks" / "000000.json").write_text(json.dumps({"7": {"label": "box", "score": 3}}))
    with pytest.raises(InputError) as exc:
        Recording(root).frame(0)
    assert exc.value.field == "7.score"


def test_frames_without_masks_are_allowed(tmp_path: Path) -> None:
    root = _write(tmp_path / "s")
    (root / "masks" / "000001.png").unlink()
    (root / "masks" / "000001.json").unlink()
    f = Recording(root).frame(1)
    assert f.instance_ids is None and f.detections == {}


def test_environment_defaults_to_a_clean_parent_name_and_bad_names_are_rejected(tmp_path: Path) -> None:
    root = _write(tmp_path / "my lab (2026)" / "s")
    doc = json.loads((root / "session.json").read_text())
    del doc["environment"]
    (root / "session.json").write_text(json.dumps(doc))
    assert Recording(root).environment == "my-lab-2026"
    doc["environment"] = "no spaces allowed"
    (root / "session.json").write_text(json.dumps(doc))
    with pytest.raises(InputError) as exc:
        Recording(root)
    assert exc.value.field == "environment"
