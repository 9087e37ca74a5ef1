"""Lifting 2-D instance masks to 3-D objects in a session's local frame.

Per frame (vectorised numpy): camera points to the session-local frame with the keyframe pose; masks
are eroded by one pixel (all instances at once), so that mask edges bleeding onto the background do not
drag depth from behind the object; within each mask, points far from the median depth are dropped.
Per session (open3d): the fragments of one label are pooled, voxel-downsampled and clustered with
DBSCAN; each cluster is one object, so fragments of one instance merge within a frame (a mask split in
two) and across frames (per-frame instance ids are not consistent). Statistical outlier removal cleans
each object's cloud. The scene cloud (all pixels, subsampled) and coverage rays are kept for alignment
and coverage.

Geometric parameters are in metres for metric recordings. For recordings whose local frame has an
unknown scale (pointmaps without `"metric": true` in session.json), they are multiplied by the session's
`unit`: its median depth over the nominal 2.5 m, so that a half-scale session uses half-size voxels.
"""

from __future__ import annotations

import heapq
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .embedding import ClassicalEmbedder, Embedder
from .recording import Frame, Recording

log = logging.getLogger(__name__)

__all__ = ["Fragment", "LiftConfig", "LiftedObject", "LiftedSession", "lift_frame", "lift_recording"]

NOMINAL_DEPTH_M = 2.5


@dataclass(frozen=True)
class LiftConfig:
    """Lifting parameters (metres, scaled by a session's unit when its frame is not metric)."""

    min_pixels: int = 30
    """Masks with fewer valid pixels are ignored (too small to place reliably)."""
    min_score: float = 0.3
    """Detections below this segmenter score are ignored."""
    max_points_per_fragment: int = 1200
    """Points kept per mask (deterministic subsampling)."""
    depth_mad_k: float = 3.5
    """Within a mask, points beyond median +- k * 1.4826 * MAD of depth are dropped ..."""
    depth_min_band_m: float = 0.15
    """... but never closer to the median than this."""
    max_depth_m: float = 8.0
    """Points farther from the camera are ignored (unreliable depth)."""
    depth_median_px: int = 5
    """Within masks, each point is moved along its ray to the median depth of this pixel window (3 or 5;
    0 = off): depth noise grows with distance, and this cuts it by about four."""
    view_depth_ratio: float = 1.6
    """An object's fragments seen from farther than this times its third-nearest whole view ..."""
    view_depth_floor_m: float = 3.0
    """... and farther than this are left out of its cloud (far views only add noise)."""
    voxel_m: float = 0.025
    """Voxel size of an object's pooled cloud."""
    cluster_voxel_m: float = 0.04
    """Coarser voxel on which DBSCAN runs (fine points take the cluster of their nearest coarse point)."""
    dbscan_eps_m: float = 0.08
    """DBSCAN neighbourhood radius for merging fragments."""
    dbscan_min_points: int = 6
    min_object_points: int = 12
    """Clusters with fewer voxels are dropped."""
    min_frames: int = 1
    merge_gap_m: float = 0.3
    """A cluster seen in few frames joins a well-seen cluster of its label when this close to it."""
    """Objects seen in fewer frames are dropped."""
    outlier_neighbors: int = 16
    outlier_std_ratio: float = 2.5
    scene_stride: int = 6
    """Pixel stride of the scene cloud used for registration."""
    scene_voxel_m: float = 0.04
    ray_stride: int = 24
    """Pixel stride of the rays kept for coverage."""
    embed_views: int = 3
    """The embedding is the normalised mean over this many of an object's largest masks."""


@dataclass
class Fragment:
    """One instance mask of one frame, lifted to the session-local frame."""

    frame: int
    instance_id: int
    label: str
    score: float
    pixels: int
    points: np.ndarray
    """N x 3 float32, session-local frame."""
    touches_border: bool = False
    depth: float = 0.0
    """Median depth of the mask (local units)."""
    bbox: tuple[int, int, int, int] = (0, 0, 0, 0)
    """Pixel box (y0, y1, x0, x1) of the mask, end-exclusive."""
    crop: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    """(colour crop, instance-id crop) over the box of all same-label masks of the frame, kept for the
    few largest fragments of each label so that embedding needs no second pass over the images."""


@dataclass
class LiftedObject:
    """One object of one session: its pooled, cleaned cloud (session-local frame) and its evidence."""

    label: str
    points_local: np.ndarray
    frames: list[int]
    score: float
    """Mean segmenter score of its fragments."""
    fragments: list[Fragment] = field(default_factory=list, repr=False)
    embedding: np.ndarray | None = None
    support_local: np.ndarray | None = field(default=None, repr=False)
    """Points of all its views, far ones included, when they differ from `points_local` (their vertical
    extent counts: a close view may cut off the top of a tall object)."""

    @property
    def confidence(self) -> float:
        """Mean segmenter score, discounted when the object was seen in few frames."""
        return float(self.score * (1.0 - math.exp(-len(self.frames) / 2.0)))


@dataclass
class LiftedSession:
    """Everything perception keeps of one recording, in its local frame."""

    recording: Recording
    objects: list[LiftedObject]
    scene_points: np.ndarray
    """Voxel-downsampled cloud of everything seen (registration)."""
    camera_centres: np.ndarray
    """F x 3 camera centres (odometry, coverage)."""
    ray_origins: np.ndarray
    ray_ends: np.ndarray
    """Sampled depth rays (coverage): from the camera centre to the observed surface point."""
    unit: float
    """Local-frame units per nominal metre (1.0 for metric recordings)."""
    frames: int
    seconds: float = 0.0


def _voxel_down(points: np.ndarray, voxel: float) -> np.ndarray:
    """Voxel-grid downsampling (centroid per voxel) in numpy: fast and deterministic."""
    if len(points) == 0:
        return points.reshape(0, 3).astype(np.float32)
    keys = np.floor(points / voxel).astype(np.int64)
    keys -= keys.min(0)
    dims = keys.max(0) + 1
    flat = (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]
    uniq, inv = np.unique(flat, return_inverse=True)
    sums = np.zeros((len(uniq), 3))
    np.add.at(sums, inv, points)
    counts = np.bincount(inv, minlength=len(uniq)).astype(np.float64)
    return (sums / counts[:, None]).astype(np.float32)


def _erode_ids(ids: np.ndarray) -> np.ndarray:
    """Keep a pixel's id only where its 3x3 neighbourhood has that same id (all instances at once)."""
    import cv2

    k = np.ones((3, 3), np.uint8)
    lo = cv2.erode(ids, k)
    hi = cv2.dilate(ids, k)
    return np.where((lo == ids) & (hi == ids), ids, 0).astype(ids.dtype)


def session_unit(recording: Recording, sample_frames: int = 8) -> float:
    metric = recording.document.get("metric")
    if metric is None:
        metric = not recording.uses_pointmaps
    if metric:
        return 1.0
    picks = np.unique(np.linspace(0, len(recording) - 1, min(sample_frames, len(recording))).astype(int))
    depths = [np.nanmedian(recording.read_points(int(i))[::8, ::8, 2]) for i in picks]
    med = float(np.nanmedian(depths)) if depths else float("nan")
    return med / NOMINAL_DEPTH_M if math.isfinite(med) and med > 0 else 1.0


def lift_frame(
    frame: Frame, config: LiftConfig, unit: float = 1.0
) -> tuple[list[Fragment], np.ndarray, np.ndarray, np.ndarray]:
    """Fragments of one frame, plus its scene points, ray ends (local frame) and camera centre."""
    pose = frame.pose_local_from_camera
    rot = pose[:3, :3].astype(np.float32)
    trans = pose[:3, 3].astype(np.float32)
    pts_cam = frame.points_camera
    h, w, _ = pts_cam.shape
    z = pts_cam[:, :, 2]
    valid = np.isfinite(z) & (z > 0) & (z < config.max_depth_m * unit)

    st = config.scene_stride
    sub = pts_cam[::st, ::st][valid[::st, ::st]]
    scene = sub @ rot.T + trans
    rs = config.ray_stride
    rays = pts_cam[rs // 2 :: rs, rs // 2 :: rs][valid[rs // 2 :: rs, rs // 2 :: rs]] @ rot.T + trans

    fragments: list[Fragment] = []
    if frame.instance_ids is None or not frame.detections:
        return fragments, scene, rays, trans.astype(np.float64)
    ids = _erode_ids(frame.instance_ids)
    sel = (ids > 0) & valid
    flat_ids = ids[sel]
    if flat_ids.size == 0:
        return fragments, scene, rays, trans.astype(np.float64)
    flat_pts = pts_cam[sel]
    if config.depth_median_px in (3, 5):
        import cv2

        z_med = cv2.medianBlur(np.nan_to_num(z, nan=0.0).astype(np.float32), config.depth_median_px)[sel]
        ratio = np.where(z_med > 0, z_med / flat_pts[:, 2], 1.0).astype(np.float32)
        flat_pts = flat_pts * ratio[:, None]
    ys, xs = np.nonzero(sel)
    order = np.argsort(flat_ids, kind="stable")
    flat_ids = flat_ids[order]
    flat_pts = flat_pts[order]
    ys, xs = ys[order], xs[order]
    starts = np.concatenate([[0], np.flatnonzero(np.diff(flat_ids)) + 1])  # flat_ids is sorted
    counts = np.diff(np.concatenate([starts, [len(flat_ids)]]))
    uniq = flat_ids[starts]
    raw = frame.instance_ids
    border = set(np.unique(np.concatenate([raw[0], raw[-1], raw[:, 0], raw[:, -1]])).tolist())
    band = config.depth_min_band_m * unit
    for iid, start, count in zip(uniq.tolist(), starts.tolist(), counts.tolist(), strict=True):
        det = frame.detections.get(int(iid))
        if det is None or det.score < config.min_score or count < config.min_pixels:
            continue
        p = flat_pts[start : start + count]
        fy, fx = ys[start : start + count], xs[start : start + count]
        bbox = (int(fy.min()), int(fy.max()) + 1, int(fx.min()), int(fx.max()) + 1)
        zz = p[:, 2]
        med = float(np.median(zz))
        mad = float(np.median(np.abs(zz - med))) * 1.4826
        keep = np.abs(zz - med) <= max(config.depth_mad_k * mad, band)
        p = p[keep]
        if len(p) < config.min_pixels // 2:
            continue
        if len(p) > config.max_points_per_fragment:
            step = len(p) / config.max_points_per_fragment
            p = p[(np.arange(config.max_points_per_fragment) * step).astype(np.int64)]
        fragments.append(
            Fragment(
                frame=frame.number,
                instance_id=int(iid),
                label=det.label,
                score=det.score,
                pixels=int(count),
                points=(p @ rot.T + trans).astype(np.float32),
                touches_border=int(iid) in border,
                depth=med,
                bbox=bbox,
            )
        )
    return fragments, scene, rays, trans.astype(np.float64)


def merge_fragments(fragments: list[Fragment], config: LiftConfig, unit: float = 1.0) -> list[LiftedObject]:
    """Group fragments into objects: per label, DBSCAN over the pooled voxel cloud; each fragment joins
    the cluster holding most of its points."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    by_label: dict[str, list[Fragment]] = {}
    for frag in fragments:
        by_label.setdefault(frag.label, []).append(frag)
    objects: list[LiftedObject] = []
    for label in sorted(by_label):
        frags = by_label[label]
        pooled = _voxel_down(np.concatenate([f.points for f in frags]).astype(np.float64), config.voxel_m * unit)
        if len(pooled) < config.min_object_points:
            continue
        coarse = _voxel_down(pooled.astype(np.float64), config.cluster_voxel_m * unit)
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(coarse.astype(np.float64)))
        eps = config.dbscan_eps_m * unit
        coarse_labels = np.asarray(pcd.cluster_dbscan(eps=eps, min_points=config.dbscan_min_points))
        if coarse_labels.size == 0 or coarse_labels.max() < 0:
            continue
        tree = cKDTree(coarse)
        labels = coarse_labels[tree.query(pooled, k=1)[1]]
        members: dict[int, list[Fragment]] = {}
        for frag in frags:
            _, idx = tree.query(frag.points[:: max(1, len(frag.points) // 200)], k=1)
            lab = coarse_labels[idx]
            lab = lab[lab >= 0]
            if lab.size == 0:
                continue
            members.setdefault(int(np.bincount(lab).argmax()), []).append(frag)
        _absorb_minor(members, pooled, labels, config.merge_gap_m * unit)
        for cluster in sorted(members):
            group = members[cluster]
            pts = pooled[labels == cluster]
            # reference: the 3rd-nearest whole view (views cut by the image border are partial)
            whole = sorted(f.depth for f in group if not f.touches_border) or sorted(f.depth for f in group)
            near = whole[min(2, len(whole) - 1)]
            limit = max(near * config.view_depth_ratio, config.view_depth_floor_m * unit)
            close = [f for f in group if f.depth <= limit]
            support = None
            if len(close) < len(group):
                close_pts = _voxel_down(
                    np.concatenate([f.points for f in close]).astype(np.float64), config.voxel_m * unit
                )
                if len(close_pts) >= 2 * config.min_object_points:
                    support = pts.astype(np.float32)
                    pts = close_pts
            frames = sorted({f.frame for f in group})
            if len(pts) < config.min_object_points or len(frames) < config.min_frames:
                continue
            cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts.astype(np.float64)))
            if len(pts) > config.outlier_neighbors * 2:
                cloud, _ = cloud.remove_statistical_outlier(
                    nb_neighbors=config.outlier_neighbors, std_ratio=config.outlier_std_ratio
                )
            clean = np.asarray(cloud.points, dtype=np.float32)
            if len(clean) < config.min_object_points:
                continue
            objects.append(
                LiftedObject(
                    label=label,
                    points_local=clean,
                    frames=frames,
                    score=float(np.mean([f.score for f in group])),
                    fragments=group,
                    support_local=support,
                )
            )
    return objects


def _absorb_minor(members: dict[int, list[Fragment]], pooled: np.ndarray, labels: np.ndarray, gap: float) -> None:
    """Clusters seen in far fewer frames than the label's best cluster (a glimpse of an object's end, mask
    bleed onto the floor) join the nearest well-seen cluster of the label when they nearly touch it."""
    from scipy.spatial import cKDTree

    nframes = {c: len({f.frame for f in g}) for c, g in members.items()}
    if len(members) < 2:
        return
    top = max(nframes.values())
    minor = [c for c in members if nframes[c] < max(2, 0.2 * top)]
    major = [c for c in members if c not in minor]
    if not major:
        return
    trees = {c: cKDTree(pooled[labels == c]) for c in major}
    for c in minor:
        pts = pooled[labels == c]
        if not len(pts):
            continue
        dist = {m: float(trees[m].query(pts, k=1)[0].min()) for m in major}
        best = min(dist, key=lambda m: dist[m])
        if dist[best] <= gap:
            members[best].extend(members.pop(c))
            labels[labels == c] = best


def embed_objects(recording: Recording, objects: list[LiftedObject], embedder: Embedder, views: int) -> None:
    """Embedding of each object: mean over its largest (preferably uncut) masks, renormalised."""
    cache: dict[int, tuple[np.ndarray, np.ndarray | None]] = {}

    def load(n: int) -> tuple[np.ndarray, np.ndarray | None]:
        if n not in cache:
            if len(cache) > 32:
                cache.clear()
            cache[n] = (recording.read_rgb(n), recording.read_mask(n)[0])
        return cache[n]

    for obj in objects:
        ranked = sorted(obj.fragments, key=lambda f: (f.crop is None, f.touches_border, -f.pixels, f.frame))
        # one view per frame; fragments of a split mask are combined into one mask
        chosen: list[int] = []
        for f in ranked:
            if f.frame not in chosen:
                chosen.append(f.frame)
            if len(chosen) >= views:
                break
        vecs = []
        for n in chosen:
            iids = [f.instance_id for f in obj.fragments if f.frame == n]
            crop = next((f.crop for f in obj.fragments if f.frame == n and f.crop is not None), None)
            if crop is not None:
                vecs.append(embedder.embed(crop[0], np.isin(crop[1], iids)))
                continue
            rgb, ids = load(n)
            if ids is not None:
                vecs.append(embedder.embed(rgb, np.isin(ids, iids)))
        if vecs:
            v = np.mean(vecs, axis=0)
            obj.embedding = (v / max(float(np.linalg.norm(v)), 1e-12)).astype(np.float32)


def _keep_crop(frame: Frame, frag: Fragment, frags: list[Fragment]) -> None:
    same = [f.bbox for f in frags if f.label == frag.label]
    y0, y1 = min(b[0] for b in same), max(b[1] for b in same)
    x0, x1 = min(b[2] for b in same), max(b[3] for b in same)
    assert frame.instance_ids is not None
    frag.crop = (frame.rgb_bgr[y0:y1, x0:x1].copy(), frame.instance_ids[y0:y1, x0:x1].copy())


def lift_recording(
    recording: Recording,
    *,
    config: LiftConfig | None = None,
    embedder: Embedder | None = None,
    progress: Callable[[int], Any] | None = None,
) -> LiftedSession:
    """Lift every frame of a recording and merge fragments into objects (session-local frame).
    `progress(n)` is called after each frame (e.g. a tqdm bar's update)."""
    import time

    cfg = config or LiftConfig()
    emb = embedder or ClassicalEmbedder()
    start = time.perf_counter()
    unit = session_unit(recording)
    fragments: list[Fragment] = []
    scene: list[np.ndarray] = []
    ends: list[np.ndarray] = []
    origins: list[np.ndarray] = []
    centres: list[np.ndarray] = []
    keep = max(1, 2 * cfg.embed_views)
    best: dict[str, list[tuple[int, int, Fragment]]] = {}  # per label: min-heap of (pixels, serial, fragment)
    serial = 0
    for frame in recording.frames():
        frags, pts, rays, centre = lift_frame(frame, cfg, unit)
        for frag in frags:
            heap = best.setdefault(frag.label, [])
            item = (frag.pixels - (10**6 if frag.touches_border else 0), serial, frag)
            serial += 1
            if len(heap) < keep:
                heapq.heappush(heap, item)
            elif item[0] > heap[0][0]:
                heapq.heapreplace(heap, item)[2].crop = None
            else:
                continue
            _keep_crop(frame, frag, frags)
        fragments.extend(frags)
        scene.append(pts)
        ends.append(rays)
        origins.append(np.repeat(centre[None, :], len(rays), axis=0))
        centres.append(centre)
        if progress is not None:
            progress(1)
    objects = merge_fragments(fragments, cfg, unit)
    embed_objects(recording, objects, emb, cfg.embed_views)
    scene_points = _voxel_down(np.concatenate(scene).astype(np.float64), cfg.scene_voxel_m * unit)
    return LiftedSession(
        recording=recording,
        objects=objects,
        scene_points=scene_points,
        camera_centres=np.array(centres),
        ray_origins=np.concatenate(origins).astype(np.float32),
        ray_ends=np.concatenate(ends).astype(np.float32),
        unit=unit,
        frames=len(recording),
        seconds=time.perf_counter() - start,
    )
