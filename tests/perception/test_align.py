"""Multi-session Sim(3) alignment on rendered sessions with known anchors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ltmem.evals.render import render_scene
from ltmem.evals.synthetic import make_scene
from ltmem.perception.align import align_sessions, register_pair
from ltmem.perception.geometry import from_gtsam, make_sim3, rot_z, sim3_error, to_gtsam, umeyama
from ltmem.perception.lift import LiftedSession, lift_recording
from ltmem.perception.recording import Recording

W, H, FRAMES = 240, 180, 16


@pytest.fixture(scope="module")
def sessions(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[LiftedSession], dict]:
    out = tmp_path_factory.mktemp("align")
    scene = make_scene(objects=8, sessions=3, seed=5)
    paths = render_scene(scene, out, seed=5, width=W, height=H, frames_per_session=FRAMES)
    truth = json.loads((out / "anchors.json").read_text())
    return [lift_recording(Recording(p)) for p in paths], truth


@pytest.fixture(scope="module")
def stranger(tmp_path_factory: pytest.TempPathFactory) -> LiftedSession:
    """A session recorded in a different room, which no registration can place in the first one."""
    out = tmp_path_factory.mktemp("stranger")
    scene = make_scene(objects=8, sessions=1, seed=9, room_m=(4.0, 7.0, 2.5), environment="elsewhere")
    lifted = lift_recording(
        Recording(render_scene(scene, out, seed=9, width=W, height=H, frames_per_session=FRAMES)[0])
    )
    lifted.recording.index = 4
    return lifted


def test_gtsam_conversion_keeps_the_similarity() -> None:
    m = make_sim3(rot_z(0.7), (1.0, -2.0, 0.5), 1.7)
    assert np.allclose(from_gtsam(to_gtsam(m)), m)
    g = to_gtsam(m)
    p = np.array([0.3, 0.2, 0.1])
    assert np.allclose(g.transformFrom(p), m[:3, :3] @ p + m[:3, 3])


def test_umeyama_recovers_a_similarity_exactly() -> None:
    m = make_sim3(rot_z(-1.2), (0.4, 0.1, -3.0), 0.6)
    pts = np.random.default_rng(1).normal(size=(10, 3))
    assert np.allclose(umeyama(pts, pts @ m[:3, :3].T + m[:3, 3]), m)


def test_alignment_recovers_the_true_anchors(sessions: tuple[list[LiftedSession], dict]) -> None:
    lifted, truth = sessions
    result = align_sessions(lifted)
    assert any(abs(s["scale_local_per_world"] - 1) > 0.1 for s in truth["sessions"])  # one monocular-like session
    for tr in truth["sessions"]:
        sa = result.sessions[tr["index"]]
        assert not sa.flagged, (tr["index"], sa.status)
        pts = lifted[tr["index"] - 1].scene_points[::10]
        err = sim3_error(sa.world_from_local, np.array(tr["world_from_local"]), pts)
        assert err["points_mean"] < 0.03, (tr["index"], err)
        assert err["rotation_deg"] < 1.0 and err["scale_rel"] < 0.01, (tr["index"], err)
    assert result.sessions[1].status == "gauge" and np.allclose(result.sessions[1].world_from_local, np.eye(4))
    report = result.report()
    assert set(report["sessions"]) == {"1", "2", "3"} and all(p["accepted"] for p in report["pairs"])


def test_cloud_registration_alone_recovers_a_session_without_objects(
    sessions: tuple[list[LiftedSession], dict],
) -> None:
    lifted, truth = sessions
    bare = LiftedSession(**{**lifted[1].__dict__, "objects": []})
    pair = register_pair(lifted[0], bare)
    assert pair.accepted and pair.method == "fpfh"
    err = sim3_error(pair.transform, np.array(truth["sessions"][1]["world_from_local"]), bare.scene_points[::10])
    assert err["points_mean"] < 0.03 and err["rotation_deg"] < 1.0


def test_a_session_that_cannot_be_registered_is_flagged(
    sessions: tuple[list[LiftedSession], dict], stranger: LiftedSession
) -> None:
    lifted, _ = sessions
    result = align_sessions([*lifted[:2], stranger])
    assert result.sessions[4].status == "unregistered" and result.sessions[4].flagged
    assert not result.sessions[2].flagged
    rejected = [p for p in result.pairs if p.source == 4]
    assert rejected and not any(p.accepted for p in rejected) and all(p.reason for p in rejected)
    assert result.report()["sessions"]["4"]["flagged"] is True


def test_a_chosen_gauge_fixes_the_world_frame(sessions: tuple[list[LiftedSession], dict]) -> None:
    lifted, truth = sessions
    result = align_sessions(lifted[:2], gauge=2)
    assert np.allclose(result.sessions[2].world_from_local, np.eye(4))
    a1, a2 = (np.array(truth["sessions"][k]["world_from_local"]) for k in (0, 1))
    expected = np.linalg.inv(a2) @ a1
    err = sim3_error(result.sessions[1].world_from_local, expected, lifted[0].scene_points[::10])
    assert err["points_mean"] < 0.03


def test_keyframe_world_poses_follow_anchor_and_odometry(sessions: tuple[list[LiftedSession], dict]) -> None:
    lifted, truth = sessions
    result = align_sessions(lifted[:2])
    for ls in lifted[:2]:
        sa = result.sessions[ls.recording.index]
        assert sa.keyframes_world is not None and len(sa.keyframes_world) == len(ls.recording)
        assert sa.odometry_residual_m < 1e-3
        expected = sa.world_from_local @ ls.recording.poses
        assert np.allclose(sa.keyframes_world[:, :3, 3], expected[:, :3, 3], atol=1e-3)
        # the camera centres land where the renderer put them, in the world frame
        true_anchor = np.array(truth["sessions"][ls.recording.index - 1]["world_from_local"])
        assert np.abs(sa.keyframes_world[:, :3, 3] - (true_anchor @ ls.recording.poses)[:, :3, 3]).max() < 0.05


def test_a_session_without_depth_is_flagged_not_fatal(sessions: tuple[list[LiftedSession], dict]) -> None:
    lifted, _ = sessions
    empty = LiftedSession(**{**lifted[1].__dict__, "scene_points": np.zeros((0, 3), np.float32), "objects": []})
    result = align_sessions([lifted[0], empty])
    assert result.sessions[2].status == "unregistered"
    assert "too few points" in result.pairs[0].reason


def test_of_two_contradicting_pairs_the_one_fewer_objects_agree_with_is_dropped() -> None:
    # A symmetric room: session 3 registers to the gauge the wrong way round (3 objects agree, the clouds fit
    # well) and to session 2 correctly (7 objects agree). The flipped pair must go, whatever the residuals say.
    import open3d as o3d

    from ltmem.perception.align import AlignConfig, PairResult, _Geom, _solve

    cfg = AlignConfig()
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.random.default_rng(2).uniform(0, 6, (200, 3))))
    geoms = {i: _Geom(i, 1.0, cloud, [], np.zeros((0, 3)), cfg) for i in (1, 2, 3)}
    a2 = make_sim3(rot_z(0.3), (1.0, 0.5, 0.0), 1.0)
    a3 = make_sim3(rot_z(-0.8), (-0.5, 2.0, 0.0), 1.0)
    flip = make_sim3(rot_z(np.pi), (6.0, 6.0, 0.0), 1.0)
    pairs = [
        PairResult(1, 2, a2, 0.95, 0.01, "objects", 8, True),
        PairResult(1, 3, flip @ a3, 0.97, 0.01, "fpfh", 3, True),
        PairResult(2, 3, np.linalg.inv(a2) @ a3, 0.95, 0.01, "objects", 7, True),
    ]
    anchors, _ = _solve([1, 2, 3], 1, pairs, geoms, cfg)
    assert not pairs[1].accepted and pairs[0].accepted and pairs[2].accepted
    assert np.allclose(anchors[3], a3, atol=1e-3)
