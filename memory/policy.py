"""Change detection and the volatility-aware update policy for one session.

Priority-ordered rules per track (the alignment rule, first, is applied by the engine for the whole
session):
  missing evidence  not seen where the session's coverage says it should have been -> DISAPPEAR;
                    not seen where the session did not look -> unobserved, nothing changes (HOLD)
  return            seen again after a DISAPPEAR -> REAPPEAR (OVERWRITE, wherever it is)
  motion            displacement within the volatility-conditioned tolerance -> NONE;
                    beyond it: a volatile track is overwritten (MOVE); a stable one seen a little
                    beyond it becomes MULTI_HYPOTHESIS and waits for the next sessions before a MOVE
                    is committed; far beyond (what noise cannot explain) it is overwritten too

Under MULTI_HYPOTHESIS each session's observation supports the nearest hypothesis (or founds a new
one); unsupported ones decay. A hypothesis is promoted when its confidence beats every other by the
margin Delta in `promotion_sessions` consecutive sessions; its MOVE is dated to the session that first
saw it (`decided_session` records when it was settled). Support for the committed place resolves the
waiting sessions as NONE: the displaced sighting was noise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..config import ChangeConfig, Config
from ..models import Action, Event, EventType, Hypothesis, Observation, Status, Vec3
from . import volatility as vol
from .geometry import Box6, as_vec3, distance, mean_vec3, observed
from .queries import CHI3_MEDIAN
from .state import PendingSession, TrackState


def motion_tolerance_m(
    volatility: float,
    config: ChangeConfig | None = None,
    residuals_m: Sequence[float] = (),
    environment_sigma_m: float | None = None,
) -> float:
    """The volatility-conditioned motion tolerance, learned from the track's own noise.

    A displacement counts as a move beyond k(V) standard deviations of the track's position noise (k from
    `noise_sigmas_static` at V = 0 to `noise_sigmas_volatile` at V = 1: a volatile object needs less evidence).
    The noise is estimated robustly (median) from the track's displacements in sessions judged unchanged
    (`residuals_m`; a move missed once must not widen the band for good), shrunk toward a prior that gives the
    paper's volatility-conditioned band
    (`tolerance_static_m` .. `tolerance_volatile_m`) to a track with no history: a mug placed to 2 cm then moves
    at 0.2 m, a sofa whose centroid wanders by 0.3 m does not."""
    config = config or ChangeConfig()
    v = min(max(volatility, 0.0), 1.0)
    k = (config.noise_sigmas_static + (config.noise_sigmas_volatile - config.noise_sigmas_static) * v) * math.sqrt(3)
    band = config.tolerance_static_m + (config.tolerance_volatile_m - config.tolerance_static_m) * v
    prior_sigma = band / k if environment_sigma_m is None else max(environment_sigma_m, 1e-6)
    n = len(residuals_m)
    if n == 0:
        return max(config.tolerance_floor_m, k * prior_sigma)
    n0 = config.noise_prior_sessions
    # Shrinkage on the log scale: the measured per-axis noise and the prior's, weighted by sessions.
    measured = max(sorted(residuals_m)[(n - 1) // 2], 1e-6) / CHI3_MEDIAN
    sigma = math.exp((n * math.log(measured) + n0 * math.log(prior_sigma)) / (n + n0))
    return max(config.tolerance_floor_m, k * sigma)


def plausible_residuals(
    volatility: float, config: ChangeConfig, residuals_m: Sequence[float], prior_sigma_m: float
) -> list[float]:
    """The residuals that can be noise. One that both the environment's noise for objects of the track's size
    (`prior_sigma_m`) and the rest of the track's history call a move was a move missed while the noise was unknown
    (the paper's band decides a track's first sessions): kept, it would widen the track's band for good."""
    band = motion_tolerance_m(volatility, config, (), prior_sigma_m)
    out = []
    for i, r in enumerate(residuals_m):
        # (the rest of the history is asked only about a displacement beyond the band: the policy's hot path)
        if r > band and r > motion_tolerance_m(
            volatility, config, [*residuals_m[:i], *residuals_m[i + 1 :]], prior_sigma_m
        ):
            continue
        out.append(r)
    return out


def tolerance_m(
    config: Config, volatility: float, residuals_m: Sequence[float], environment_sigma_m: float | None = None
) -> float:
    """The motion tolerance of a track: volatility-conditioned and learned from its noise, or the ablation's
    fixed one. The read side (compare_sessions) answers with it; the write side (`Policy.tolerance`) decides with
    it, refined by the observation's size where the environment's noise by size is known."""
    if not config.use_volatility:
        return config.fixed_motion_threshold_m
    return motion_tolerance_m(volatility, config.change, residuals_m, environment_sigma_m)


@dataclass
class Policy:
    config: Config
    environment: str
    session: int
    events: list[Event] = field(default_factory=list)
    volatility: list[tuple[str, int, float]] = field(default_factory=list)
    actions: dict[str, Action] = field(default_factory=dict)
    environment_sigma_m: float | None = None
    """The environment's typical position noise as of the session's start (the prior of tracks new to it)."""
    size_prior: Callable[[Observation], float | None] | None = None
    """The environment's position noise of objects of an observation's size (None where it cannot tell)."""

    # -- helpers -------------------------------------------------------------------------------

    def tolerance(self, track: TrackState, obs: Observation | None = None) -> float:
        """`tolerance_m`, with the prior of objects of `obs`'s size where the environment knows it; then a missed
        move among the track's first displacements does not count as its noise."""
        prior = self.size_prior(obs) if self.size_prior is not None and obs is not None else None
        if prior is None or not self.config.use_volatility:
            return tolerance_m(self.config, track.volatility, track.residuals_m, self.environment_sigma_m)
        kept = plausible_residuals(track.volatility, self.config.change, track.residuals_m, prior)
        return motion_tolerance_m(track.volatility, self.config.change, kept, prior)

    def _record(
        self,
        track: TrackState,
        session: int,
        etype: EventType,
        observation_id: str | None,
        position: Vec3 | None,
        previous: Vec3 | None,
        details: dict[str, Any] | None = None,
    ) -> None:
        disp = distance(position, previous) if position is not None and previous is not None else None
        self.events.append(
            Event(
                environment=self.environment,
                session=session,
                track_id=track.track_id,
                type=etype,
                observation_id=observation_id,
                position=position,
                previous_position=previous,
                displacement_m=None if disp is None else round(disp, 4),
                decided_session=self.session,
                details=details or {},
            )
        )
        if etype != EventType.NONE:
            track.change_count += 1
        if etype == EventType.MOVE:
            track.move_count += 1
        track.volatility = vol.update(track.volatility, etype, self.config.volatility)
        self.volatility.append((track.track_id, session, track.volatility))

    # -- the three situations a track can be in ----------------------------------------------

    def appear(self, track: TrackState, obs: Observation) -> None:
        self._record(track, self.session, EventType.APPEAR, obs.id, as_vec3(obs.centroid), None)
        self.actions[track.track_id] = Action.OVERWRITE

    def observed(self, track: TrackState, obs: Observation) -> None:
        """The track was re-identified in this session's observation `obs`."""
        here = as_vec3(obs.centroid)
        if track.status == Status.ABSENT:
            previous = track.position
            self._clear(track, here)
            self._record(track, self.session, EventType.REAPPEAR, obs.id, here, previous)
            self.actions[track.track_id] = Action.OVERWRITE
        elif track.multi_hypothesis:
            self._hypothesis_step(track, obs)
        else:
            assert track.position is not None
            d = distance(here, track.position)
            tol = self.tolerance(track, obs)
            if d <= tol:
                previous = track.position
                track.residuals_m = [*track.residuals_m, round(d, 4)][-self.config.change.max_residuals :]
                track.support += 1
                track.position = mean_vec3(track.position, here, 1.0 / track.support)
                self._record(track, self.session, EventType.NONE, obs.id, here, previous)
                self.actions[track.track_id] = Action.OVERWRITE
            elif (
                self.config.use_multi_hypothesis
                and track.volatility < self.config.change.multi_hypothesis_below
                and d <= tol * self.config.change.multi_hypothesis_max_ratio
            ):
                track.hypotheses = [
                    Hypothesis(
                        position=track.position,
                        confidence=1.0,
                        first_session=track.last_seen_session or self.session,
                        last_support_session=track.last_seen_session or self.session,
                    )
                ]
                self._hypothesis_step(track, obs)
            else:
                previous = track.position
                self._clear(track, here)
                self._record(
                    track, self.session, EventType.MOVE, obs.id, here, previous, {"tolerance_m": round(tol, 3)}
                )
                self.actions[track.track_id] = Action.OVERWRITE
        track.status = Status.PRESENT
        track.last_seen_session = self.session

    def missing(self, track: TrackState, boxes: Sequence[Box6] | None, held: bool) -> None:
        """The track matched no observation of this session."""
        if held:
            track.status = Status.HELD
            self.actions[track.track_id] = Action.HOLD
            return
        if track.status == Status.ABSENT:
            return
        where = track.best_position()
        if where is not None and not observed(where, boxes):
            track.status = Status.UNOBSERVED
            self.actions[track.track_id] = Action.HOLD
            return
        if track.multi_hypothesis:
            leader = max(range(len(track.hypotheses)), key=lambda k: track.hypotheses[k].confidence)
            self._settle(track, leader)
        previous = track.position
        self._record(track, self.session, EventType.DISAPPEAR, None, None, previous)
        track.status = Status.ABSENT
        self.actions[track.track_id] = Action.OVERWRITE

    # -- multi-hypothesis --------------------------------------------------------------------

    def _clear(self, track: TrackState, position: Vec3) -> None:
        track.position = position
        track.support = 1
        track.hypotheses = []
        track.pending = []

    def _hypothesis_step(self, track: TrackState, obs: Observation) -> None:
        c = self.config.change
        here = as_vec3(obs.centroid)
        hyps = track.hypotheses
        tol = self.tolerance(track, obs)
        dists = [distance(here, h.position) for h in hyps]
        j = min(range(len(hyps)), key=lambda k: dists[k])
        if dists[j] > tol and len(hyps) > 1:
            # Displaced again, somewhere new: the object is on the move, not a noisy sighting. Commit the
            # latest displaced place (its MOVE dated to its first sighting) and judge this one afresh.
            latest = max(range(1, len(hyps)), key=lambda k: hyps[k].first_session)
            self._settle(track, latest)
            self.observed(track, obs)
            return
        if dists[j] > tol:
            if len(hyps) >= c.max_hypotheses:
                weakest = min(range(1, len(hyps)), key=lambda k: hyps[k].weight)
                hyps.pop(weakest)
                for p in track.pending:
                    p.supported = -1 if p.supported == weakest else p.supported - (p.supported > weakest)
            hyps.append(
                Hypothesis(
                    position=here,
                    confidence=0.0,
                    first_session=self.session,
                    last_support_session=self.session,
                    weight=0.0,
                )
            )
            j = len(hyps) - 1
        for k, h in enumerate(hyps):
            if k == j:
                n = h.weight
                h.weight += 1.0
                h.last_support_session = self.session
                if k != 0:
                    h.position = mean_vec3(h.position, here, 1.0 / max(1.0, n + 1.0)) if n > 0 else here
            else:
                h.weight *= c.hypothesis_decay
        total = sum(h.weight for h in hyps)
        for h in hyps:
            h.confidence = h.weight / total
        track.pending.append(PendingSession(self.session, obs.id, here, j))
        self.actions[track.track_id] = Action.MULTI_HYPOTHESIS

        if j == 0:
            self._settle(track, 0)
            return
        others = max((h.confidence for k, h in enumerate(hyps) if k != j), default=0.0)
        for k, h in enumerate(hyps):
            if k != j:
                h.lead_sessions = 0
        hyps[j].lead_sessions = hyps[j].lead_sessions + 1 if hyps[j].confidence - others >= c.promotion_margin else 0
        if hyps[j].lead_sessions >= c.promotion_sessions:
            self._settle(track, j)
            self.actions[track.track_id] = Action.OVERWRITE
            return
        # Prune hypotheses that lost all support (never the committed one).
        keep = [k for k, h in enumerate(hyps) if k == 0 or h.confidence >= c.hypothesis_min_confidence]
        if len(keep) < len(hyps):
            remap = {old: new for new, old in enumerate(keep)}
            track.hypotheses = [hyps[k] for k in keep]
            for p in track.pending:
                p.supported = remap.get(p.supported, -1)

    def _settle(self, track: TrackState, winner: int) -> None:
        """End MULTI_HYPOTHESIS with `winner` (0 = the committed place) and write the waiting events."""
        hyps = track.hypotheses
        committed = hyps[0].position
        pending = list(track.pending)
        if winner == 0:
            for p in pending:
                noise = {"resolved": "noise"} if p.supported != 0 else {}
                self._record(track, p.session, EventType.NONE, p.observation_id, p.position, committed, noise)
            track.hypotheses, track.pending = [], []
            return
        h = hyps[winner]
        current = committed
        moved = False
        for p in pending:
            if p.supported == winner and not moved:
                self._record(
                    track,
                    p.session,
                    EventType.MOVE,
                    p.observation_id,
                    p.position,
                    committed,
                    {"promoted": True, "tolerance_m": round(self.tolerance(track), 3)},
                )
                current, moved = p.position, True
            else:
                self._record(
                    track,
                    p.session,
                    EventType.NONE,
                    p.observation_id,
                    p.position,
                    current,
                    {} if p.supported == winner else {"resolved": "noise"},
                )
        support = sum(1 for p in pending if p.supported == winner)
        track.position = h.position
        track.support = max(1, support)
        track.hypotheses, track.pending = [], []
