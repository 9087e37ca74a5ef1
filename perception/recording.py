"""The recording format: one folder per session of RGB-D (or pointmap) keyframes with poses and masks.

This is what `ltmem perceive` reads and what `ltmem simulate --render` writes. It is the output of a
SLAM front-end (e.g. MASt3R-SLAM keyframes) plus a text-prompted instance segmenter (e.g. SAM3)::

    SESSION/
      session.json          {"format": "ltmem.recording/v1", "environment": "lab-s", "index": 3,
                             "id": "S3", "recorded_at": "2026-03-04T10:00:00Z", "metadata": {...},
                             "intrinsics": {"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5,
                                            "width": 640, "height": 480},
                             "depth_scale": 1000.0}
      rgb/000000.png        H x W colour image (png, jpg or webp), one per keyframe
      depth/000000.png      H x W uint16 depth; metres = value / depth_scale; 0 = no depth
        or pointmap/000000.npy  H x W x 3 float points in the camera frame (MASt3R-style); NaN or
                            z <= 0 = no point
      poses.txt             TUM format, one line per keyframe, in frame order:
                            "timestamp tx ty tz qx qy qz qw", camera-to-session-local; '#' comments
      masks/000000.png      H x W uint16 instance ids, 0 = background (optional per frame)
      masks/000000.json     {"<id>": {"label": "green chair", "score": 0.93}, ...}

Frame numbers are the 0-based line numbers of `poses.txt` (comment lines excluded), written with six
digits. Every pose line needs an rgb image and a depth image or a pointmap; masks are optional per frame
(a frame without detections has no mask file). The session-local frame may have any scale (monocular
SLAM): depth, pointmaps and pose translations share it, and alignment estimates it (Sim(3)).
Only `index` and `intrinsics` are required in session.json; `environment` defaults to the parent
folder's name, `id` to "S<index>", `depth_scale` to 1000 (millimetres), `metric` (whether local units are
metres) to true for depth recordings and false for pointmap recordings.

Errors in a recording raise `InputError` naming the file and the field.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = [
    "FORMAT",
    "Detection",
    "Frame",
    "Intrinsics",
    "Recording",
    "RecordingWriter",
    "matrix_to_tum",
    "open_recording",
    "tum_to_matrix",
]

FORMAT = "ltmem.recording/v1"
ENVIRONMENT_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
"""The environment names `ltmem.session/v1` accepts."""
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".webp")


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera: pixel (u, v) of camera-frame point (x, y, z) is (fx x/z + cx, fy y/z + cy)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def as_dict(self) -> dict[str, float | int]:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "width": self.width, "height": self.height}


@dataclass(frozen=True)
class Detection:
    """One instance in a frame's mask: its id in the mask image, label and detector score."""

    instance_id: int
    label: str
    score: float


@dataclass
class Frame:
    """One keyframe: camera-frame points, pose and instance masks; the colour image loads on first use."""

    number: int
    timestamp: float
    pose_local_from_camera: np.ndarray
    """4 x 4 rigid transform, camera frame to session-local frame."""
    points_camera: np.ndarray
    """H x W x 3 float32 points in the camera frame; NaN where there is no depth."""
    instance_ids: np.ndarray | None
    """H x W uint16, 0 = background; None when the frame has no mask file."""
    detections: dict[int, Detection] = field(default_factory=dict)
    load_rgb: Callable[[], np.ndarray] | None = field(default=None, repr=False)
    _rgb: np.ndarray | None = field(default=None, repr=False)

    @property
    def rgb_bgr(self) -> np.ndarray:
        """H x W x 3 uint8 colour image (opencv BGR order)."""
        if self._rgb is None:
            if self.load_rgb is None:
                raise ValueError("frame has no colour image")
            self._rgb = self.load_rgb()
        return self._rgb


def tum_to_matrix(t: np.ndarray, q_xyzw: np.ndarray) -> np.ndarray:
    """4 x 4 transform from translation and unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q_xyzw)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    m = np.eye(4)
    m[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    m[:3, 3] = t
    return m


def matrix_to_tum(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation and quaternion (x, y, z, w) of a rigid 4 x 4 transform."""
    r = np.asarray(m, dtype=np.float64)[:3, :3]
    tr = float(np.trace(r))
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w, x, y, z = 0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
        w, x, y, z = (r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] > r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
        w, x, y, z = (r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s
    else:
        s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
        w, x, y, z = (r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s
    return np.asarray(m, dtype=np.float64)[:3, 3].copy(), np.array([x, y, z, w])


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("no such file", file=str(path)) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"invalid JSON: {exc}", file=str(path)) from None


def _number(doc: dict[str, Any], key: str, file: str, prefix: str = "", positive: bool = True) -> float:
    value = doc.get(key)
    where = f"{prefix}{key}"
    if value is None:
        raise InputError("missing", file=file, field=where)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"must be a finite number, got {value!r}", file=file, field=where)
    if positive and value <= 0:
        raise InputError(f"must be positive, got {value!r}", file=file, field=where)
    return float(value)


class Recording:
    """A session recording on disk; frames load lazily, each checked against the intrinsics."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise InputError("no such recording folder", file=str(self.root))
        meta_path = self.root / "session.json"
        doc = _read_json(meta_path)
        name = str(meta_path)
        if not isinstance(doc, dict):
            raise InputError("must be a JSON object", file=name)
        fmt = doc.get("format", FORMAT)
        if fmt != FORMAT:
            raise InputError(f"unsupported format {fmt!r}, expected {FORMAT!r}", file=name, field="format")
        index = doc.get("index")
        if isinstance(index, bool) or not isinstance(index, int) or index < 1:
            raise InputError(f"must be an integer >= 1, got {index!r}", file=name, field="index")
        self.index: int = index
        env = doc.get("environment")
        if env is None:
            env = re.sub(r"[^A-Za-z0-9._-]+", "-", self.root.resolve().parent.name).strip("-._")[:64] or "default"
        if not isinstance(env, str) or not ENVIRONMENT_PATTERN.match(env):
            raise InputError(
                f"must match {ENVIRONMENT_PATTERN.pattern} (letters, digits, '.', '_', '-'), got {env!r}",
                file=name,
                field="environment",
            )
        self.environment: str = env
        self.session_id: str = str(doc.get("id") or f"S{index}")
        self.recorded_at: str | None = doc.get("recorded_at")
        metadata = doc.get("metadata", {})
        if not isinstance(metadata, dict):
            raise InputError("must be an object", file=name, field="metadata")
        self.metadata: dict[str, Any] = metadata
        intr = doc.get("intrinsics")
        if not isinstance(intr, dict):
            raise InputError("missing or not an object", file=name, field="intrinsics")
        vals = {k: _number(intr, k, name, "intrinsics.") for k in ("fx", "fy", "cx", "cy", "width", "height")}
        for k in ("width", "height"):
            if vals[k] != int(vals[k]):
                raise InputError("must be an integer", file=name, field=f"intrinsics.{k}")
        self.intrinsics = Intrinsics(
            vals["fx"], vals["fy"], vals["cx"], vals["cy"], int(vals["width"]), int(vals["height"])
        )
        self.depth_scale: float = _number(doc, "depth_scale", name) if "depth_scale" in doc else 1000.0
        self.document: dict[str, Any] = doc
        self.timestamps, self.poses = self._read_poses()
        self._check_files()

    def __repr__(self) -> str:
        return f"Recording({str(self.root)!r}, index={self.index}, frames={len(self)})"

    def __len__(self) -> int:
        return len(self.poses)

    @property
    def name(self) -> str:
        return str(self.root)

    def _read_poses(self) -> tuple[np.ndarray, np.ndarray]:
        path = self.root / "poses.txt"
        if not path.is_file():
            raise InputError("no such file", file=str(path))
        stamps: list[float] = []
        mats: list[np.ndarray] = []
        for lineno, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.replace(",", " ").split()
            where = f"line {lineno}"
            if len(parts) != 8:
                raise InputError(
                    f"expected 8 numbers 'timestamp tx ty tz qx qy qz qw', got {len(parts)}",
                    file=str(path),
                    field=where,
                )
            try:
                nums = np.array([float(p) for p in parts])
            except ValueError:
                raise InputError("not a number", file=str(path), field=where) from None
            if not np.all(np.isfinite(nums)):
                raise InputError("non-finite number", file=str(path), field=where)
            if np.linalg.norm(nums[4:]) < 1e-9:
                raise InputError("quaternion is zero", file=str(path), field=where)
            stamps.append(float(nums[0]))
            mats.append(tum_to_matrix(nums[1:4], nums[4:]))
        if not mats:
            raise InputError("no poses", file=str(path))
        return np.array(stamps), np.stack(mats)

    def _find(self, folder: str, number: int, suffixes: tuple[str, ...]) -> Path | None:
        stem = f"{number:06d}"
        for suffix in suffixes:
            p = self.root / folder / f"{stem}{suffix}"
            if p.is_file():
                return p
        return None

    @property
    def uses_pointmaps(self) -> bool:
        return (self.root / "pointmap").is_dir() and not (self.root / "depth").is_dir()

    def _check_files(self) -> None:
        if not (self.root / "rgb").is_dir():
            raise InputError("no rgb/ folder", file=str(self.root))
        if not (self.root / "depth").is_dir() and not (self.root / "pointmap").is_dir():
            raise InputError("neither depth/ nor pointmap/ folder", file=str(self.root))
        for i in range(len(self)):
            if self._find("rgb", i, IMAGE_SUFFIXES) is None:
                raise InputError(f"no image for pose line {i + 1}", file=str(self.root / "rgb" / f"{i:06d}.png"))
            geo = self._find("pointmap", i, (".npy",)) if self.uses_pointmaps else self._find("depth", i, (".png",))
            if geo is None:
                folder, suffix = ("pointmap", ".npy") if self.uses_pointmaps else ("depth", ".png")
                raise InputError(
                    f"no {folder} for pose line {i + 1}", file=str(self.root / folder / f"{i:06d}{suffix}")
                )

    def _shape_check(self, arr: np.ndarray, path: Path, what: str, channels: int | None) -> None:
        h, w = self.intrinsics.height, self.intrinsics.width
        expected: tuple[int, ...] = (h, w) if channels is None else (h, w, channels)
        if tuple(arr.shape) != expected:
            raise InputError(
                f"{what} has shape {tuple(arr.shape)}, intrinsics say {expected}", file=str(path), field="shape"
            )

    def read_rgb(self, number: int) -> np.ndarray:
        import cv2

        path = self._find("rgb", number, IMAGE_SUFFIXES)
        if path is None:
            raise InputError("no such file", file=str(self.root / "rgb" / f"{number:06d}.png"))
        img = cv2.imdecode(np.fromfile(str(path), dtype=np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError("not a readable image", file=str(path))
        self._shape_check(img, path, "image", 3)
        return img

    def read_points(self, number: int) -> np.ndarray:
        """H x W x 3 float32 camera-frame points, NaN where there is no depth."""
        import cv2

        if self.uses_pointmaps:
            path = self.root / "pointmap" / f"{number:06d}.npy"
            try:
                pts = np.load(path, allow_pickle=False)
            except FileNotFoundError:
                raise InputError("no such file", file=str(path)) from None
            except (ValueError, OSError) as exc:
                raise InputError(f"not a .npy array: {exc}", file=str(path)) from None
            self._shape_check(pts, path, "pointmap", 3)
            if not np.issubdtype(pts.dtype, np.floating):
                raise InputError(f"must be float, got {pts.dtype}", file=str(path), field="dtype")
            pts = pts.astype(np.float32, copy=True)
            pts[~(pts[:, :, 2] > 0)] = np.nan
            return pts
        path = self.root / "depth" / f"{number:06d}.png"
        depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if depth is None:
            raise InputError("not a readable depth image", file=str(path))
        if depth.ndim != 2 or depth.dtype != np.uint16:
            raise InputError(
                f"depth must be single-channel uint16, got {depth.dtype} shape {depth.shape}",
                file=str(path),
                field="dtype",
            )
        self._shape_check(depth, path, "depth", None)
        return depth_to_points(depth.astype(np.float32) / np.float32(self.depth_scale), self.intrinsics)

    def read_mask(self, number: int) -> tuple[np.ndarray | None, dict[int, Detection]]:
        import cv2

        png = self.root / "masks" / f"{number:06d}.png"
        meta = self.root / "masks" / f"{number:06d}.json"
        if not png.is_file():
            if meta.is_file():
                raise InputError("mask labels without a mask image", file=str(png))
            return None, {}
        ids = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
        if ids is None:
            raise InputError("not a readable mask image", file=str(png))
        if ids.ndim != 2 or ids.dtype not in (np.uint16, np.uint8):
            raise InputError(f"mask must be single-channel uint16, got {ids.dtype} shape {ids.shape}", file=str(png))
        self._shape_check(ids, png, "mask", None)
        doc = _read_json(meta)
        if not isinstance(doc, dict):
            raise InputError("must be an object {id: {label, score}}", file=str(meta))
        dets: dict[int, Detection] = {}
        for key, val in doc.items():
            try:
                iid = int(key)
            except ValueError:
                raise InputError("instance id must be an integer", file=str(meta), field=str(key)) from None
            if iid <= 0 or iid > 65535:
                raise InputError("instance id must be in 1..65535", file=str(meta), field=str(key))
            if not isinstance(val, dict) or not isinstance(val.get("label"), str) or not val["label"].strip():
                raise InputError("needs a non-empty 'label'", file=str(meta), field=f"{key}.label")
            score = val.get("score", 1.0)
            if isinstance(score, bool) or not isinstance(score, int | float) or not 0 <= score <= 1:
                raise InputError(f"score must be in [0, 1], got {score!r}", file=str(meta), field=f"{key}.score")
            dets[iid] = Detection(iid, val["label"].strip(), float(score))
        return ids.astype(np.uint16), dets

    def frame(self, number: int) -> Frame:
        if not 0 <= number < len(self):
            raise IndexError(number)
        ids, dets = self.read_mask(number)
        return Frame(
            number=number,
            timestamp=float(self.timestamps[number]),
            pose_local_from_camera=self.poses[number],
            load_rgb=lambda: self.read_rgb(number),
            points_camera=self.read_points(number),
            instance_ids=ids,
            detections=dets,
        )

    def frames(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self.frame(i)


def open_recording(path: str | Path) -> Recording:
    return Recording(path)


def depth_to_points(depth_m: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Back-project an H x W depth image (metres, 0 = none) to H x W x 3 camera-frame points (NaN = none)."""
    h, w = depth_m.shape
    us = (np.arange(w, dtype=np.float32) - np.float32(intr.cx)) / np.float32(intr.fx)
    vs = (np.arange(h, dtype=np.float32) - np.float32(intr.cy)) / np.float32(intr.fy)
    z = np.where(depth_m > 0, depth_m, np.nan).astype(np.float32)
    pts = np.empty((h, w, 3), dtype=np.float32)
    pts[:, :, 0] = us[None, :] * z
    pts[:, :, 1] = vs[:, None] * z
    pts[:, :, 2] = z
    return pts


class RecordingWriter:
    """Writes a recording folder frame by frame (used by the renderer and by converters)."""

    def __init__(
        self,
        root: str | Path,
        *,
        index: int,
        intrinsics: Intrinsics,
        environment: str | None = None,
        session_id: str | None = None,
        recorded_at: str | None = None,
        metadata: dict[str, Any] | None = None,
        depth_scale: float = 1000.0,
        pointmaps: bool = False,
    ) -> None:
        self.root = Path(root)
        self.intrinsics = intrinsics
        self.depth_scale = float(depth_scale)
        self.pointmaps = pointmaps
        for sub in ("rgb", "pointmap" if pointmaps else "depth", "masks"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)
        doc: dict[str, Any] = {"format": FORMAT, "index": int(index)}
        if environment:
            doc["environment"] = environment
        doc["id"] = session_id or f"S{index}"
        if recorded_at:
            doc["recorded_at"] = recorded_at
        doc["metadata"] = metadata or {}
        doc["intrinsics"] = intrinsics.as_dict()
        doc["depth_scale"] = self.depth_scale
        (self.root / "session.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        self._poses: list[str] = ["# timestamp tx ty tz qx qy qz qw (camera to session-local)"]
        self._count = 0

    def add_frame(
        self,
        rgb_bgr: np.ndarray,
        pose_local_from_camera: np.ndarray,
        *,
        depth_m: np.ndarray | None = None,
        points_camera: np.ndarray | None = None,
        instance_ids: np.ndarray | None = None,
        detections: dict[int, tuple[str, float]] | None = None,
        timestamp: float | None = None,
    ) -> int:
        import cv2

        n = self._count
        stem = f"{n:06d}"
        cv2.imwrite(str(self.root / "rgb" / f"{stem}.png"), rgb_bgr)
        if self.pointmaps:
            if points_camera is None:
                raise ValueError("pointmap recording needs points_camera")
            np.save(self.root / "pointmap" / f"{stem}.npy", points_camera.astype(np.float32))
        else:
            if depth_m is None:
                raise ValueError("depth recording needs depth_m")
            raw = np.clip(np.nan_to_num(depth_m, nan=0.0) * self.depth_scale, 0, 65535)
            cv2.imwrite(str(self.root / "depth" / f"{stem}.png"), np.round(raw).astype(np.uint16))
        if instance_ids is not None:
            cv2.imwrite(str(self.root / "masks" / f"{stem}.png"), instance_ids.astype(np.uint16))
            doc = {str(k): {"label": lab, "score": round(float(sc), 4)} for k, (lab, sc) in (detections or {}).items()}
            (self.root / "masks" / f"{stem}.json").write_text(json.dumps(doc), encoding="utf-8")
        t, q = matrix_to_tum(pose_local_from_camera)
        ts = float(n) if timestamp is None else float(timestamp)
        self._poses.append(" ".join(f"{v:.9g}" for v in (ts, *t, *q)))
        self._count += 1
        (self.root / "poses.txt").write_text("\n".join(self._poses) + "\n", encoding="utf-8")
        return n
