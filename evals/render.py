"""Synthetic recordings of a simulator scene, ray-cast on the CPU with open3d's RaycastingScene.

`render_scene(scene, out_dir, seed=...)` writes one recording folder per session (the format of
`ltmem.perception.recording`, the input `ltmem perceive` reads) plus `anchors.json` with the truth: each
session's anchor (its local frame to the world, a Sim(3)), and per object and session where it was and how
well it was seen. Rendering a simulator scene is simulation, so it lives with the simulator in `ltmem.evals`.

What is simulated:
- Room (floor, walls, ceiling with procedural texture), a few fixed unlabelled fixtures (same in every
  session, so that registration has static structure), and the session's objects as coloured boxes,
  cylinders and spheres with Lambertian shading.
- A camera trajectory per session: a loop around the room at about 1.5 m looking inwards and down, with
  a random phase and jitter; sessions with coverage boxes look only at those boxes, and depth and masks
  outside them are dropped (the parts of the room the session did not observe).
- Each session in its own local frame: the gauge session (lowest index) is the world frame; the others
  are rotated and translated, and every third one is a monocular-like session with an unknown scale,
  written as pointmaps. A scene misalignment becomes that session's local-frame offset.
- Depth noise growing with distance (quantised to millimetres), colour noise, missed detections, masks
  dilated or eroded by a pixel, fragmented masks (one instance split into two ids with the same label),
  and occlusions between objects.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..perception.geometry import apply, inverse, make_sim3, rot_z
from ..perception.recording import Intrinsics, RecordingWriter
from .scene import Scene, SceneObject, SessionTruth

__all__ = ["RenderConfig", "render_scene", "render_session"]


@dataclass(frozen=True)
class RenderConfig:
    """Noise and camera settings of the renderer."""

    hfov_deg: float = 70.0
    camera_height_m: float = 1.5
    depth_noise_m: float = 0.002
    """Depth noise sigma at 1 m; it grows with the square of the distance."""
    max_depth_m: float = 7.0
    color_noise: float = 4.0
    miss_rate: float = 0.04
    """Probability that a visible object gets no mask in a frame."""
    fragment_rate: float = 0.15
    """Probability that an object's mask is split into two instances with the same label."""
    mask_jitter_rate: float = 0.3
    """Probability that a mask is dilated or eroded by one pixel."""
    min_mask_pixels: int = 80
    perturb_frames: bool = True
    """Give every session but the gauge its own local frame."""
    scale_every: int = 3
    """Every n-th session (by position) is monocular-like: unknown scale, pointmaps (0 = never)."""


def _stable_rng(*parts: Any) -> np.random.Generator:
    digest = hashlib.sha256("|".join(str(p) for p in parts).encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def _box_mesh(size: tuple[float, float, float], centre: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    sx, sy, sz = (max(float(v), 1e-3) for v in size)
    corners = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]) * [sx, sy, sz]
    tris = np.array(
        [
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],  # x faces
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],  # y faces
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],  # z faces
        ]
    )
    return corners @ rot_z(yaw).T + centre, tris


def _cylinder_mesh(size: tuple[float, float, float], centre: np.ndarray, yaw: float, n: int = 24) -> tuple:
    rx, ry, h = size[0] / 2, size[1] / 2, size[2]
    ang = np.linspace(0, 2 * math.pi, n, endpoint=False)
    ring = np.stack([rx * np.cos(ang), ry * np.sin(ang)], axis=1)
    bottom = np.column_stack([ring, np.full(n, -h / 2)])
    top = np.column_stack([ring, np.full(n, h / 2)])
    verts = np.vstack([bottom, top, [[0, 0, -h / 2], [0, 0, h / 2]]])
    tris = []
    for i in range(n):
        j = (i + 1) % n
        tris += [[i, j, n + i], [j, n + j, n + i], [2 * n, j, i], [2 * n + 1, n + i, n + j]]
    return verts @ rot_z(yaw).T + centre, np.array(tris)


def _sphere_mesh(size: tuple[float, float, float], centre: np.ndarray, yaw: float) -> tuple:
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh.create_sphere(radius=0.5, resolution=12)
    verts = np.asarray(mesh.vertices) * np.asarray(size, dtype=np.float64)
    return verts @ rot_z(yaw).T + centre, np.asarray(mesh.triangles)


def _object_mesh(obj: SceneObject, position: tuple[float, float, float], yaw: float) -> tuple:
    centre = np.asarray(position, dtype=np.float64)
    if obj.shape == "cylinder":
        return _cylinder_mesh(obj.size_m, centre, yaw)
    if obj.shape == "sphere":
        return _sphere_mesh(obj.size_m, centre, yaw)
    return _box_mesh(obj.size_m, centre, yaw)


def _fixtures(scene: Scene) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Unlabelled static structure, identical in every session of the environment (shelves, pillars)."""
    rng = _stable_rng("fixtures", scene.environment)
    x_max, y_max, _ = scene.room_size_m
    out = []
    for k in range(6):
        w, d, h = rng.uniform(0.3, 0.9), rng.uniform(0.2, 0.5), rng.uniform(0.4, 2.0)
        side = k % 4
        along = rng.uniform(0.15, 0.85)
        if side == 0:
            c = [along * x_max, d / 2, h / 2]
        elif side == 1:
            c = [x_max - d / 2, along * y_max, h / 2]
        elif side == 2:
            c = [along * x_max, y_max - d / 2, h / 2]
        else:
            c = [d / 2, along * y_max, h / 2]
        size = (w, d, h) if side % 2 == 0 else (d, w, h)
        verts, tris = _box_mesh(size, np.array(c), 0.0)
        out.append((verts, tris, rng.uniform(0.25, 0.8, size=3)))
    return out


def _room(scene: Scene) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    x, y, z = scene.room_size_m
    t = 0.05
    slabs = [
        ((x + 2 * t, y + 2 * t, t), (x / 2, y / 2, -t / 2), (0.55, 0.5, 0.45)),  # floor
        ((x + 2 * t, y + 2 * t, t), (x / 2, y / 2, z + t / 2), (0.9, 0.9, 0.88)),  # ceiling
        ((x + 2 * t, t, z), (x / 2, -t / 2, z / 2), (0.8, 0.78, 0.7)),
        ((x + 2 * t, t, z), (x / 2, y + t / 2, z / 2), (0.7, 0.75, 0.8)),
        ((t, y, z), (-t / 2, y / 2, z / 2), (0.75, 0.8, 0.72)),
        ((t, y, z), (x + t / 2, y / 2, z / 2), (0.82, 0.74, 0.74)),
    ]
    out = []
    for size, centre, colour in slabs:
        verts, tris = _box_mesh(size, np.array(centre), 0.0)
        out.append((verts, tris, np.array(colour)))
    return out


def _look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera-to-world pose (camera x right, y down, z forward) looking from eye to target, z up."""
    fwd = target - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-6:
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([right, down, fwd])
    pose[:3, 3] = eye
    return pose


def _trajectory(scene: Scene, truth: SessionTruth, frames: int, rng: np.random.Generator, cfg: RenderConfig) -> list:
    """A loop around the room; each keyframe looks at a point of the observed space (the coverage boxes,
    else the whole room): even frames at a random one (often across the room), odd frames at the nearest
    of a few candidates, so that objects near the walls are also seen from close by and from the side."""
    x, y, _ = scene.room_size_m
    centre = np.array([x / 2, y / 2])
    phase = rng.uniform(0, 2 * math.pi)
    lo_room, hi_room = np.array([0.2, 0.2, 0.1]), np.array([x - 0.2, y - 0.2, 1.2])
    boxes = []
    for b in truth.coverage or [(0.0, 0.0, 0.0, x, y, 1.0)]:
        lo = np.maximum(np.asarray(b[:3], dtype=np.float64), lo_room)
        hi = np.minimum(np.asarray(b[3:], dtype=np.float64), hi_room)
        if np.all(hi > lo):
            boxes.append((lo, hi))
    if not boxes:
        boxes = [(lo_room, hi_room)]
    areas = np.array([float(np.prod(hi[:2] - lo[:2])) for lo, hi in boxes])
    weights = areas / areas.sum()
    poses = []
    for i in range(frames):
        a = phase + 2 * math.pi * i / frames
        eye = np.array([*(centre + [0.38 * x * math.cos(a), 0.38 * y * math.sin(a)]), cfg.camera_height_m])
        eye[2] += rng.normal(0, 0.05)
        picks = rng.choice(len(boxes), size=8, p=weights)
        cands = np.array([rng.uniform(boxes[k][0], boxes[k][1]) for k in picks])
        cands[:, 2] = np.clip(cands[:, 2], 0.2, 0.7)
        dist = np.linalg.norm(cands[:, :2] - eye[:2], axis=1)
        if i % 2 == 0 or not np.any(dist > 1.2):
            tgt = cands[0]
        else:
            tgt = cands[np.where(dist > 1.2)[0][np.argmin(dist[dist > 1.2])]]
        if np.linalg.norm(tgt[:2] - eye[:2]) < 0.5:
            tgt = np.array([centre[0], centre[1], 0.4])
        poses.append(_look_at(eye, tgt))
    return poses


def _local_frame(position: int, truth: SessionTruth, rng: np.random.Generator, cfg: RenderConfig) -> np.ndarray:
    """local_from_world similarity of a session (identity for the gauge session)."""
    if position == 0 or not cfg.perturb_frames:
        local = np.eye(4)
    else:
        yaw = rng.uniform(-math.pi, math.pi)
        tilt = rng.normal(0, math.radians(4), 2)
        rx = np.array(
            [[1, 0, 0], [0, math.cos(tilt[0]), -math.sin(tilt[0])], [0, math.sin(tilt[0]), math.cos(tilt[0])]]
        )
        ry = np.array(
            [[math.cos(tilt[1]), 0, math.sin(tilt[1])], [0, 1, 0], [-math.sin(tilt[1]), 0, math.cos(tilt[1])]]
        )
        scale = 1.0
        if cfg.scale_every and position % cfg.scale_every == cfg.scale_every - 1:
            scale = float(rng.choice([rng.uniform(0.55, 0.85), rng.uniform(1.2, 1.8)]))
        local = make_sim3(rot_z(yaw) @ rx @ ry, rng.uniform(-3, 3, 3), scale)
    if truth.misalignment is not None:
        mis = make_sim3(rot_z(truth.misalignment.yaw_rad), truth.misalignment.translation_m)
        local = local @ mis
    return local


def _shade(normals: np.ndarray, hit_world: np.ndarray, base: np.ndarray, rng: np.random.Generator, noise: float):
    light = np.array([0.3, 0.5, 0.81])
    light /= np.linalg.norm(light)
    lambert = 0.45 + 0.55 * np.abs(normals @ light)
    # procedural texture: a fixed function of the world position (moves with the surface)
    cell = np.floor(hit_world * 12.0).astype(np.int64)
    hashed = ((cell[..., 0] * 73856093) ^ (cell[..., 1] * 19349663) ^ (cell[..., 2] * 83492791)) & 1023
    texture = 0.92 + 0.08 * (hashed.astype(np.float32) / 1023.0)
    rgb = base * (lambert * texture)[..., None] * 255.0
    rgb += rng.normal(0, noise, rgb.shape)
    return np.clip(rgb, 0, 255).astype(np.uint8)


def _inside_boxes(points: np.ndarray, boxes: list[np.ndarray], margin: float = 0.05) -> np.ndarray:
    inside = np.zeros(points.shape[:-1], dtype=bool)
    for b in boxes:
        inside |= np.all((points >= b[:3] - margin) & (points <= b[3:] + margin), axis=-1)
    return inside


def _split_mask(mask: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    ys, xs = np.nonzero(mask)
    cy, cx = ys.mean(), xs.mean()
    ang = rng.uniform(0, math.pi)
    side = (xs - cx) * math.cos(ang) + (ys - cy) * math.sin(ang) > 0
    a = np.zeros_like(mask)
    b = np.zeros_like(mask)
    a[ys[side], xs[side]] = True
    b[ys[~side], xs[~side]] = True
    return a, b


def render_session(
    scene: Scene,
    truth: SessionTruth,
    position: int,
    out: Path,
    *,
    seed: int,
    width: int,
    height: int,
    frames: int,
    cfg: RenderConfig,
) -> dict[str, Any]:
    """Render one session into `out`; returns its truth record for anchors.json."""
    import cv2
    import open3d as o3d

    rng = _stable_rng(seed, scene.environment, truth.index)
    rs = o3d.t.geometry.RaycastingScene()
    colours: dict[int, np.ndarray] = {}
    object_of: dict[int, str] = {}
    for verts, tris, colour in _room(scene) + _fixtures(scene):
        gid = rs.add_triangles(
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(verts, dtype=np.float32)),
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(tris, dtype=np.uint32)),
        )
        colours[gid] = colour
    for pl in truth.placements:
        obj = scene.object(pl.object_id)
        verts, tris = _object_mesh(obj, pl.position, pl.yaw_rad)
        gid = rs.add_triangles(
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(verts, dtype=np.float32)),
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(tris, dtype=np.uint32)),
        )
        colours[gid] = np.asarray(obj.color_rgb, dtype=np.float64)
        object_of[gid] = obj.id

    palette = np.zeros((max(colours) + 1, 3))
    for gid, colour in colours.items():
        palette[gid] = colour
    f = width / (2 * math.tan(math.radians(cfg.hfov_deg) / 2))
    intr = Intrinsics(f, f, (width - 1) / 2, (height - 1) / 2, width, height)
    local_from_world = _local_frame(position, truth, rng, cfg)
    scale = float(np.cbrt(np.linalg.det(local_from_world[:3, :3])))
    pointmaps = abs(scale - 1.0) > 1e-9
    writer = RecordingWriter(
        out,
        index=truth.index,
        intrinsics=intr,
        environment=scene.environment,
        session_id=truth.id,
        recorded_at=truth.recorded_at,
        metadata=dict(truth.metadata),
        pointmaps=pointmaps,
    )
    us = (np.arange(width) - intr.cx) / intr.fx
    vs = (np.arange(height) - intr.cy) / intr.fy
    dirs_cam = np.stack(np.broadcast_arrays(us[None, :], vs[:, None], np.ones((height, width))), axis=-1)
    boxes = [np.asarray(b, dtype=np.float64) for b in truth.coverage]
    seen: dict[str, dict[str, Any]] = {}
    local_rot = local_from_world[:3, :3] / scale
    for cam_to_world in _trajectory(scene, truth, frames, rng, cfg):
        rot = cam_to_world[:3, :3]
        d_world = dirs_cam @ rot.T
        rays = np.concatenate([np.broadcast_to(cam_to_world[:3, 3], d_world.shape), d_world], axis=-1)
        hit = rs.cast_rays(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays, dtype=np.float32)), nthreads=0)
        t = hit["t_hit"].numpy().astype(np.float64)
        gids = hit["geometry_ids"].numpy().astype(np.int64)
        normals = hit["primitive_normals"].numpy().astype(np.float64)
        ok = np.isfinite(t)
        hit_world = cam_to_world[:3, 3] + d_world * np.where(ok, t, 0.0)[..., None]
        known = (gids >= 0) & (gids < len(palette))
        base = palette[np.where(known, gids, 0)] * known[..., None]
        rgb = _shade(normals, hit_world, base, rng, cfg.color_noise)
        depth = np.where(ok, t, 0.0)
        noisy = depth + rng.normal(0, 1, depth.shape) * cfg.depth_noise_m * np.maximum(depth, 0.3) ** 2
        visible = ok & (depth < cfg.max_depth_m)
        if boxes:
            visible &= _inside_boxes(hit_world, boxes)
        noisy = np.where(visible, noisy, 0.0)

        ids = np.zeros((height, width), dtype=np.uint16)
        dets: dict[int, tuple[str, float]] = {}
        next_id = int(rng.integers(1, 50))
        for gid, oid in object_of.items():
            m = (gids == gid) & visible
            npx = int(m.sum())
            rec = seen.setdefault(oid, {"frames_visible": 0, "max_pixels": 0})
            if npx < cfg.min_mask_pixels:
                continue
            rec["frames_visible"] += 1
            rec["max_pixels"] = max(rec["max_pixels"], npx)
            if rng.random() < cfg.miss_rate:
                continue
            if rng.random() < cfg.mask_jitter_rate:
                op = cv2.dilate if rng.random() < 0.5 else cv2.erode
                m = op(m.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
            label = scene.object(oid).label
            parts = list(_split_mask(m, rng)) if rng.random() < cfg.fragment_rate else [m]
            for part in parts:
                if not part.any():
                    continue
                ids[part & (ids == 0)] = next_id
                dets[next_id] = (label, float(rng.uniform(0.7, 0.98)))
                next_id += int(rng.integers(1, 4))
        cam_to_local = local_from_world @ cam_to_world
        pose_rigid = np.eye(4)
        pose_rigid[:3, :3] = local_rot @ rot
        pose_rigid[:3, 3] = cam_to_local[:3, 3]
        bgr = rgb[:, :, ::-1].copy()
        if pointmaps:
            pts = dirs_cam * noisy[..., None] * scale
            pts[noisy <= 0] = np.nan
            writer.add_frame(bgr, pose_rigid, points_camera=pts, instance_ids=ids, detections=dets)
        else:
            writer.add_frame(bgr, pose_rigid, depth_m=noisy, instance_ids=ids, detections=dets)
    objects = []
    for pl in truth.placements:
        rec = seen.get(pl.object_id, {"frames_visible": 0, "max_pixels": 0})
        verts, _ = _object_mesh(scene.object(pl.object_id), pl.position, pl.yaw_rad)
        clipped = bool(boxes) and not bool(np.all(_inside_boxes(verts, boxes, 0.0)))
        objects.append(
            {
                "object_id": pl.object_id,
                "label": scene.object(pl.object_id).label,
                "position": list(pl.position),
                "local_position": apply(local_from_world, np.array([pl.position]))[0].tolist(),
                **rec,
                "clipped": clipped,
            }
        )
    return {
        "index": truth.index,
        "id": truth.id,
        "path": out.name,
        "world_from_local": inverse(local_from_world).tolist(),
        "scale_local_per_world": scale,
        "pointmaps": pointmaps,
        "misaligned": truth.misalignment is not None,
        "objects": objects,
    }


def render_scene(
    scene: Scene,
    out_dir: Path,
    *,
    seed: int,
    width: int = 640,
    height: int = 480,
    frames_per_session: int = 24,
    config: RenderConfig | None = None,
) -> list[Path]:
    """Render every session of `scene` as a recording under `out_dir`; returns the session folders in
    index order. `out_dir/anchors.json` holds the true anchors and per-object visibility."""
    cfg = config or RenderConfig()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    records = []
    for position, truth in enumerate(sorted(scene.sessions, key=lambda s: s.index)):
        path = out_dir / f"session-{truth.index:03d}"
        records.append(
            render_session(
                scene,
                truth,
                position,
                path,
                seed=seed,
                width=width,
                height=height,
                frames=frames_per_session,
                cfg=cfg,
            )
        )
        paths.append(path)
    doc = {
        "format": "ltmem.render-truth/v1",
        "environment": scene.environment,
        "seed": seed,
        "note": "world_from_local maps a session's local frame to the world (the true anchor A_t); p' = sR p + t",
        "sessions": records,
    }
    (out_dir / "anchors.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return paths
