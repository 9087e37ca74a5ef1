"""From lifted objects (local frame) and a session anchor to `ltmem.session/v1` observations and coverage.

Geometry is measured in the world frame (z up), after alignment:
- centroid: centre of the gravity-aligned oriented box (the minimum-area rectangle of the points' xy
  footprint, z from the lowest to the highest point). For a partly seen object this is far closer to the
  object's centre than the mean of its surface points, which leans towards the camera.
- volume: that box's volume (m^3); extent: the world-axis-aligned extent (x, y, z) of the points.
Percentiles (0.5 / 99.5) rather than extremes make both robust to stray points.
Coverage: the space the session actually observed, from its depth rays (camera centre to surface, plus
`beyond_m` behind the surface), voxelised and merged into boxes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ltmem.perception.geometry import apply
from ltmem.perception.lift import LiftedObject, LiftedSession

__all__ = ["coverage_boxes", "object_geometry", "session_document"]


def object_geometry(points_world: np.ndarray, trim: float = 0.5) -> tuple[list[float], float, list[float]]:
    """(centroid, volume, extent) of an object's world-frame points."""
    import cv2

    pts = np.asarray(points_world, dtype=np.float64)
    lo = np.percentile(pts, trim, axis=0)
    hi = np.percentile(pts, 100 - trim, axis=0)
    inner = pts[np.all((pts >= lo) & (pts <= hi), axis=1)]
    if len(inner) < 3:
        inner = pts
    xy = inner[:, :2].astype(np.float32)
    (cx, cy), (w, h), _ = cv2.minAreaRect(xy)
    z0, z1 = float(inner[:, 2].min()), float(inner[:, 2].max())
    centroid = [float(cx), float(cy), (z0 + z1) / 2]
    volume = float(w * h * (z1 - z0))
    extent = (inner.max(0) - inner.min(0)).tolist()
    return centroid, volume, [float(v) for v in extent]


def coverage_boxes(
    origins_world: np.ndarray,
    ends_world: np.ndarray,
    *,
    voxel_m: float = 0.5,
    beyond_m: float = 0.3,
    step_m: float = 0.25,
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
    samples = []
    n_steps = int(np.ceil((length.max() + beyond_m) / step_m)) + 1
    for k in range(n_steps):
        dist = np.minimum(k * step_m, length + beyond_m)
        samples.append(o + d * dist[:, None])
    pts = np.concatenate(samples)
    keys = np.unique(np.floor(pts / voxel_m).astype(np.int64), axis=0)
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
    centroid, volume, extent = object_geometry(pts)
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
        doc["coverage"] = {
            "boxes": coverage_boxes(
                apply(world_from_local, lifted.ray_origins), apply(world_from_local, lifted.ray_ends)
            )
        }
    doc["observations"] = observations
    return doc
