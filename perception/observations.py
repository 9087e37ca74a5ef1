"""From lifted objects (local frame) and a session anchor to `ltmem.session/v1` observations and coverage.

Geometry is measured in the world frame (z up), after alignment:
- centroid: centre of the gravity-aligned oriented box (the minimum-area rectangle of the points' xy
  footprint, z from the lowest to the highest point). For a partly seen object this is far closer to the
  object's centre than the mean of its surface points, which leans towards the camera.
- volume: that box's volume (m^3); extent: the world-axis-aligned extent (x, y, z) of the points.
Percentiles (0.5 / 99.5) rather than extremes make both robust to stray points.
Coverage: the space the session actually observed, from its depth rays (camera centre to surface, plus
`beyond_m` behind the surface), voxelised (0.25 m) and merged into boxes, plus the boxes of the detected
objects (rays stop at their front surfaces, but the space they occupy was observed). The margins are kept
small on purpose: an object missing from a place counts as disappeared only where the session's rays
actually passed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .geometry import apply
from .lift import LiftedObject, LiftedSession

__all__ = ["coverage_boxes", "object_geometry", "session_document"]


def _footprint_angle(xy: np.ndarray, side: np.ndarray) -> float:
    """Yaw of the footprint rectangle: the orientation at which the side-surface points lie closest to
    the rectangle's edges (visible faces of a box lie on its boundary; the minimum-area rectangle is
    ambiguous when two equal faces form a V)."""
    pts = side if len(side) >= 30 else xy
    if len(pts) > 800:
        pts = pts[:: len(pts) // 800 + 1]

    def cost(theta: float) -> float:
        c, s = np.cos(theta), np.sin(theta)
        u = pts[:, 0] * c + pts[:, 1] * s
        v = -pts[:, 0] * s + pts[:, 1] * c
        u0, u1 = np.percentile(u, [1, 99])
        v0, v1 = np.percentile(v, [1, 99])
        d = np.minimum(np.minimum(u - u0, u1 - u), np.minimum(v - v0, v1 - v))
        return float(np.clip(d, 0, None).mean() + 1e-3 * (u1 - u0) * (v1 - v0))

    coarse = np.radians(np.arange(0.0, 90.0, 5.0))
    best = float(coarse[int(np.argmin([cost(t) for t in coarse]))])
    fine = best + np.radians(np.arange(-4.0, 4.01, 1.0))
    return float(fine[int(np.argmin([cost(t) for t in fine]))])


def _rect_residual(pts: np.ndarray, theta: float) -> float:
    c, s = np.cos(theta), np.sin(theta)
    u = pts[:, 0] * c + pts[:, 1] * s
    v = -pts[:, 0] * s + pts[:, 1] * c
    u0, u1 = np.percentile(u, [1, 99])
    v0, v1 = np.percentile(v, [1, 99])
    return float(np.clip(np.minimum(np.minimum(u - u0, u1 - u), np.minimum(v - v0, v1 - v)), 0, None).mean())


def _circle_fit(pts: np.ndarray) -> tuple[float, float, float, float] | None:
    """Algebraic (Kasa) circle fit: centre x, centre y, radius, mean absolute residual."""
    if len(pts) < 30:
        return None
    a = np.column_stack([pts[:, 0], pts[:, 1], np.ones(len(pts))])
    rhs = -(pts[:, 0] ** 2 + pts[:, 1] ** 2)
    sol, *_ = np.linalg.lstsq(a, rhs, rcond=None)
    cx, cy = -sol[0] / 2, -sol[1] / 2
    r2 = cx * cx + cy * cy - sol[2]
    if not np.isfinite(r2) or r2 <= 0:
        return None
    r = float(np.sqrt(r2))
    res = float(np.abs(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r).mean())
    return float(cx), float(cy), r, res


def object_geometry(
    points_world: np.ndarray, trim: float = 0.5, support_world: np.ndarray | None = None
) -> tuple[list[float], float, list[float]]:
    """(centroid, volume, extent) of an object's world-frame points; `support_world` (points of more
    distant views) only widens the vertical extent."""
    pts = np.asarray(points_world, dtype=np.float64)
    lo = np.percentile(pts, trim, axis=0)
    hi = np.percentile(pts, 100 - trim, axis=0)
    inner = pts[np.all((pts >= lo) & (pts <= hi), axis=1)]
    if len(inner) < 3:
        inner = pts
    z0, z1 = float(inner[:, 2].min()), float(inner[:, 2].max())
    if support_world is not None and len(support_world) >= 10:
        sz0, sz1 = np.percentile(np.asarray(support_world, dtype=np.float64)[:, 2], [trim, 100 - trim])
        z0, z1 = min(z0, float(sz0)), max(z1, float(sz1))
    side = inner[inner[:, 2] < z1 - max(0.03, 0.1 * (z1 - z0)), :2]
    theta = _footprint_angle(inner[:, :2], side)
    c, s = np.cos(theta), np.sin(theta)
    u = inner[:, 0] * c + inner[:, 1] * s
    v = -inner[:, 0] * s + inner[:, 1] * c
    uc, vc = (u.min() + u.max()) / 2, (v.min() + v.max()) / 2
    centroid = [float(uc * c - vc * s), float(uc * s + vc * c), (z0 + z1) / 2]
    volume = float((u.max() - u.min()) * (v.max() - v.min()) * (z1 - z0))
    # a round object (its visible side an arc) is placed by a circle fit, which sees through to the hidden half
    circle = _circle_fit(side[:: len(side) // 1500 + 1]) if len(side) >= 30 else None
    if circle is not None:
        cx, cy, r, res = circle
        span = max(float(u.max() - u.min()), float(v.max() - v.min()))
        if res < 0.6 * _rect_residual(side, theta) and 0.3 * span < r < 0.75 * span:
            centroid[:2] = [cx, cy]
            volume = float(np.pi * r * r * (z1 - z0))
    extent = (inner.max(0) - inner.min(0)).tolist()
    extent[2] = z1 - z0
    return centroid, volume, [float(e) for e in extent]


def coverage_boxes(
    origins_world: np.ndarray,
    ends_world: np.ndarray,
    *,
    voxel_m: float = 0.25,
    beyond_m: float = 0.1,
    step_m: float = 0.125,
    max_boxes: int = 10000,
) -> list[list[float]]:
    """Boxes (xmin, ymin, zmin, xmax, ymax, zmax) covering the voxels the session's rays passed through."""
    if len(ends_world) == 0:
        return []
    o = np.asarray(origins_world, dtype=np.float64)
    e = np.asarray(ends_world, dtype=np.float64)
    d = e - o
    length = np.linalg.norm(d, axis=1)
    ok = length > 1e-6
    o, d, length = o[ok], d[ok] / length[ok, None], length[ok]
    codes = []
    n_steps = int(np.ceil((length.max() + beyond_m) / step_m)) + 1
    off, base = 1 << 20, 1 << 21
    for k in range(n_steps):
        dist = np.minimum(k * step_m, length + beyond_m)
        v = np.floor((o + d * dist[:, None]) / voxel_m).astype(np.int64) + off
        codes.append(np.unique((v[:, 0] * base + v[:, 1]) * base + v[:, 2]))
    flat = np.unique(np.concatenate(codes))
    keys = np.stack([flat // (base * base), flat // base % base, flat % base], axis=1) - off
    # merge runs along x for each (y, z), then identical x-runs across consecutive y for each z
    runs: dict[tuple[int, int], list[tuple[int, int]]] = {}
    order = np.lexsort((keys[:, 0], keys[:, 1], keys[:, 2]))
    for ix, iy, iz in keys[order].tolist():
        row = runs.setdefault((iz, iy), [])
        if row and row[-1][1] == ix - 1:
            row[-1] = (row[-1][0], ix)
        else:
            row.append((ix, ix))
    boxes: list[list[float]] = []
    open_boxes: dict[tuple[int, int, int], list[int]] = {}  # (iz, x0, x1) -> [y0, y1]
    for (iz, iy), row in sorted(runs.items()):
        for x0, x1 in row:
            key = (iz, x0, x1)
            cur = open_boxes.get(key)
            if cur is not None and cur[1] == iy - 1:
                cur[1] = iy
            else:
                if cur is not None:
                    boxes.append(_box(key, cur, voxel_m))
                open_boxes[key] = [iy, iy]
    for key, cur in open_boxes.items():
        boxes.append(_box(key, cur, voxel_m))
    boxes.sort()
    return boxes[:max_boxes]


def _box(key: tuple[int, int, int], ys: list[int], voxel: float) -> list[float]:
    iz, x0, x1 = key
    return [
        round(x0 * voxel, 4),
        round(ys[0] * voxel, 4),
        round(iz * voxel, 4),
        round((x1 + 1) * voxel, 4),
        round((ys[1] + 1) * voxel, 4),
        round((iz + 1) * voxel, 4),
    ]


def observation(obj: LiftedObject, world_from_local: np.ndarray, obs_id: str) -> dict[str, Any]:
    pts = apply(world_from_local, obj.points_local)
    support = None if obj.support_local is None else apply(world_from_local, obj.support_local)
    centroid, volume, extent = object_geometry(pts, support_world=support)
    out: dict[str, Any] = {
        "id": obs_id,
        "label": obj.label,
        "centroid": [round(v, 4) for v in centroid],
        "volume": round(volume, 6),
        "extent": [round(v, 4) for v in extent],
        "confidence": round(obj.confidence, 4),
        "frames": len(obj.frames),
    }
    if obj.embedding is not None:
        out["embedding"] = [round(float(v), 6) for v in obj.embedding]
    return out


def session_document(
    lifted: LiftedSession,
    world_from_local: np.ndarray,
    *,
    alignment: dict[str, Any] | None = None,
    embedder: dict[str, Any] | None = None,
    coverage: bool = True,
) -> dict[str, Any]:
    """The `ltmem.session/v1` document of one lifted session placed in the world by its anchor."""
    rec = lifted.recording
    metadata: dict[str, Any] = dict(rec.metadata)
    perception: dict[str, Any] = {"recording": rec.root.name, "frames": lifted.frames}
    if embedder:
        perception.update(embedder)
    if alignment is not None:
        perception["alignment"] = alignment
    metadata["perception"] = perception
    session: dict[str, Any] = {"index": rec.index, "id": rec.session_id}
    if rec.recorded_at:
        session["recorded_at"] = rec.recorded_at
    session["metadata"] = metadata
    observations = [
        observation(obj, world_from_local, f"{rec.session_id}/o{k + 1}") for k, obj in enumerate(lifted.objects)
    ]
    doc: dict[str, Any] = {"schema": "ltmem.session/v1", "environment": rec.environment, "session": session}
    if coverage:
        boxes = coverage_boxes(apply(world_from_local, lifted.ray_origins), apply(world_from_local, lifted.ray_ends))
        # the space the detected objects occupy was observed too (rays stop at their front surfaces)
        for obs in observations:
            c, e = np.asarray(obs["centroid"]), np.asarray(obs["extent"]) / 2 + 0.05
            boxes.append([round(float(v), 4) for v in (*(c - e), *(c + e))])
        doc["coverage"] = {"boxes": boxes[:10000]}
    doc["observations"] = observations
    return doc
