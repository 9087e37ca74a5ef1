"""Multi-session alignment: one Sim(3) anchor per session, estimated jointly in a gtsam factor graph.

Each session keeps its local frame; its anchor A_t maps local to world, so a keyframe's world pose is
T_i^t = A_t X_i^t and an object's world position is A_t p. The gauge session (the first by index unless
chosen) is fixed at the identity.

Constraints between sessions i and j are relative similarities T_ij (j-local to i-local, A_j = A_i T_ij):
- static-object correspondences: objects with the same label, a RANSAC over triplets of them with
  Umeyama's closed form (which also gives the scale), refined on the inliers;
- cloud registration: the sessions' fused scene clouds, each normalised by its `unit` (so unknown
  monocular scales start near 1), registered globally with FPFH features and RANSAC (seeded with the
  objects' scale; skipped when the object hypothesis already fits well).
Each hypothesis is refined by point-to-plane ICP, a point-to-point ICP that also estimates scale, and a
robust (Tukey) point-to-plane pass; the better fit wins. A pair is accepted when its fit (the larger of
the fractions of either cloud within reach of the other) reaches `min_fitness`, or
`min_fitness_with_objects` with at least `min_object_inliers` same-label objects agreeing.
Every session is registered to the gauge and to its predecessor, and to further sessions while it has no
accepted pair. Accepted pairs become robust (Huber) BetweenFactorSimilarity3 factors weighted by their
fit; Levenberg-Marquardt optimises the anchors, the pair that disagrees most with the solution is
dropped while it disagrees beyond `prune_residual_m` / `prune_residual_deg`, and a final joint
optimisation adds every keyframe's world pose with odometry factors from the session's own poses.
Per-session residuals (the worst translation and rotation disagreement of its pairs) are reported. A
session with no accepted path to the gauge is `unregistered`; one whose pairs disagree beyond
`max_residual_m` / `max_residual_deg` is `inconsistent`: both are flagged, never silently accepted, and
keep an anchor only as a best guess (its best rejected registration, else the identity).
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .geometry import (
    apply,
    compose,
    from_gtsam,
    inverse,
    make_sim3,
    rotation_angle_deg,
    scale_of,
    to_gtsam,
    umeyama,
)
from .lift import LiftedSession

log = logging.getLogger(__name__)

__all__ = ["AlignConfig", "AlignmentResult", "PairResult", "SessionAlignment", "align_sessions", "register_pair"]


MIN_CLOUD_POINTS = 50
"""Sessions whose scene cloud has fewer points (after voxelisation) cannot be registered."""


@dataclass(frozen=True)
class AlignConfig:
    """Alignment parameters; distances in nominal metres (local units divided by the session's unit)."""

    voxel_m: float = 0.08
    """Voxel of the clouds used for ICP."""
    fpfh_voxel_m: float = 0.16
    """Voxel of the coarser clouds used for FPFH features and RANSAC."""
    skip_fpfh_fitness: float = 0.8
    """When the object hypothesis already refines to this fitness, FPFH registration is skipped."""
    fpfh_radius_voxels: float = 5.0
    normal_radius_voxels: float = 2.5
    ransac_iterations: int = 60000
    ransac_confidence: float = 0.999
    icp_distance_voxels: float = 1.5
    min_fitness: float = 0.75
    """Fit (the larger of the fractions of source and target clouds within `icp_distance_voxels` of the
    other after refinement) that accepts a pair on geometry alone ..."""
    min_fitness_with_objects: float = 0.45
    """... or this fit when at least `min_object_inliers` same-label objects also agree."""
    max_rmse_voxels: float = 0.9
    object_inlier_m: float = 0.35
    """An object correspondence is an inlier when its centroids agree within this distance."""
    min_object_inliers: int = 3
    max_residual_m: float = 0.05
    """A session whose factor residual exceeds this (or `max_residual_deg`) is `inconsistent`."""
    max_residual_deg: float = 2.0
    prune_residual_m: float = 0.15
    """After optimisation, the worst pair beyond this (or `prune_residual_deg`) is dropped and the graph
    re-optimised, until every remaining pair agrees."""
    prune_residual_deg: float = 5.0
    huber_k: float = 1.345
    odometry_sigma: float = 0.01
    """Sigma (rad, local units, log-scale) of the odometry factors between consecutive keyframes."""
    seed: int = 0


@dataclass
class PairResult:
    """Registration of session `source` into session `target`'s local frame."""

    target: int
    source: int
    transform: np.ndarray
    """4 x 4 similarity: source-local to target-local."""
    fitness: float
    rmse: float
    method: str
    object_inliers: int
    accepted: bool
    reason: str = ""
    seconds: float = 0.0

    def summary(self) -> dict[str, Any]:
        return {
            "target": self.target,
            "source": self.source,
            "fitness": round(self.fitness, 4),
            "rmse_m": round(self.rmse, 4),
            "method": self.method,
            "object_inliers": self.object_inliers,
            "accepted": self.accepted,
            "reason": self.reason,
            "seconds": round(self.seconds, 3),
        }


@dataclass
class SessionAlignment:
    index: int
    world_from_local: np.ndarray
    status: str
    """gauge | registered | inconsistent | unregistered"""
    residual_m: float = 0.0
    residual_deg: float = 0.0
    scale: float = 1.0
    edges: int = 0
    odometry_residual_m: float = 0.0
    """Largest distance between an optimised keyframe pose and A_t X_i (0 when odometry agrees)."""
    keyframes_world: np.ndarray | None = field(default=None, repr=False)
    """K x 4 x 4 optimised world poses of the session's keyframes (None when unregistered)."""

    @property
    def flagged(self) -> bool:
        return self.status in ("inconsistent", "unregistered")

    def summary(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "flagged": self.flagged,
            "residual_m": round(self.residual_m, 4),
            "residual_deg": round(self.residual_deg, 3),
            "scale": round(self.scale, 5),
            "edges": self.edges,
            "odometry_residual_m": round(self.odometry_residual_m, 5),
            "world_from_local": [[round(float(v), 7) for v in row] for row in self.world_from_local],
        }


@dataclass
class AlignmentResult:
    sessions: dict[int, SessionAlignment]
    pairs: list[PairResult] = field(default_factory=list)
    gauge: int = 0
    seconds: float = 0.0

    def report(self) -> dict[str, Any]:
        return {
            "format": "ltmem.alignment-report/v1",
            "gauge": self.gauge,
            "seconds": round(self.seconds, 3),
            "sessions": {str(k): v.summary() for k, v in sorted(self.sessions.items())},
            "pairs": [p.summary() for p in self.pairs],
        }


@dataclass
class _Geom:
    """A session prepared for registration: normalised cloud, features, object centroids."""

    index: int
    unit: float
    cloud: Any
    labels: list[str]
    centroids: np.ndarray
    """Object centroids (mean of points), normalised local frame."""
    cfg: AlignConfig
    _coarse_cloud: Any = None
    _coarse: tuple[Any, Any] | None = None

    def coarse_cloud(self) -> Any:
        """The cloud at `fpfh_voxel_m`, with normals, computed on first use."""
        if self._coarse_cloud is None:
            import open3d as o3d

            v = self.cfg.fpfh_voxel_m
            pcd = self.cloud.voxel_down_sample(v)
            pcd.estimate_normals(
                o3d.geometry.KDTreeSearchParamHybrid(radius=v * self.cfg.normal_radius_voxels, max_nn=30)
            )
            self._coarse_cloud = pcd
        return self._coarse_cloud

    def coarse(self) -> tuple[Any, Any]:
        """The coarse cloud and its FPFH features, computed on first use."""
        if self._coarse is None:
            import open3d as o3d

            reg: Any = o3d.pipelines.registration
            pcd = self.coarse_cloud()
            v = self.cfg.fpfh_voxel_m
            param = o3d.geometry.KDTreeSearchParamHybrid(radius=v * self.cfg.fpfh_radius_voxels, max_nn=100)
            self._coarse = (pcd, reg.compute_fpfh_feature(pcd, param))
        return self._coarse


def _prepare(lifted: LiftedSession, cfg: AlignConfig) -> _Geom:
    import open3d as o3d

    pts = lifted.scene_points.astype(np.float64) / lifted.unit
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd = pcd.voxel_down_sample(cfg.voxel_m)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=cfg.voxel_m * cfg.normal_radius_voxels, max_nn=30))
    cents = np.array([o.points_local.mean(0) / lifted.unit for o in lifted.objects]).reshape(-1, 3)
    return _Geom(lifted.recording.index, lifted.unit, pcd, [o.label for o in lifted.objects], cents, cfg)


def _object_hypothesis(src: _Geom, dst: _Geom, cfg: AlignConfig, rng: np.random.Generator) -> tuple[np.ndarray, int]:
    pairs = [(a, b) for a, la in enumerate(src.labels) for b, lb in enumerate(dst.labels) if la == lb]
    if len(pairs) < 3:
        return np.eye(4), 0
    s_pts = src.centroids[[a for a, _ in pairs]]
    d_pts = dst.centroids[[b for _, b in pairs]]
    best: tuple[int, float, np.ndarray] = (0, math.inf, np.eye(4))
    combos = list(itertools.combinations(range(len(pairs)), 3))
    if len(combos) > 400:
        combos = [tuple(rng.choice(len(pairs), 3, replace=False)) for _ in range(400)]
    for combo in combos:
        idx = list(combo)
        if len({pairs[i][0] for i in idx}) < 3 or len({pairs[i][1] for i in idx}) < 3:
            continue
        tri = s_pts[idx]
        if np.linalg.norm(np.cross(tri[1] - tri[0], tri[2] - tri[0])) < 0.05:
            continue  # nearly collinear: rotation about the line is unconstrained
        t = umeyama(s_pts[idx], d_pts[idx])
        if not 0.2 < scale_of(t) < 5.0:
            continue
        err = np.linalg.norm(apply(t, s_pts) - d_pts, axis=1)
        inl = int((err < cfg.object_inlier_m).sum())
        cost = float(np.minimum(err, cfg.object_inlier_m).sum())
        if inl > best[0] or (inl == best[0] and cost < best[1]):
            best = (inl, cost, t)
    n, _, t = best
    if n >= 3:
        err = np.linalg.norm(apply(t, s_pts) - d_pts, axis=1)
        keep = err < cfg.object_inlier_m
        if keep.sum() >= 3:
            t = umeyama(s_pts[keep], d_pts[keep])
    return t, n


def _count_object_inliers(src: _Geom, dst: _Geom, t: np.ndarray, cfg: AlignConfig) -> int:
    if not len(src.centroids) or not len(dst.centroids):
        return 0
    moved = apply(t, src.centroids)
    n = 0
    for a, la in enumerate(src.labels):
        d = [np.linalg.norm(moved[a] - dst.centroids[b]) for b, lb in enumerate(dst.labels) if lb == la]
        if d and min(d) < cfg.object_inlier_m:
            n += 1
    return n


def _refine(src: _Geom, dst: _Geom, init: np.ndarray, cfg: AlignConfig) -> tuple[np.ndarray, float, float]:
    import open3d as o3d

    reg = o3d.pipelines.registration
    dist = cfg.voxel_m * cfg.icp_distance_voxels
    crit = reg.ICPConvergenceCriteria(max_iteration=40)
    # point-to-plane ICP is rigid; apply the current scale to the source first. The first, wide pass runs
    # on the coarse clouds.
    s0 = scale_of(init)
    scaled = o3d.geometry.PointCloud(src.coarse_cloud())
    scaled.scale(s0, center=np.zeros(3))
    rigid0 = init.copy()
    rigid0[:3, :3] /= s0
    coarse_dist = max(dist * 2, cfg.fpfh_voxel_m * 1.5)
    r1 = reg.registration_icp(
        scaled, dst.coarse_cloud(), coarse_dist, rigid0, reg.TransformationEstimationPointToPlane(), crit
    )
    t1 = compose(np.asarray(r1.transformation), make_sim3(scale=s0))
    r2 = reg.registration_icp(
        src.cloud, dst.cloud, dist, t1, reg.TransformationEstimationPointToPoint(with_scaling=True), crit
    )
    t2 = np.asarray(r2.transformation)
    if not 0.2 < scale_of(t2) < 5.0:
        t2 = t1
    # final rigid point-to-plane pass at the estimated scale, robust to the points of moved objects
    s2 = scale_of(t2)
    scaled = o3d.geometry.PointCloud(src.cloud)
    scaled.scale(s2, center=np.zeros(3))
    rigid2 = t2.copy()
    rigid2[:3, :3] /= s2
    loss = reg.TukeyLoss(k=cfg.voxel_m)
    r3 = reg.registration_icp(scaled, dst.cloud, dist, rigid2, reg.TransformationEstimationPointToPlane(loss), crit)
    t2 = compose(np.asarray(r3.transformation), make_sim3(scale=s2))
    ev = reg.evaluate_registration(src.cloud, dst.cloud, dist, t2)
    back = reg.evaluate_registration(dst.cloud, src.cloud, dist * scale_of(t2) ** -1, inverse(t2))
    return t2, max(float(ev.fitness), float(back.fitness)), float(ev.inlier_rmse)


def _fpfh_hypothesis(src: _Geom, dst: _Geom, init_scale: float, cfg: AlignConfig) -> np.ndarray:
    import open3d as o3d

    reg = o3d.pipelines.registration
    src_cloud, src_fpfh = src.coarse()
    dst_cloud, dst_fpfh = dst.coarse()
    if abs(init_scale - 1.0) > 1e-6:
        # rescaled copy; FPFH descriptors are ratios of angles, stable under mild rescaling
        src_cloud = o3d.geometry.PointCloud(src_cloud)
        src_cloud.scale(init_scale, center=np.zeros(3))
    dist = cfg.fpfh_voxel_m * 1.5
    o3d.utility.random.seed(cfg.seed)
    res = reg.registration_ransac_based_on_feature_matching(
        src_cloud,
        dst_cloud,
        src_fpfh,
        dst_fpfh,
        True,
        dist,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(dist)],
        reg.RANSACConvergenceCriteria(cfg.ransac_iterations, cfg.ransac_confidence),
    )
    return compose(np.asarray(res.transformation), make_sim3(scale=init_scale))


def _register_geoms(src: _Geom, dst: _Geom, cfg: AlignConfig) -> PairResult:
    start = time.perf_counter()
    rng = np.random.default_rng(cfg.seed + 1000 * src.index + dst.index)
    candidates: list[tuple[float, float, str, np.ndarray]] = []
    t_obj, n_obj = _object_hypothesis(src, dst, cfg, rng)
    if n_obj >= cfg.min_object_inliers:
        t, fit, rmse = _refine(src, dst, t_obj, cfg)
        candidates.append((fit, -rmse, "objects", t))
    if not candidates or candidates[0][0] < cfg.skip_fpfh_fitness:
        init_scale = scale_of(t_obj) if n_obj >= cfg.min_object_inliers else 1.0
        t, fit, rmse = _refine(src, dst, _fpfh_hypothesis(src, dst, init_scale, cfg), cfg)
        candidates.append((fit, -rmse, "fpfh", t))
    fit, neg_rmse, method, t = max(candidates, key=lambda c: (c[0], c[1]))
    rmse = -neg_rmse
    inl = _count_object_inliers(src, dst, t, cfg)
    reasons = []
    if fit < cfg.min_fitness and not (fit >= cfg.min_fitness_with_objects and inl >= cfg.min_object_inliers):
        need = f"{cfg.min_fitness} (or {cfg.min_fitness_with_objects} with {cfg.min_object_inliers} objects agreeing)"
        reasons.append(f"fitness {fit:.2f} < {need}, {inl} objects agree")
    if rmse > cfg.max_rmse_voxels * cfg.voxel_m:
        reasons.append(f"rmse {rmse:.3f} m too large")
    if not 0.2 < scale_of(t) < 5.0:
        reasons.append(f"implausible scale {scale_of(t):.3f}")
    # back to the sessions' own local units: T_ij = U_i T_n U_j^-1
    real = compose(make_sim3(scale=dst.unit), t, make_sim3(scale=1.0 / src.unit))
    return PairResult(
        target=dst.index,
        source=src.index,
        transform=real,
        fitness=fit,
        rmse=rmse,
        method=method,
        object_inliers=inl,
        accepted=not reasons,
        reason="; ".join(reasons),
        seconds=time.perf_counter() - start,
    )


def register_pair(target: LiftedSession, source: LiftedSession, config: AlignConfig | None = None) -> PairResult:
    """Register `source` into `target`'s local frame (clouds and objects)."""
    cfg = config or AlignConfig()
    return _register_geoms(_prepare(source, cfg), _prepare(target, cfg), cfg)


def _optimise(
    indices: list[int],
    gauge: int,
    pairs: list[PairResult],
    initial: dict[int, np.ndarray],
    cfg: AlignConfig,
    keyframes: dict[int, np.ndarray] | None = None,
) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """Joint optimisation of anchors A_t and keyframe world poses T_i^t. Factors: a prior fixing the
    gauge anchor; robust between-factors A_i^-1 A_j = T_ij from accepted pairs; per session, A_t^-1 T_0^t =
    X_0^t (the first keyframe) and odometry (T_i^t)^-1 T_i+1^t = (X_i^t)^-1 X_i+1^t from the local poses."""
    import gtsam

    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    key = {idx: gtsam.symbol("a", k) for k, idx in enumerate(indices)}
    graph.add(gtsam.PriorFactorSimilarity3(key[gauge], to_gtsam(np.eye(4)), gtsam.noiseModel.Isotropic.Sigma(7, 1e-6)))
    huber = gtsam.noiseModel.mEstimator.Huber.Create(cfg.huber_k)
    for p in pairs:
        if not p.accepted or p.target not in initial or p.source not in initial:
            continue
        # sigmas grow as the fit gets worse: (rotation rad x3, translation x3, log-scale)
        q = max(p.fitness, 0.05)
        sig_t = max(p.rmse, 0.005) / q
        sig_r = sig_t / 3.0
        base = gtsam.noiseModel.Diagonal.Sigmas(np.array([sig_r] * 3 + [sig_t] * 3 + [sig_t / 2]))
        noise = gtsam.noiseModel.Robust.Create(huber, base)
        graph.add(gtsam.BetweenFactorSimilarity3(key[p.target], key[p.source], to_gtsam(p.transform), noise))
    for idx in indices:
        if idx in initial:
            values.insert(key[idx], to_gtsam(initial[idx]))
    kf_keys: dict[int, list[int]] = {}
    for k, idx in enumerate(indices):
        poses = (keyframes or {}).get(idx)
        if idx not in initial or poses is None or not len(poses):
            continue
        ks = [gtsam.symbol(chr(ord("A") + k // 1000 % 26), 1000 * (k % 1000) + i) for i in range(len(poses))]
        kf_keys[idx] = ks
        link = gtsam.noiseModel.Isotropic.Sigma(7, cfg.odometry_sigma / 10)
        odo = gtsam.noiseModel.Isotropic.Sigma(7, cfg.odometry_sigma)
        graph.add(gtsam.BetweenFactorSimilarity3(key[idx], ks[0], to_gtsam(poses[0]), link))
        for i in range(len(poses)):
            values.insert(ks[i], to_gtsam(initial[idx] @ poses[i]))
            if i:
                rel = inverse(poses[i - 1]) @ poses[i]
                graph.add(gtsam.BetweenFactorSimilarity3(ks[i - 1], ks[i], to_gtsam(rel), odo))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(100)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    anchors = {idx: from_gtsam(result.atSimilarity3(key[idx])) for idx in indices if idx in initial}
    world = {idx: np.stack([from_gtsam(result.atSimilarity3(k)) for k in ks]) for idx, ks in kf_keys.items()}
    return anchors, world


def align_sessions(
    sessions: list[LiftedSession],
    *,
    config: AlignConfig | None = None,
    gauge: int | None = None,
    progress: Any = None,
) -> AlignmentResult:
    """Anchors for all sessions (by recording index); `progress(n)` is called per registration."""
    cfg = config or AlignConfig()
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    start = time.perf_counter()
    by_index = {s.recording.index: s for s in sessions}
    if len(by_index) != len(sessions):
        raise ValueError("two recordings share a session index")
    indices = sorted(by_index)
    gauge = indices[0] if gauge is None else gauge
    if gauge not in by_index:
        raise ValueError(f"gauge session {gauge} is not among the recordings")
    geoms = {i: _prepare(by_index[i], cfg) for i in indices}
    pairs: list[PairResult] = []
    done: set[tuple[int, int]] = set()

    def reg(target: int, source: int) -> PairResult:
        done.add((min(target, source), max(target, source)))
        few = [i for i in (source, target) if len(geoms[i].cloud.points) < MIN_CLOUD_POINTS]
        if few:
            p = PairResult(target, source, np.eye(4), 0.0, 0.0, "none", 0, False, f"too few points in session {few[0]}")
        else:
            p = _register_geoms(geoms[source], geoms[target], cfg)
        pairs.append(p)
        if progress is not None:
            progress(1)
        log.debug("register %s -> %s: %s", source, target, p.summary())
        return p

    order = [gauge] + [i for i in indices if i != gauge]
    for pos, idx in enumerate(order[1:], start=1):
        prev = order[pos - 1]
        ok = reg(gauge, idx).accepted
        if prev != gauge:
            ok = reg(prev, idx).accepted or ok
        if not ok:
            for other in order[:pos][::-1]:
                if (min(other, idx), max(other, idx)) not in done and reg(other, idx).accepted:
                    break

    optimised, residuals = _solve(indices, gauge, pairs, geoms, cfg)
    # final joint optimisation with the keyframes and their odometry
    keyframes = {i: by_index[i].recording.poses for i in indices}
    optimised, keyframes_world = _optimise(indices, gauge, pairs, optimised, cfg, keyframes)
    accepted = [p for p in pairs if p.accepted]
    out: dict[int, SessionAlignment] = {}
    for idx in indices:
        if idx not in optimised:
            # best guess for a flagged session: its best rejected registration to a placed session, else identity
            cands = [p for p in pairs if p.source == idx and p.target in optimised]
            guess = np.eye(4)
            if cands:
                bestp = max(cands, key=lambda p: p.fitness)
                guess = optimised[bestp.target] @ bestp.transform
            out[idx] = SessionAlignment(idx, guess, "unregistered", scale=scale_of(guess))
            continue
        mine = [residuals[id(p)] for p in accepted if idx in (p.target, p.source) and id(p) in residuals]
        res_m = max((r[0] for r in mine), default=0.0)
        res_deg = max((r[1] for r in mine), default=0.0)
        status = "gauge" if idx == gauge else "registered"
        if idx != gauge and (res_m > cfg.max_residual_m or res_deg > cfg.max_residual_deg):
            status = "inconsistent"
        kw = keyframes_world[idx]
        odo = float(np.max(np.linalg.norm(kw[:, :3, 3] - (optimised[idx] @ keyframes[idx])[:, :3, 3], axis=1)))
        out[idx] = SessionAlignment(
            idx, optimised[idx], status, res_m, res_deg, scale_of(optimised[idx]), len(mine), odo, kw
        )
    return AlignmentResult(sessions=out, pairs=pairs, gauge=gauge, seconds=time.perf_counter() - start)


def _initial(gauge: int, pairs: list[PairResult]) -> dict[int, np.ndarray]:
    """Initial anchors along the best-supported spanning tree from the gauge (Prim's order: at each step the
    accepted pair with the most same-label objects agreeing, then the best fit, that reaches a new session).
    Starting from a pair the clouds alone support (a symmetric room fits as well the wrong way round), the
    optimiser settles on that solution and the well-supported pairs look like the outliers."""
    initial: dict[int, np.ndarray] = {gauge: np.eye(4)}
    accepted = sorted((p for p in pairs if p.accepted), key=lambda p: (-p.object_inliers, -p.fitness))
    while True:
        step = next((p for p in accepted if (p.target in initial) != (p.source in initial)), None)
        if step is None:
            return initial
        if step.target in initial:
            initial[step.source] = initial[step.target] @ step.transform
        else:
            initial[step.target] = initial[step.source] @ inverse(step.transform)


def _edge_residual(p: PairResult, anchors: dict[int, np.ndarray], geoms: dict[int, _Geom]) -> tuple[float, float]:
    """How far the optimised anchors disagree with one pair: world metres at the source cloud's centre, and
    degrees."""
    rel = inverse(anchors[p.target]) @ anchors[p.source]
    err = inverse(p.transform) @ rel
    centre = np.asarray(geoms[p.source].cloud.get_center()) * geoms[p.source].unit
    d = np.linalg.norm(
        apply(anchors[p.target] @ rel, centre[None]) - apply(anchors[p.target] @ p.transform, centre[None])
    )
    return float(d), rotation_angle_deg(err[:3, :3] / scale_of(err))


def _solve(
    indices: list[int], gauge: int, pairs: list[PairResult], geoms: dict[int, _Geom], cfg: AlignConfig
) -> tuple[dict[int, np.ndarray], dict[int, tuple[float, float]]]:
    """Optimise; drop the worst disagreeing pair and re-optimise until all remaining pairs agree."""
    while True:
        initial = _initial(gauge, pairs)
        anchors = _optimise(indices, gauge, pairs, initial, cfg)[0] if len(initial) > 1 else dict(initial)
        residuals = {
            id(p): _edge_residual(p, anchors, geoms)
            for p in pairs
            if p.accepted and p.target in anchors and p.source in anchors
        }
        worst = max(
            (p for p in pairs if id(p) in residuals),
            key=lambda p: residuals[id(p)][0] / cfg.prune_residual_m + residuals[id(p)][1] / cfg.prune_residual_deg,
            default=None,
        )
        if worst is None:
            return anchors, residuals
        r_m, r_deg = residuals[id(worst)]
        if r_m <= cfg.prune_residual_m and r_deg <= cfg.prune_residual_deg:
            return anchors, residuals
        worst.accepted = False
        worst.reason = f"disagrees with the other pairs by {r_m:.2f} m, {r_deg:.1f} deg"
