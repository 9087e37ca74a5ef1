"""Structural integrity check: is this session's frame the memory's frame?

Before any update, the session's frame error is estimated as a rigid transform (a yaw about the vertical axis
plus a 3-D translation, observed = R p + t) by a robust fit over correspondences between the session's
observations and stable tracks (volatility at most `anchor_max_volatility`, a committed place, not gone).
Correspondences come from label compatibility and geometry only (every compatible pair within
`search_radius_m`), so the check needs no appearance threshold and works without embeddings.

1. RANSAC, deterministic: hypotheses from one correspondence (a pure shift), from pairs of correspondences
   (yaw and shift; pairs whose lengths disagree are skipped), and the identity. Each is scored by the number
   of correspondences it explains within `inlier_radius_m` (one per observation and per track).
2. The best hypothesis is refined by least squares on its inliers (twice, re-selecting inliers).
3. Its shift at the anchors' centroid and its yaw are tested against the residual noise of the fit: the
   session is held when the shift exceeds tau_align and `z` standard errors, or when the yaw moves the anchors
   by more than `tau_rotation_m` (the farthest anchor) and exceeds `z` standard errors. Noise is measured in the session
   itself and in earlier verified sessions, so a memory with noisy positions needs more evidence than a precise
   one, and a decision on few anchors more than one on many. The verdict must survive dropping any one anchor.

Anchors that really moved are outliers of the fit; a third of them moving leaves the check intact. With fewer
than `min_anchors` inliers the session is `unverifiable` and passes unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import norm as normal
from scipy.stats import t as student_t

from ltmem.config import AlignmentConfig
from ltmem.memory.labels import LabelMatcher, label_key
from ltmem.memory.queries import CHI3_MEDIAN
from ltmem.memory.state import EnvironmentState
from ltmem.models import IntegrityStatus, Observation, Status


@dataclass(frozen=True)
class RigidCorrection:
    """observed = R(yaw) p + t: the session's frame error (apply `undo` to bring observations back)."""

    yaw_rad: float
    translation_m: tuple[float, float, float]

    def apply(self, points: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return np.asarray(points, dtype=np.float64) @ rot.T + np.asarray(self.translation_m)

    def undo(self, points: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return (np.asarray(points, dtype=np.float64) - np.asarray(self.translation_m)) @ rot


@dataclass(frozen=True)
class IntegrityCheck:
    status: IntegrityStatus
    anchors: int
    """Correspondences the fit explains (inliers)."""
    correspondences: int = 0
    unmoved: int = 0
    """Correspondences the memory's own frame explains (no correction) within the inlier radius."""
    residual_m: float | None = None
    """RMS distance of the inliers after the fit."""
    shift_m: float | None = None
    """How far the estimated frame error moves the anchors' centroid."""
    yaw_deg: float | None = None
    correction: RigidCorrection | None = None
    anchor_ids: tuple[str, ...] = ()
    reason: str = ""

    @property
    def held(self) -> bool:
        return self.status == IntegrityStatus.HELD

    def details(self) -> dict[str, Any]:
        """The outcome as stored with the session and exported."""
        out: dict[str, Any] = {"status": self.status.value, "anchors": self.anchors}
        if self.correspondences:
            out["unmoved"] = self.unmoved
        if self.residual_m is not None:
            out["residual_m"] = round(self.residual_m, 4)
        if self.shift_m is not None:
            out["shift_m"] = round(self.shift_m, 4)
        if self.yaw_deg is not None:
            out["yaw_deg"] = round(self.yaw_deg, 3)
        if self.correction is not None and self.status != IntegrityStatus.VERIFIED:
            out["translation_m"] = [round(v, 4) for v in self.correction.translation_m]
        if self.reason:
            out["reason"] = self.reason
        return out


def _fit(p: np.ndarray, q: np.ndarray, w: np.ndarray | None = None) -> RigidCorrection:
    """Weighted least-squares yaw + translation with q ~ R p + t (Kabsch in the horizontal plane, mean in z)."""
    w = np.ones(len(p)) if w is None else w
    pc, qc = (w[:, None] * p).sum(axis=0) / w.sum(), (w[:, None] * q).sum(axis=0) / w.sum()
    a, b = p[:, :2] - pc[:2], q[:, :2] - qc[:2]
    cross = float(np.sum(w * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])))
    yaw = math.atan2(cross, float(np.sum(w[:, None] * a * b)))
    c, s = math.cos(yaw), math.sin(yaw)
    t = (qc[0] - (c * pc[0] - s * pc[1]), qc[1] - (s * pc[0] + c * pc[1]), qc[2] - pc[2])
    return RigidCorrection(yaw, (float(t[0]), float(t[1]), float(t[2])))


def _repeated_median(p: np.ndarray, q: np.ndarray) -> RigidCorrection:
    """Siegel's repeated median of the pairwise yaws (pairs at least a metre apart horizontally), then the
    median shift: half of the correspondences may be wrong and the fit holds."""
    dp = p[None, :, :2] - p[:, None, :2]
    dq = q[None, :, :2] - q[:, None, :2]
    cross = dp[..., 0] * dq[..., 1] - dp[..., 1] * dq[..., 0]
    dot = np.sum(dp * dq, axis=2)
    angles = np.arctan2(cross, dot)
    valid = np.linalg.norm(dp, axis=2) >= 1.0
    per_anchor = [float(np.median(angles[i][valid[i]])) for i in range(len(p)) if valid[i].any()]
    yaw = float(np.median(per_anchor)) if per_anchor else 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    t = np.median(q - p @ rot.T, axis=0)
    return RigidCorrection(yaw, (float(t[0]), float(t[1]), float(t[2])))


def _inliers(
    corr: RigidCorrection | None, p: np.ndarray, q: np.ndarray, oi: np.ndarray, ti: np.ndarray, radius: float
) -> tuple[np.ndarray, float]:
    """Indices of correspondences explained within `radius`, one per observation and per track (closest
    first), and their summed squared residual."""
    pred = p if corr is None else corr.apply(p)
    res = np.sqrt(np.einsum("ij,ij->i", pred - q, pred - q))
    cand = np.flatnonzero(res <= radius)
    cand = cand[np.argsort(res[cand], kind="stable")]
    used_o: set[int] = set()
    used_t: set[int] = set()
    keep = []
    for k in cand:
        o, t = int(oi[k]), int(ti[k])
        if o in used_o or t in used_t:
            continue
        used_o.add(o)
        used_t.add(t)
        keep.append(int(k))
    idx = np.asarray(keep, dtype=np.int64)
    return idx, float(np.sum(res[idx] ** 2)) if len(idx) else 0.0


def _hypotheses(
    p: np.ndarray, q: np.ndarray, unique: np.ndarray, config: AlignmentConfig, seed: int
) -> list[tuple[RigidCorrection, int]]:
    """Frame hypotheses with the size of the sample each was made from (1: a shift, 2: yaw and shift)."""
    n = len(p)
    rng = np.random.default_rng(seed)
    # Shifts: from every label-unique correspondence and a sample of the others (each is one hypothesis).
    singles = np.flatnonzero(unique)
    rest = np.flatnonzero(~unique)
    if len(singles) > config.ransac_hypotheses:
        singles = np.sort(rng.choice(singles, size=config.ransac_hypotheses, replace=False))
    if len(rest) > config.ransac_hypotheses:
        rest = np.sort(rng.choice(rest, size=config.ransac_hypotheses, replace=False))
    hyps = [
        (RigidCorrection(0.0, tuple(float(v) for v in q[k] - p[k])), 1)  # type: ignore[arg-type]
        for k in np.concatenate([singles, rest])
    ]
    # Pairs: every pair of label-unique correspondences when they are few, plus random pairs up to a budget.
    first = np.flatnonzero(unique)
    pairs: list[tuple[int, int]] = []
    if 2 <= len(first) <= 40:
        pairs = [(int(a), int(b)) for i, a in enumerate(first) for b in first[i + 1 :]]
    budget = max(0, config.ransac_hypotheses - len(pairs))
    if n >= 2 and budget:
        draws = rng.integers(0, n, size=(budget, 2))
        pairs += [(int(a), int(b)) for a, b in draws if a != b]
    max_yaw = math.radians(config.max_yaw_deg)
    for a, b in pairs:
        dp, dq = p[b, :2] - p[a, :2], q[b, :2] - q[a, :2]
        lp, lq = float(np.hypot(*dp)), float(np.hypot(*dq))
        if lp < 2 * config.inlier_radius_m or abs(lp - lq) > 2 * config.inlier_radius_m:
            continue
        corr = _fit(p[[a, b]], q[[a, b]])
        if abs(corr.yaw_rad) <= max_yaw:
            hyps.append((corr, 2))
    return hyps


@dataclass(frozen=True)
class _Test:
    correction: RigidCorrection
    shift_m: float
    yaw_rad: float
    rms_m: float
    shifted: bool
    rotated: bool


def _test(p: np.ndarray, q: np.ndarray, w: np.ndarray, samples: int, config: AlignmentConfig) -> _Test:
    """Weighted fit of the frame error and whether its shift or yaw is both large and significant."""
    corr = _fit(p, q, w)
    n = len(p)
    res = corr.apply(p) - q
    dof = max(1, 3 * n - 4)
    # Data that disagree with the noise the anchors are known for inflate it (never deflate it).
    inflation = math.sqrt(max(1.0, float(np.sum(w[:, None] * res**2)) / dof))
    critical = float(student_t.ppf(1.0 - normal.sf(config.z), dof + 3 * samples))
    centroid = (w[:, None] * p).sum(axis=0) / w.sum()
    shift = float(np.linalg.norm(corr.apply(centroid[None, :])[0] - centroid))
    radii = np.linalg.norm(p[:, :2] - centroid[:2], axis=1)
    yaw = corr.yaw_rad
    # Standard errors of the weighted fit: of the shift at the weighted centroid, and of the yaw.
    se_shift = inflation / math.sqrt(float(w.sum()))
    moment = float(np.sum(w * radii**2))
    se_yaw = inflation / math.sqrt(moment) if moment > 0 else math.inf
    shifted = shift > config.tau_align_m and shift > critical * se_shift
    # A yaw needs an anchor beyond the two that fix it: three points always fit some rotation well.
    rotated = (
        n > config.min_anchors
        and abs(yaw) * float(np.max(radii)) > config.tau_rotation_m
        and abs(yaw) > critical * se_yaw
    )
    rms = math.sqrt(float(np.mean(np.sum(res**2, axis=1))))
    return _Test(corr, shift, yaw, rms, shifted, rotated)


def _anchor_noise(tracks: Sequence[Any], fallback: float, floor: float) -> tuple[np.ndarray, int]:
    """Per-axis position noise of each anchor from its residual history (median), and how many residuals
    that rests on; tracks with fewer than two residuals take the median noise of the others (or `fallback`)."""
    own = [
        max(float(np.median(t.residuals_m)) / CHI3_MEDIAN, floor) if len(t.residuals_m) >= 2 else None
        for t in tracks
    ]
    known = [x for x in own if x is not None]
    typical = float(np.median(known)) if known else max(fallback, floor)
    samples = sum(len(t.residuals_m) for t, x in zip(tracks, own, strict=True) if x is not None)
    return np.array([typical if x is None else x for x in own]), samples


def _stable(state: EnvironmentState, config: AlignmentConfig) -> list[Any]:
    out = [
        t
        for t in state.tracks.values()
        if t.volatility <= config.anchor_max_volatility
        and t.position is not None
        and not t.multi_hypothesis
        and t.status != Status.ABSENT
    ]
    out.sort(key=lambda t: t.track_id)
    if len(out) > config.max_anchors:
        # A deterministic, evenly spread subset: the fit needs a few hundred anchors, not all.
        step = len(out) / config.max_anchors
        out = [out[int(k * step)] for k in range(config.max_anchors)]
    return out


def check(
    state: EnvironmentState,
    observations: Sequence[Observation],
    labels: LabelMatcher,
    config: AlignmentConfig,
    seed: int = 0,
) -> IntegrityCheck:
    """Estimate the session's frame error against Live memory and decide verified / held / unverifiable."""
    anchors = _stable(state, config)
    if not anchors:
        why = "first session of the environment" if not state.tracks else "no stable track to compare with"
        return IntegrityCheck(IntegrityStatus.UNVERIFIABLE, 0, reason=why)
    anchor_pos = np.array([t.position for t in anchors], dtype=np.float64)
    obs_pos = np.array([o.centroid for o in observations], dtype=np.float64).reshape(-1, 3)
    groups = labels.groups([t.label for t in anchors] + [o.label for o in observations])
    anchor_keys = [label_key(t.label) for t in anchors]
    by_key: dict[str, list[int]] = {}
    for j, k in enumerate(anchor_keys):
        by_key.setdefault(k, []).append(j)
    obs_by_key: dict[str, list[int]] = {}
    for i, o in enumerate(observations):
        obs_by_key.setdefault(label_key(o.label), []).append(i)
    oi_parts, ti_parts = [], []
    for key, members in sorted(obs_by_key.items()):
        partners = [j for k in sorted(groups.get(key, {key})) for j in by_key.get(k, [])]
        if not partners:
            continue
        rows, cols = np.asarray(members), np.asarray(partners)
        d = np.linalg.norm(obs_pos[rows][:, None, :] - anchor_pos[cols][None, :, :], axis=2)
        r, c = np.nonzero(d <= config.search_radius_m)
        oi_parts.append(rows[r])
        ti_parts.append(cols[c])
    oi = np.concatenate(oi_parts) if oi_parts else np.zeros(0, dtype=np.int64)
    ti = np.concatenate(ti_parts) if ti_parts else np.zeros(0, dtype=np.int64)
    n_corr = len(oi)
    if n_corr < config.min_anchors:
        why = f"{n_corr} anchor correspondences, fewer than {config.min_anchors}"
        return IntegrityCheck(IntegrityStatus.UNVERIFIABLE, 0, n_corr, reason=why)
    p, q = anchor_pos[ti], obs_pos[oi]
    # A correspondence is label-unique when neither side has another compatible partner.
    o_count = np.bincount(oi, minlength=len(observations))
    t_count = np.bincount(ti, minlength=len(anchors))
    unique = (o_count[oi] == 1) & (t_count[ti] == 1)

    radius = config.inlier_radius_m
    n_seen = len(set(oi.tolist()))
    id_idx, _ = _inliers(None, p, q, oi, ti, radius)
    # A frame error replaces the identity only when it explains `model_margin` more correspondences, at least
    # two beyond the sample it was made from, and `min_inlier_share` of the observations with a correspondence: a
    # frame error moves everything, while a few objects that happened to move alike explain a minority.
    best: RigidCorrection | None = None
    best_idx, best_sse = id_idx, math.inf
    for h, sample in _hypotheses(p, q, unique, config, seed):
        idx, sse = _inliers(h, p, q, oi, ti, radius)
        if (
            len(idx) < max(config.min_anchors, sample + 2, config.min_inlier_share * n_seen)
            or len(idx) < len(id_idx) + config.model_margin
        ):
            continue
        if best is None or len(idx) > len(best_idx) or (len(idx) == len(best_idx) and sse < best_sse - 1e-12):
            best, best_idx, best_sse = h, idx, sse
    if len(best_idx) < config.min_anchors:
        return IntegrityCheck(
            IntegrityStatus.UNVERIFIABLE,
            len(best_idx),
            n_corr,
            reason=f"only {len(best_idx)} anchors agree on any frame, fewer than {config.min_anchors}",
        )
    # Refine on the hypothesis' inliers: a repeated-median fit (robust to the anchors that moved a little, within
    # the inlier radius), inliers again within `z_inlier` robust standard deviations, then least squares on them.
    idx = best_idx
    robust = _repeated_median(p[idx], q[idx])
    res_norm = np.linalg.norm(robust.apply(p[idx]) - q[idx], axis=1)
    spread_sd = max(float(np.median(res_norm)) / CHI3_MEDIAN, config.noise_floor_m)
    keep = idx[res_norm <= config.z_inlier * spread_sd]
    if len(keep) >= config.min_anchors:
        idx = keep
    # Each anchor weighs by its own position noise, as its history of unchanged sessions measured it (a sofa's
    # centroid wanders more than a mug's); anchors without history take the typical noise of those with one.
    noise, samples = _anchor_noise([anchors[int(ti[k])] for k in idx], spread_sd, config.noise_floor_m)
    test = _test(p[idx], q[idx], 1.0 / noise**2, samples, config)
    shifted, rotated = test.shifted, test.rotated
    if shifted or rotated:
        # The verdict must not rest on one anchor: dropping any single one keeps the same verdict.
        for drop in range(len(idx)):
            rest = np.delete(np.arange(len(idx)), drop)
            again = _test(p[idx][rest], q[idx][rest], 1.0 / noise[rest] ** 2, samples, config)
            shifted, rotated = shifted and again.shifted, rotated and again.rotated
    n, corr, rms, shift, yaw = len(idx), test.correction, test.rms_m, test.shift_m, test.yaw_rad
    ids = tuple(sorted(anchors[int(ti[k])].track_id for k in idx))
    status = IntegrityStatus.HELD if (shifted or rotated) else IntegrityStatus.VERIFIED
    reason = ""
    if status == IntegrityStatus.HELD:
        parts = [f"shift {shift:.2f} m"] if shifted else []
        parts += [f"yaw {math.degrees(yaw):.1f} deg"] if rotated else []
        reason = " and ".join(parts) + f" over {n} anchors"
    return IntegrityCheck(
        status,
        n,
        n_corr,
        len(id_idx),
        residual_m=rms,
        shift_m=shift,
        yaw_deg=math.degrees(yaw),
        correction=corr,
        anchor_ids=ids,
        reason=reason,
    )
