"""Structural integrity check: is this session's frame the memory's frame?

Before any update, the session's frame error is estimated as a rigid transform (a yaw about the vertical axis, which
the anchors' places show (`frame`), plus a 3-D translation, observed = R p + t) by a robust fit over correspondences
between the session's observations and stable tracks (volatility at most `anchor_max_volatility`, a committed place,
not gone, and not placed by one sighting in a session the check could not verify).
Correspondences come from label compatibility and geometry only (every compatible pair, or those within
`search_radius_m`), so the check needs no appearance threshold and works without embeddings.

1. Each anchor's noise comes from its own history of unchanged sessions; anchors without one take what the
   environment's anchors say about objects of their size (`anchor_noise`), and with no history anywhere
   `inlier_radius_m` is the 3-sigma prior. A correspondence is explained by a hypothesis when its residual is
   within a `z_inlier`-sigma deviation of its anchor's noise.
2. RANSAC, deterministic: hypotheses from one correspondence (a pure shift), from pairs of correspondences
   (yaw and shift; pairs whose lengths disagree are skipped), and the identity, scored by MSAC (squared
   normalised residuals of the inliers plus a fixed cost per unexplained observation). A frame error must explain
   most observations, and more than the identity by a margin plus what the memory's own symmetry under it
   explains (remembered look-alikes it maps onto each other). Look-alikes need more of the session than distinct
   objects, unless the identity explains too little to verify it and the frame maps no look-alike onto another.
3. The best hypothesis is refined by weighted least squares on its inliers, re-selecting them until they settle
   (a set the re-fit grows must still explain most observations).
4. Its shift at the anchors' centroid and its yaw are tested against the noise: the session is held when the
   error is significant (`z` standard errors, Student's t) and could reach tau_align (tau_rotation_m at the
   farthest anchor) within `tau_reach_se` standard errors. A memory with noisy positions needs more evidence
   than a precise one, and a decision on few anchors more than one on many. The verdict (held or not, by shift
   or by yaw) must survive dropping any one anchor; a verified session records the smallest shift and yaw it
   would have held (its sensitivity).

Anchors that really moved are outliers of the fit; a third of them moving leaves the check intact. With fewer
than `min_anchors` inliers the session is `unverifiable` and passes unchanged. The places such a session set, and
those of a verified session whose estimated shift reached tau_align without being significant, anchor a later
check only once seen again (ltmem.memory.vouching).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import chi2
from scipy.stats import norm as normal
from scipy.stats import t as student_t

from ..config import AlignmentConfig
from ..models import IntegrityStatus, Observation, Status
from .anchor_noise import anchor_noise, footprint
from .frame import Z_UP, horizontal, in_frame, vertical_axis
from .labels import LabelMatcher, label_key
from .queries import CHI3_MEDIAN
from .state import EnvironmentState


@dataclass(frozen=True)
class RigidCorrection:
    """observed = R(yaw) p + t: the session's frame error (apply `undo` to bring observations back). The yaw turns
    about the frame's vertical axis `up_axis` (0 x, 1 y, 2 z), right-handed."""

    yaw_rad: float
    translation_m: tuple[float, float, float]
    up_axis: int = Z_UP

    def rotation(self) -> np.ndarray:
        a, b, up = horizontal(self.up_axis)
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        rot = np.zeros((3, 3))
        rot[a, a], rot[a, b], rot[b, a], rot[b, b], rot[up, up] = c, -s, s, c, 1.0
        return rot

    def apply(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, dtype=np.float64) @ self.rotation().T + np.asarray(self.translation_m)

    def undo(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points, dtype=np.float64) - np.asarray(self.translation_m)) @ self.rotation()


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
    detectable_shift_m: float | None = None
    """The check's sensitivity in this session: the smallest shift, and yaw, it would have held."""
    detectable_yaw_deg: float | None = None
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
        if self.status == IntegrityStatus.VERIFIED and self.detectable_shift_m is not None:
            out["detectable_shift_m"] = round(self.detectable_shift_m, 3)
            if self.detectable_yaw_deg is not None and math.isfinite(self.detectable_yaw_deg):
                out["detectable_yaw_deg"] = round(self.detectable_yaw_deg, 2)
        if self.correction is not None and self.status != IntegrityStatus.VERIFIED:
            out["translation_m"] = [round(v, 4) for v in self.correction.translation_m]
        if self.correction is not None and self.correction.up_axis != Z_UP:
            out["up_axis"] = "xyz"[self.correction.up_axis]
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


def _inliers(
    corr: RigidCorrection | None,
    p: np.ndarray,
    q: np.ndarray,
    oi: np.ndarray,
    ti: np.ndarray,
    sigma: np.ndarray,
    cutoff: float,
) -> tuple[np.ndarray, float]:
    """Correspondences explained within `cutoff` of their own noise `sigma` (one per observation and per track,
    best first), and their summed squared normalised residual."""
    pred = p if corr is None else corr.apply(p)
    res = np.sqrt(np.einsum("ij,ij->i", pred - q, pred - q)) / sigma
    cand = np.flatnonzero(res <= cutoff)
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
    detectable_shift_m: float
    """The smallest shift (yaw) this fit would have held: its sensitivity."""
    detectable_yaw_rad: float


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
    # Significant, and tau within reach: a true error of exactly tau is caught, not left to a coin flip.
    reach = config.tau_reach_se
    shifted = shift + reach * se_shift > config.tau_align_m and shift > critical * se_shift
    # A yaw needs an anchor beyond the two that fix it: three points always fit some rotation well.
    rotated = (
        n > config.min_anchors
        and (abs(yaw) + reach * se_yaw) * float(np.max(radii)) > config.tau_rotation_m
        and abs(yaw) > critical * se_yaw
    )
    rms = math.sqrt(float(np.mean(np.sum(res**2, axis=1))))
    min_shift = max(config.tau_align_m - reach * se_shift, critical * se_shift)
    reach_yaw = config.tau_rotation_m / float(np.max(radii)) - reach * se_yaw if np.max(radii) > 0 else math.inf
    min_yaw = max(reach_yaw, critical * se_yaw) if n > config.min_anchors else math.inf
    return _Test(corr, shift, yaw, rms, shifted, rotated, min_shift, min_yaw)


def _cutoff(z: float) -> float:
    """The norm of a 3-D normal deviation as rare as a two-sided `z`-sigma event of a 1-D one."""
    return math.sqrt(float(chi2.ppf(1.0 - 2.0 * normal.sf(z), 3)))


def _stable(state: EnvironmentState, config: AlignmentConfig) -> list[Any]:
    # A place set by one sighting in a session that does not vouch for its frame (`vouching`) is not an anchor until
    # seen again: had that session been misaligned, its places would make the healthy session after it look
    # misaligned instead.
    out = [
        t
        for t in state.tracks.values()
        if t.volatility <= config.anchor_max_volatility
        and t.position is not None
        and not t.multi_hypothesis
        and t.status != Status.ABSENT
        and not (t.support == 1 and t.last_seen_session in state.unverified_sessions)
    ]
    out.sort(key=lambda t: t.track_id)
    if len(out) > config.max_anchors:
        # A deterministic, evenly spread subset: the fit needs a few hundred anchors, not all.
        step = len(out) / config.max_anchors
        out = [out[int(k * step)] for k in range(config.max_anchors)]
    return out


def _look_alike_pairs(keys: Sequence[str], groups: dict[str, set[str]]) -> tuple[np.ndarray, np.ndarray]:
    """Every ordered pair of distinct anchors with compatible labels."""
    by_key: dict[str, list[int]] = {}
    for j, k in enumerate(keys):
        by_key.setdefault(k, []).append(j)
    a, b = [], []
    for j, k in enumerate(keys):
        for other in sorted(groups.get(k, {k})):
            for m in by_key.get(other, []):
                if m != j:
                    a.append(j)
                    b.append(m)
    return np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)


def _anchor_sizes(
    observations: Sequence[Observation], oi: np.ndarray, ti: np.ndarray, n: int, up: int
) -> list[float | None]:
    """Each anchor's horizontal size (the larger footprint side, as its compatible observations in this session
    measure it: median), or None where no observation has an extent."""
    size = np.array([footprint(o.extent, up) for o in observations], dtype=np.float64)  # None -> nan
    s = size[oi]
    keep = ~np.isnan(s)
    s, t = s[keep], ti[keep]
    order = np.argsort(t, kind="stable")
    s, t = s[order], t[order]
    starts = np.searchsorted(t, np.arange(n), side="left")
    ends = np.searchsorted(t, np.arange(n), side="right")
    return [float(np.median(s[a:b])) if b > a else None for a, b in zip(starts, ends, strict=True)]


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
    # Internally the vertical axis is the last one (the frame's own order, cyclically permuted), so every fit below
    # turns about it; the correction is handed back in the frame's own axes.
    anchor_pos = np.array([t.position for t in anchors], dtype=np.float64)
    up = vertical_axis(anchor_pos)
    order = list(horizontal(up))
    anchor_pos = anchor_pos[:, order]
    obs_pos = np.array([o.centroid for o in observations], dtype=np.float64).reshape(-1, 3)[:, order]
    groups = labels.groups([n for t in anchors for n in t.names()] + [o.label for o in observations])
    anchor_keys = [label_key(t.label) for t in anchors]
    by_key: dict[str, list[int]] = {}
    for j, t in enumerate(anchors):
        for k in t.name_keys():  # an anchor answers to its aliases too
            by_key.setdefault(k, []).append(j)
    obs_by_key: dict[str, list[int]] = {}
    for i, o in enumerate(observations):
        obs_by_key.setdefault(label_key(o.label), []).append(i)
    oi_parts, ti_parts = [], []
    for key, members in sorted(obs_by_key.items()):
        partners = sorted({j for k in groups.get(key, {key}) for j in by_key.get(k, [])})
        if not partners:
            continue
        rows, cols = np.asarray(members), np.asarray(partners)
        d = np.linalg.norm(obs_pos[rows][:, None, :] - anchor_pos[cols][None, :, :], axis=2)
        if len(cols) > config.max_partners:
            # Only each observation's nearest compatible anchors: the work stays linear in the session's size,
            # and a label's few look-alikes are all kept however far a gross frame error carried them.
            far = np.argpartition(d, config.max_partners - 1, axis=1)[:, config.max_partners :]
            np.put_along_axis(d, far, math.inf, axis=1)
        radius = math.inf if config.search_radius_m is None else config.search_radius_m
        r, c = np.nonzero(np.isfinite(d) & (d <= radius))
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

    # Each correspondence is judged against its anchor's own position noise, as the anchor's history of unchanged
    # sessions measured it (a sofa's centroid wanders more than a mug's); anchors without history take what the
    # others say about objects of their size, and with no history anywhere the prior `inlier_radius_m` is the cut-off.
    cutoff = _cutoff(config.z_inlier)
    sizes = _anchor_sizes(observations, oi, ti, len(anchors), up)
    noise, samples = anchor_noise(anchors, sizes, config.inlier_radius_m / cutoff, config.noise_floor_m)
    sigma = noise[ti]
    n_seen = len(set(oi.tolist()))

    def cost(idx: np.ndarray, sse: float) -> float:
        # MSAC: an inlier costs its squared normalised residual, an unexplained observation the cut-off's square.
        return sse + cutoff**2 * (n_seen - len(idx))

    id_idx, id_sse = _inliers(None, p, q, oi, ti, sigma, cutoff)

    # A frame error replaces the identity only when it explains the correspondences better (lower cost), explains
    # `model_margin` more of them (a lattice of look-alikes fits a one-bay shift or a flip nearly as well), at least
    # two beyond the sample it was made from, and most of the observations: a frame error moves everything, while a
    # few objects that happened to move alike explain a minority. Look-alikes coincide with a shift by chance (cars
    # in a lattice of bays), so a frame error they carry must explain `min_inlier_share` of the observations with a
    # correspondence. Distinct objects (label-unique correspondences) do not: a frame error that `min_anchors` of
    # them agree on needs a majority, the breakdown point of a robust fit, of the observations that either frame
    # explains. Objects neither explains moved under both readings and say nothing between them; in a much-changed
    # room they outnumbered the few unmoved ones, and a misaligned session was applied.
    explained_by_identity = set(oi[id_idx].tolist())

    def explains_most(idx: np.ndarray, sample: int, h: RigidCorrection | None = None) -> bool:
        distinct = int(np.count_nonzero(unique[idx])) >= config.min_anchors
        if not distinct and h is not None and len(id_idx) < config.min_anchors:
            # The memory's frame explains too little to be verified: the choice is between a frame that several
            # look-alikes agree on and none. One that maps no remembered look-alike onto another is not the memory's
            # own symmetry (a car park's bays), so the look-alikes count as distinct objects do.
            distinct = symmetry(h) == 0
        if not distinct:
            need = config.min_inlier_share * n_seen
        else:
            need = config.min_inlier_share_distinct * len(explained_by_identity | set(oi[idx].tolist()))
        return len(idx) >= max(config.min_anchors, sample + 2, need)

    # The memory's own look-alike pairs: a frame error that maps many anchors onto other anchors (a shift by one
    # bay of a car park) explains that many unchanged objects of a healthy session by coincidence, so it must
    # explain that many more than the identity before it counts.
    pairs: list[tuple[np.ndarray, np.ndarray]] = []  # built once, and only when a frame error comes close
    mapped: dict[RigidCorrection, int] = {}  # per hypothesis: asked by the look-alike rule and by the margin

    def symmetry(h: RigidCorrection) -> int:
        if h not in mapped:
            if not pairs:
                pairs.append(_look_alike_pairs(anchor_keys, groups))
            aj, ak = pairs[0]
            mapped[h] = len(_inliers(h, anchor_pos[aj], anchor_pos[ak], aj, ak, noise[ak], cutoff)[0]) if len(aj) else 0
        return mapped[h]

    best_idx, best_cost = id_idx, cost(id_idx, id_sse)
    most = len(id_idx)  # the most correspondences any frame explains (the reason of an unverifiable session)
    for h, sample in _hypotheses(p, q, unique, config, seed):
        idx, sse = _inliers(h, p, q, oi, ti, sigma, cutoff)
        most = max(most, len(idx))
        if len(idx) < len(id_idx) + config.model_margin or not explains_most(idx, sample, h):
            continue
        total = cost(idx, sse)
        if total < best_cost - 1e-9 and len(idx) >= len(id_idx) + config.model_margin + symmetry(h):
            best_idx, best_cost = idx, total
    if len(best_idx) < config.min_anchors:
        return IntegrityCheck(
            IntegrityStatus.UNVERIFIABLE,
            len(best_idx),
            n_corr,
            reason=f"no frame explains enough of the {n_seen} observations with an anchor (the best explains {most})",
        )
    # Refine: a weighted least-squares fit on the inliers, inliers again, until the set settles. A set the fit grows
    # must still explain most observations, as a hypothesis must: the identity's few inliers in a much-changed
    # scene, re-fitted, must not recruit look-alikes into a frame error that no hypothesis could make stand.
    idx = best_idx
    for _ in range(3):
        settled, _sse = _inliers(_fit(p[idx], q[idx], 1.0 / sigma[idx] ** 2), p, q, oi, ti, sigma, cutoff)
        if len(settled) < config.min_anchors or np.array_equal(np.sort(settled), np.sort(idx)):
            break
        if len(settled) > len(idx) and not explains_most(settled, 0):
            break
        idx = settled
    # The verdict is tested on what either frame explains. An object the memory's own frame explains and the frame
    # error does not speaks against the error: on stress seeds other than the suite's (found on 6-25, checked on
    # 26-45), healthy sessions in which a few objects moved alike, and noisy ones explained within their noise either
    # way, were held as a 0.3 m shift that the frame error's own inliers alone showed as significant.
    explained, used = set(oi[idx].tolist()), set(ti[idx].tolist())
    against = [int(k) for k in id_idx if int(oi[k]) not in explained and int(ti[k]) not in used]
    idx = np.concatenate([idx, np.asarray(against, dtype=idx.dtype)])
    if samples == 0:
        # No anchor has a history: the noise is what the session's own fit leaves (the t-test pays for that).
        fit = _fit(p[idx], q[idx])
        spread = float(np.median(np.linalg.norm(fit.apply(p[idx]) - q[idx], axis=1))) / CHI3_MEDIAN
        w = np.full(len(idx), 1.0 / max(spread, config.noise_floor_m) ** 2)
    else:
        w = 1.0 / sigma[idx] ** 2
    test = _test(p[idx], q[idx], w, samples, config)
    held = test.shifted or test.rotated
    min_shift, min_yaw = test.detectable_shift_m, test.detectable_yaw_rad
    # The verdict must not rest on one anchor: dropping any single one keeps the same verdict (so the check's
    # sensitivity is that of its weakest such subset). The verdict, not its reading: a yaw about a pivot beside the
    # anchors is mostly a shift at their centroid, and one anchor fewer may show the same frame error as the other.
    for drop in range(len(idx)):
        rest = np.delete(np.arange(len(idx)), drop)
        again = _test(p[idx][rest], q[idx][rest], w[rest], samples, config)
        held = held and (again.shifted or again.rotated)
        min_shift, min_yaw = max(min_shift, again.detectable_shift_m), max(min_yaw, again.detectable_yaw_rad)
    n, rms, shift, yaw = len(idx), test.rms_m, test.shift_m, test.yaw_rad
    tx, ty, tz = in_frame(np.asarray(test.correction.translation_m), up).tolist()
    corr = RigidCorrection(yaw, (tx, ty, tz), up)
    ids = tuple(sorted(anchors[int(ti[k])].track_id for k in idx))
    status = IntegrityStatus.HELD if held else IntegrityStatus.VERIFIED
    reason = ""
    if status == IntegrityStatus.HELD:
        parts = [f"shift {shift:.2f} m"] if test.shifted else []
        parts += [f"yaw {math.degrees(yaw):.1f} deg"] if test.rotated else []
        reason = " and ".join(parts) + f" over {n} anchors"
    return IntegrityCheck(
        status,
        n,
        n_corr,
        len(id_idx),
        residual_m=rms,
        shift_m=shift,
        yaw_deg=math.degrees(yaw),
        detectable_shift_m=min_shift,
        detectable_yaw_deg=math.degrees(min_yaw),
        correction=corr,
        anchor_ids=ids,
        reason=reason,
    )
