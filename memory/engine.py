"""One session through the reasoning layer: check alignment, calibrate, re-identify, detect changes, update.

`process_session` is pure: it takes the environment's state and returns the new state with everything
that changed (events, observation records, volatility rows, counts). The store commits the outcome in
one transaction, so a session is in memory wholly or not at all.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..config import DEFAULT_CONFIG, Config
from ..models import (
    Action,
    Decision,
    Event,
    EventType,
    IntegrityStatus,
    Observation,
    ObservationRecord,
    SessionFile,
    SessionRecord,
    Status,
)
from . import volatility as vol
from .anchor_noise import footprint, own_noise, size_prior
from .calibration import Calibration, CalibrationSamples
from .frame import vertical_axis
from .geometry import Box6, as_vec3, unit
from .integrity import IntegrityCheck, RigidCorrection, check
from .judge import DeterministicJudge, Judge
from .labels import LabelMatcher, LabelSimilarity, label_key
from .policy import Policy, tolerance_m
from .queries import environment_sigma_m
from .reid import Assignment, AssociationResult, Retriever, associate
from .samples import collect_samples
from .state import EnvironmentState, TrackState
from .vouching import vouches


@dataclass
class SessionOutcome:
    state: EnvironmentState
    record: SessionRecord
    events: list[Event]
    observations: list[ObservationRecord]
    volatility: list[tuple[str, int, float]]
    label_counts: dict[str, int]
    integrity: IntegrityCheck
    actions: dict[str, Action] = field(default_factory=dict)
    changed_tracks: set[str] = field(default_factory=set)
    label_pairs: dict[tuple[str, str], float] = field(default_factory=dict)
    """Label similarities the text model computed for this session (the store caches them)."""

    def counts_by_type(self) -> dict[str, int]:
        return dict(Counter(e.type.value for e in self.events if e.session == self.record.index))


def normalise_embeddings(
    session: SessionFile, embeddings: Sequence[np.ndarray | None] | None
) -> list[np.ndarray | None]:
    """Unit-norm float32 embeddings, from the argument or else from the file's `embedding` fields."""
    out: list[np.ndarray | None] = []
    for i, obs in enumerate(session.observations):
        e = embeddings[i] if embeddings is not None else None
        if e is None and obs.embedding is not None:
            e = np.asarray(obs.embedding, dtype=np.float32)
        out.append(None if e is None else unit(np.asarray(e, dtype=np.float32)))
    return out


def _realigned(
    observations: Sequence[Observation], boxes: Sequence[Box6] | None, correction: RigidCorrection
) -> tuple[list[Observation], list[Box6] | None]:
    """The session's observations (and coverage, as boxes around the corrected corners) in memory's frame."""
    fixed = correction.undo(np.array([o.centroid for o in observations], dtype=np.float64).reshape(-1, 3))
    obs = [o.model_copy(update={"centroid": as_vec3(p)}) for o, p in zip(observations, fixed, strict=True)]
    if boxes is None:
        return obs, None
    out: list[Box6] = []
    for b in boxes:
        corners = np.array([[x, y, z] for x in (b[0], b[3]) for y in (b[1], b[4]) for z in (b[2], b[5])])
        c = correction.undo(corners)
        out.append((*c.min(axis=0).tolist(), *c.max(axis=0).tolist()))
    return obs, out


def process_session(
    state: EnvironmentState,
    session: SessionFile,
    embeddings: Sequence[np.ndarray | None] | None = None,
    *,
    config: Config = DEFAULT_CONFIG,
    judge: Judge | None = None,
    retriever: Retriever | None = None,
    prior: vol.PriorFn | None = None,
    label_similarity: LabelSimilarity | None = None,
) -> SessionOutcome:
    """Run one session (the next in index order) against `state`; `state` itself is not modified.

    `label_similarity` is the text model behind label compatibility (without one, only label keys and the
    specific-form rule of ltmem.memory.labels decide)."""
    idx = session.index
    if idx <= state.last_session:
        raise ValueError(f"session {idx} is not after the last ingested session {state.last_session}")
    new = state.clone()
    embs = normalise_embeddings(session, embeddings)
    dims = {len(e) for e in embs if e is not None}
    if dims:
        new.embedding_dim = new.embedding_dim or dims.pop()
    if not config.reid.use_appearance:
        embs = [None] * len(embs)
    judge = judge or DeterministicJudge(config.reid)
    labels = LabelMatcher(label_similarity, threshold=config.reid.label_threshold, known=new.label_similarities)
    observations: Sequence[Observation] = session.observations
    boxes: Sequence[Box6] | None = session.coverage.boxes if session.coverage is not None else None
    if config.use_reid and new.tracks:
        integrity = check(new, observations, labels, config.alignment, idx)
    else:
        why = "re-identification disabled" if not config.use_reid else "first session of the environment"
        integrity = IntegrityCheck(IntegrityStatus.UNVERIFIABLE, 0, reason=why)
    if integrity.held and config.alignment.realign and integrity.correction is not None:
        observations, boxes = _realigned(observations, boxes, integrity.correction)
        integrity = replace(integrity, status=IntegrityStatus.REALIGNED, reason=integrity.reason + "; corrected")

    # Calibration learns from this session's unambiguous pairs before the others are scored; those pairs
    # themselves are scored by what earlier sessions taught, so that no sample calibrates its own decision.
    samples = new.calibration
    earlier = _fits(samples)
    chosen = [earlier] * len(observations)
    env_sigma = environment_sigma_m(t.residuals_m for t in state.tracks.values())
    if config.use_reid and any(e is not None for e in embs):
        pos, neg, comp = collect_samples(
            new,
            observations,
            embs,
            labels,
            lambda t: tolerance_m(config, t.volatility, t.residuals_m, env_sigma),
            idx,
            config.reid.appearance_rate,
        )
        samples = samples.extended([pos[i] for i in sorted(pos)], neg, comp)
        learned = _fits(samples)
        chosen = [earlier if i in pos else learned for i in range(len(observations))]
    calibrations, across = [c for c, _ in chosen], [a for _, a in chosen]
    assoc = associate(new, idx, observations, embs, config, judge, retriever, labels, calibrations, across)
    labels_seen = Counter(o.label for o in session.observations)
    record = SessionRecord(
        environment=session.environment,
        index=idx,
        id=session.session_id,
        recorded_at=session.session.recorded_at,
        metadata=dict(session.session.metadata),
        held=integrity.held,
        anchor_displacement_m=None if integrity.shift_m is None else round(integrity.shift_m, 4),
        anchors=integrity.anchors,
        integrity=integrity.details(),
        observations=len(session.observations),
        judge_calls=assoc.judge_calls,
        tokens_prompt=assoc.tokens_prompt,
        tokens_completion=assoc.tokens_completion,
    )
    new.last_session = idx
    new.label_similarities = labels.known
    if integrity.held:
        out = _held(new, session, assoc, integrity, record, dict(labels_seen))
        out.label_pairs = dict(labels.added)
        return out
    new.calibration = samples

    by_size = _size_prior(state, assoc.assignments, config.alignment.noise_floor_m)
    policy = Policy(config, session.environment, idx, environment_sigma_m=env_sigma, size_prior=by_size)
    seen: set[str] = set()
    held_tracks: set[str] = set()
    obs_records: list[ObservationRecord] = []
    for a, emb in zip(assoc.assignments, embs, strict=True):
        obs = a.observation
        track_id: str | None = None
        if a.decision == Decision.MATCH and a.track_id is not None:
            track = new.tracks[a.track_id]
            policy.observed(track, obs)
            _blend_appearance(track, emb, config.reid.appearance_rate)
            if "relabelled" in a.evidence and label_key(obs.label) not in track.name_keys():
                track.aliases = (*track.aliases, obs.label)  # its other name from now on
            seen.add(track.track_id)
            track_id = track.track_id
            record.matches += 1
        elif a.decision == Decision.NEW_TRACK:
            asked = prior(obs.label) if prior else None
            v0 = vol.label_prior(obs.label, config.volatility) if asked is None else asked
            track = TrackState(
                track_id=new.new_track_id(),
                label=obs.label,
                created_session=idx,
                v0=v0,
                volatility=v0,
                status=Status.PRESENT,
                position=as_vec3(obs.centroid),
                last_seen_session=idx,
                appearance=emb,
                looks=0 if emb is None else 1,
            )
            new.tracks[track.track_id] = track
            policy.appear(track, obs)
            seen.add(track.track_id)
            track_id = track.track_id
            record.new_tracks += 1
        else:
            if a.held_track_id:
                held_tracks.add(a.held_track_id)
            record.holds += 1
        obs_records.append(_obs_record(session, a, track_id))
    for track in new.tracks.values():
        if track.track_id not in seen:
            policy.missing(track, boxes, track.track_id in held_tracks)
    if not vouches(integrity.details(), config.alignment) and state.last_applied_session:
        new.unverified_sessions = new.unverified_sessions | {idx}
    new.last_applied_session = idx
    changed = {e.track_id for e in policy.events if e.track_id} | set(policy.actions)
    return SessionOutcome(
        state=new,
        record=record,
        events=policy.events,
        observations=obs_records,
        volatility=policy.volatility,
        label_counts=dict(labels_seen),
        integrity=integrity,
        actions=policy.actions,
        changed_tracks=changed,
        label_pairs=dict(labels.added),
    )


def _fits(samples: CalibrationSamples) -> tuple[Calibration, Calibration]:
    """The calibration, and the one against objects of other labels (what relabelling asks)."""
    return samples.fit(), samples.fit_across_labels()


def _size_prior(
    state: EnvironmentState, assignments: Sequence[Assignment], floor: float
) -> Callable[[Observation], float | None]:
    """The environment's noise of objects of an observation's size: the tracks with a history of unchanged sessions
    against the size this session's observations of them measure."""
    up = vertical_axis(np.array([t.position for t in state.tracks.values() if t.position is not None]))
    own, sizes = [], []
    for a in assignments:
        t = state.tracks.get(a.track_id) if a.decision == Decision.MATCH and a.track_id else None
        if t is not None:
            own.append(own_noise(t.residuals_m, floor))
            sizes.append(footprint(a.observation.extent, up))
    prior = size_prior(own, sizes)
    return lambda obs: prior(footprint(obs.extent, up))


def _held(
    new: EnvironmentState,
    session: SessionFile,
    assoc: AssociationResult,
    integrity: IntegrityCheck,
    record: SessionRecord,
    labels: dict[str, int],
) -> SessionOutcome:
    """Session hold: only the alignment failure and the audit of what was seen are recorded."""
    event = Event(
        environment=session.environment,
        session=session.index,
        track_id=None,
        type=EventType.ALIGNMENT_FAILURE,
        decided_session=session.index,
        displacement_m=record.anchor_displacement_m,
        details={**integrity.details(), "anchor_ids": list(integrity.anchor_ids)},
    )
    obs_records = []
    for a in assoc.assignments:
        rec = _obs_record(session, a, None)
        rec.decision = Decision.HOLD
        rec.evidence = {**rec.evidence, "held": "session held by the structural integrity check"}
        obs_records.append(rec)
    return SessionOutcome(new, record, [event], obs_records, [], labels, integrity)


def _obs_record(session: SessionFile, a: Assignment, track_id: str | None) -> ObservationRecord:
    obs = a.observation
    return ObservationRecord(
        environment=session.environment,
        session=session.index,
        observation_id=obs.id,
        label=obs.label,
        centroid=as_vec3(obs.centroid),
        track_id=track_id,
        decision=a.decision,
        score=None if a.score is None else round(a.score, 4),
        evidence={"rule": a.rule, **a.evidence},
        volume=obs.volume,
        confidence=obs.confidence,
    )


def _blend_appearance(track: TrackState, emb: np.ndarray | None, rate: float) -> None:
    if emb is None:
        return
    if track.appearance is None:
        track.appearance, track.looks = emb, 1
    else:
        track.appearance = unit((1.0 - rate) * track.appearance + rate * emb).astype(np.float32)
        track.looks += 1
