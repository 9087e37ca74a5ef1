"""Sim(3) and point-cloud helpers in plain numpy (no heavy imports).

A similarity is a 4 x 4 matrix [[s R, t], [0, 1]] acting on points as p' = s R p + t. Note that gtsam's
`Similarity3(R, t, s)` acts as s (R p + t): use `to_gtsam` / `from_gtsam` to convert.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "apply",
    "compose",
    "from_gtsam",
    "inverse",
    "make_sim3",
    "rot_z",
    "rotation_angle_deg",
    "scale_of",
    "sim3_error",
    "to_gtsam",
    "umeyama",
]


def make_sim3(rotation: np.ndarray | None = None, translation: Any = (0.0, 0.0, 0.0), scale: float = 1.0) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = float(scale) * (np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64))
    m[:3, 3] = np.asarray(translation, dtype=np.float64)
    return m


def rot_z(yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def scale_of(m: np.ndarray) -> float:
    return float(np.cbrt(np.linalg.det(np.asarray(m)[:3, :3])))


def rotation_of(m: np.ndarray) -> np.ndarray:
    return np.asarray(m)[:3, :3] / scale_of(m)


def apply(m: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4 x 4 similarity to N x 3 points."""
    pts = np.asarray(points, dtype=np.float64)
    return pts @ np.asarray(m)[:3, :3].T + np.asarray(m)[:3, 3]


def compose(*ms: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    for m in ms:
        out = out @ m
    return out


def inverse(m: np.ndarray) -> np.ndarray:
    s = scale_of(m)
    r = rotation_of(m)
    inv = np.eye(4)
    inv[:3, :3] = r.T / s
    inv[:3, 3] = -(r.T @ np.asarray(m)[:3, 3]) / s
    return inv


def rotation_angle_deg(r: np.ndarray) -> float:
    c = (float(np.trace(r)) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def sim3_error(estimate: np.ndarray, truth: np.ndarray, points: np.ndarray | None = None) -> dict[str, float]:
    """Error of an estimated similarity: translation (world units), rotation (deg), relative scale error, and,
    when `points` (local frame) are given, the mean world-position error over them."""
    d = inverse(truth) @ estimate
    out = {
        "translation": float(np.linalg.norm(estimate[:3, 3] - truth[:3, 3])),
        "rotation_deg": rotation_angle_deg(rotation_of(d)),
        "scale_rel": abs(scale_of(estimate) / scale_of(truth) - 1.0),
    }
    if points is not None and len(points):
        out["points_mean"] = float(np.linalg.norm(apply(estimate, points) - apply(truth, points), axis=1).mean())
    return out


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> np.ndarray:
    """Least-squares similarity mapping src points onto dst points (Umeyama 1991); N >= 3."""
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    u, sv, vt = np.linalg.svd(cov)
    d = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        d[2, 2] = -1.0
    r = u @ d @ vt
    var_s = float((xs**2).sum() / len(src))
    s = float(np.trace(np.diag(sv) @ d) / var_s) if with_scale and var_s > 0 else 1.0
    return make_sim3(r, mu_d - s * r @ mu_s, s)


def to_gtsam(m: np.ndarray) -> Any:
    import gtsam

    s = scale_of(m)
    r = rotation_of(m)
    u, _, vt = np.linalg.svd(r)
    r = u @ vt
    return gtsam.Similarity3(gtsam.Rot3(r), np.asarray(m)[:3, 3] / s, s)


def from_gtsam(sim: Any) -> np.ndarray:
    s = float(sim.scale())
    return make_sim3(sim.rotation().matrix(), s * np.asarray(sim.translation()).ravel(), s)
