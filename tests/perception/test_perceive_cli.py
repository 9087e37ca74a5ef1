"""`ltmem perceive` end to end on rendered recordings, and the renderer's output."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from ltmem.cli import main
from ltmem.evals.render import render_scene
from ltmem.evals.synthetic import make_scene
from ltmem.ingestion.session_files import load_session


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("recordings")
    render_scene(make_scene(objects=6, sessions=2, seed=11), out, seed=11, width=200, height=150, frames_per_session=12)
    return out


def test_render_writes_one_recording_per_session_and_the_true_anchors(recordings: Path) -> None:
    truth = json.loads((recordings / "anchors.json").read_text())
    assert [s["index"] for s in truth["sessions"]] == [1, 2]
    assert np.allclose(truth["sessions"][0]["world_from_local"], np.eye(4))
    assert not np.allclose(truth["sessions"][1]["world_from_local"], np.eye(4))
    for s in truth["sessions"]:
        root = recordings / s["path"]
        assert (root / "session.json").is_file() and (root / "poses.txt").is_file()
        assert len(list((root / "rgb").glob("*.png"))) == 12 and len(list((root / "masks").glob("*.json"))) == 12
        assert {o["object_id"] for o in s["objects"]} == {f"obj{k:02d}" for k in range(6)}


def test_render_is_reproducible_from_the_seed(tmp_path: Path) -> None:
    scene = make_scene(objects=3, sessions=1, seed=2)
    a = render_scene(scene, tmp_path / "a", seed=7, width=80, height=60, frames_per_session=3)[0]
    b = render_scene(scene, tmp_path / "b", seed=7, width=80, height=60, frames_per_session=3)[0]
    for rel in ("poses.txt", "masks/000002.json", "depth/000001.png", "rgb/000000.png"):
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_render_of_ten_sessions_is_fast(tmp_path: Path) -> None:
    start = time.perf_counter()
    render_scene(
        make_scene(objects=8, sessions=10, seed=3), tmp_path, seed=3, width=160, height=120, frames_per_session=6
    )
    assert time.perf_counter() - start < 30


def test_perceive_writes_valid_session_files_and_a_report(recordings: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["perceive", str(recordings), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "session 1" in printed and "session 2" in printed and "alignment report" in printed
    files = sorted(out.glob("*.json"))
    names = [f.name for f in files]
    assert names == ["alignment-report.json", "synthetic.s001.json", "synthetic.s002.json"]
    for f in files[1:]:
        loaded = load_session(f)
        assert loaded.session.observations and loaded.document["coverage"]["boxes"]
        meta = loaded.document["session"]["metadata"]["perception"]
        assert meta["embedder"] == "classical-hsv-lab-v2" and meta["alignment"]["flagged"] is False
        dims = {len(o["embedding"]) for o in loaded.document["observations"]}
        assert dims == {meta["embedding_dim"]}
    report = json.loads((out / "alignment-report.json").read_text())
    assert set(report["environments"]["synthetic"]["sessions"]) == {"1", "2"}


def test_perceive_with_a_bad_recording_fails_cleanly_and_writes_nothing(
    recordings: Path, tmp_path: Path, capsys
) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(recordings / "session-002", bad)
    (bad / "depth" / "000003.png").unlink()
    out = tmp_path / "out"
    assert main(["perceive", str(recordings / "session-001"), str(bad), "--out", str(out), "-q"]) == 1
    err = capsys.readouterr().err
    assert "000003.png" in err and "depth" in err
    assert not out.exists()


def test_perceive_rejects_two_recordings_with_one_index(recordings: Path, tmp_path: Path, capsys) -> None:
    twin = tmp_path / "twin"
    shutil.copytree(recordings / "session-001", twin)
    assert main(["perceive", str(recordings / "session-001"), str(twin), "--out", str(tmp_path / "o"), "-q"]) == 1
    assert "index" in capsys.readouterr().err


def test_perceive_with_an_onnx_embedder(recordings: Path, tmp_path: Path) -> None:
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    weight = numpy_helper.from_array(np.random.default_rng(0).normal(size=(6, 3, 3, 3)).astype(np.float32), "w")
    graph = helper.make_graph(
        [
            helper.make_node("Conv", ["x", "w"], ["c"], pads=[1, 1, 1, 1]),
            helper.make_node("GlobalAveragePool", ["c"], ["g"]),
            helper.make_node("Flatten", ["g"], ["y"], axis=1),
        ],
        "enc",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, 32, 32])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 6])],
        initializer=[weight],
    )
    model_proto = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model_proto.ir_version = 8
    model = tmp_path / "enc.onnx"
    onnx.save(model_proto, str(model))
    out = tmp_path / "out"
    assert main(["perceive", str(recordings / "session-001"), "--out", str(out), "-q", "--onnx-model", str(model)]) == 0
    doc = load_session(out / "synthetic.s001.json").document
    assert doc["session"]["metadata"]["perception"]["embedder"] == "onnx:enc.onnx"
    assert {len(o["embedding"]) for o in doc["observations"]} == {6}


def test_perceive_can_save_a_crop_per_observation(recordings: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["perceive", str(recordings / "session-001"), "--out", str(out), "-q", "--images"]) == 0
    doc = load_session(out / "synthetic.s001.json").document
    for obs in doc["observations"]:
        assert obs["image"].startswith("frames/synthetic/S1/") and (out / obs["image"]).is_file()


def test_perceive_flags_a_session_it_cannot_register_in_its_file(recordings: Path, tmp_path: Path, capsys) -> None:
    stranger = make_scene(objects=6, sessions=3, seed=21, room_m=(4.0, 7.0, 2.5))  # same environment name
    stranger.sessions = stranger.sessions[2:]
    render_scene(stranger, tmp_path / "rec", seed=21, width=200, height=150, frames_per_session=12)
    out = tmp_path / "out"
    code = main(["perceive", str(recordings / "session-001"), str(tmp_path / "rec" / "session-003"), "--out", str(out)])
    assert code == 0
    assert "FLAGGED" in capsys.readouterr().out
    align = load_session(out / "synthetic.s003.json").document["session"]["metadata"]["perception"]["alignment"]
    assert align["flagged"] is True and align["status"] == "unregistered"


def test_render_accepts_the_simulators_scene(tmp_path: Path) -> None:
    from ltmem.evals.simulate import simulate

    scene = simulate(3, sessions=3, misaligned=0).scene
    paths = render_scene(scene, tmp_path, seed=3, width=80, height=60, frames_per_session=3)
    assert [p.name for p in paths] == ["session-001", "session-002", "session-003"]
    truth = json.loads((tmp_path / "anchors.json").read_text())
    assert truth["environment"] == scene.environment and len(truth["sessions"]) == 3
