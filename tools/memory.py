"""The query side's view of a store: per-environment snapshots (cached until a session lands) and object
resolution (exact id, unique label, then the labels compatible with it as re-identification decides).

`Memory` reads through the store's read API only (`StoreReader`); it never writes.
"""

from __future__ import annotations

import difflib
import json
import logging
import operator
import re
import threading
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..config import DEFAULT_CONFIG, Config
from ..errors import AmbiguousError, InputError, NotFoundError
from ..memory import queries as q
from ..memory.labels import LabelMatcher, related_by_words
from ..models import EventType, SessionRecord
from .embedding import TextEmbedder, get_embedder

log = logging.getLogger(__name__)

SEMANTIC_MIN_SCORE = 0.55
"""Below this cosine similarity the anchor of a description ("the mug near the sofa") names no label."""
FIND_MIN_SCORE = 0.45
"""find_objects leaves out tracks whose label is less similar than this to the description."""
NEAR_SCALE_M = 3.0
""""X near Y": X's score is halved at infinite distance from Y, and falls off with this length scale."""
MAX_LISTED = 25
"""How many labels or candidates an error message lists."""


class StoreReader(Protocol):
    """The store's read API that the query side uses (ltmem.store.sqlite.SqliteStore)."""

    def environments(self) -> list[str]: ...
    def resolve_environment(self, name: str | None) -> str: ...
    def sessions(self, environment: str) -> list[SessionRecord]: ...
    def tracks(self, environment: str) -> list[Any]: ...
    def events(
        self,
        environment: str,
        *,
        track_id: str | None = None,
        types: Sequence[EventType] | None = None,
        session_from: int | None = None,
        session_to: int | None = None,
        after_id: int | None = None,
        limit: int | None = None,
        newest_first: bool = False,
    ) -> list[Any]: ...
    def label_counts(self, environment: str) -> dict[int, dict[str, int]]: ...
    def config(self, environment: str) -> Config | None: ...


@dataclass
class Snapshot:
    """One environment's sessions and Live/Meta track state, as of the last ingested session."""

    environment: str
    signature: tuple[Any, ...]
    sessions: list[SessionRecord]
    tracks: list[Any]
    by_id: dict[str, Any]
    by_key: dict[str, list[Any]]
    """Tracks per label key (normalised, singular, without spaces)."""
    labels: list[str]
    """Distinct labels, in first-seen order."""
    config: Config = DEFAULT_CONFIG
    """The configuration the environment was built with: answers use its thresholds (an ablation's own)."""
    _label_matrix: np.ndarray | None = field(default=None, repr=False)
    _counts: dict[int, dict[str, int]] | None = field(default=None, repr=False)
    _event_counts: dict[str, int] | None = field(default=None, repr=False)
    _arrays: tuple[np.ndarray, np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    _rankings: dict[tuple[str, bool], list[Any]] = field(default_factory=dict, repr=False)
    _noise: tuple[float | None] | None = field(default=None, repr=False)

    def environment_sigma_m(self) -> float | None:
        """The environment's typical position noise (the motion tolerance's prior), computed once per snapshot."""
        if self._noise is None:
            self._noise = (q.environment_sigma_m(t.residuals_m for t in self.tracks),)
        return self._noise[0]

    _summary: dict[str, Any] | None = field(default=None, repr=False)

    @property
    def session_indices(self) -> list[int]:
        return [s.index for s in self.sessions]

    @property
    def last_session(self) -> int | None:
        return self.sessions[-1].index if self.sessions else None


class Memory:
    """Read-only queries over a store, with snapshots cached per environment."""

    def __init__(
        self,
        store: StoreReader,
        *,
        config: Config | None = None,
        embedder: Callable[[], TextEmbedder] = get_embedder,
    ) -> None:
        """`config` overrides the configuration each environment was built with (persisted in the memory)."""
        self.store = store
        self.config = config
        self._embedder_factory = embedder
        self._snapshots: dict[str, Snapshot] = {}
        self._lock = threading.Lock()
        self._labels: LabelMatcher | None = None
        self._signed: dict[str, tuple[list[SessionRecord], tuple[Any, ...]]] = {}

    # -- environments and snapshots -------------------------------------------------------------

    def environment(self, name: str | None) -> str:
        return self.store.resolve_environment(name)

    def snapshot(self, environment: str | None) -> Snapshot:
        env = self.environment(environment)
        signature = self._signature(env, self.store.sessions(env))
        snap = self._snapshots.get(env)
        if snap is not None and snap.signature == signature:
            return snap
        with self._read_transaction():
            # sessions and tracks from one committed state, even while another process ingests
            sessions = sorted(self.store.sessions(env), key=lambda s: s.index)
            signature = _signature(sessions)
            tracks = sorted(self.store.tracks(env), key=lambda t: t.track_id)
            # Meta counts in the same read transaction, so they never run ahead of the sessions above.
            counts = self.store.label_counts(env)
            event_counts = self._count_events(env)
            config = self.config or self.store.config(env) or DEFAULT_CONFIG
        by_key: dict[str, list[Any]] = {}
        labels: dict[str, None] = {}
        for t in tracks:
            names = (t.label, *t.aliases)  # a track answers to the other names it was re-identified under
            for key in dict.fromkeys(q.label_key(n) for n in names):
                by_key.setdefault(key, []).append(t)
            for name in names:
                labels.setdefault(name, None)
        snap = Snapshot(env, signature, sessions, tracks, {t.track_id: t for t in tracks}, by_key, list(labels), config)
        snap._counts, snap._event_counts = counts, event_counts
        with self._lock:
            self._snapshots[env] = snap
        return snap

    def _signature(self, env: str, sessions: list[SessionRecord]) -> tuple[Any, ...]:
        """`_signature(sessions)`, reused while the store hands back the very same records (a read-only SQLite
        store reuses them until another connection commits): computing it was a third of a small call's time."""
        held = self._signed.get(env)
        if held is not None and len(held[0]) == len(sessions) and all(map(operator.is_, held[0], sessions)):
            return held[1]
        signature = _signature(sessions)
        self._signed[env] = (sessions, signature)  # holding the records keeps their identities from being reused
        return signature

    def _read_transaction(self) -> AbstractContextManager[Any]:
        begin = getattr(self.store, "snapshot", None)
        return begin() if callable(begin) else nullcontext()

    def label_counts(self, snap: Snapshot) -> dict[int, dict[str, int]]:
        if snap._counts is None:
            snap._counts = self.store.label_counts(snap.environment)
        return snap._counts

    def event_counts(self, snap: Snapshot) -> dict[str, int]:
        if snap._event_counts is None:
            snap._event_counts = self._count_events(snap.environment)
        return snap._event_counts

    def _count_events(self, env: str) -> dict[str, int]:
        counter = getattr(self.store, "event_counts", None)
        if callable(counter):
            counts = {str(k): int(v) for k, v in counter(env).items()}
        else:
            counts = {}
            for e in self.store.events(env):
                counts[str(e.type)] = counts.get(str(e.type), 0) + 1
        return dict(sorted(counts.items()))

    def embedder(self) -> TextEmbedder:
        return self._embedder_factory()

    def labels(self) -> LabelMatcher:
        """Label compatibility as the write side decides it, with the shipped text model (cached per memory)."""
        if self._labels is None:
            emb = self.embedder()
            self._labels = LabelMatcher(
                lambda a, b: emb.encode(list(a)) @ emb.encode(list(b)).T,
                threshold=(self.config or DEFAULT_CONFIG).reid.label_threshold,
            )
        return self._labels

    def label_similarity(self, snap: Snapshot, text: str) -> np.ndarray:
        """Cosine similarity of `text` to each of `snap.labels`."""
        emb = self.embedder()
        if snap._label_matrix is None:
            snap._label_matrix = emb.encode([q.normalise(lab) or lab for lab in snap.labels])
        if not snap.labels:
            return np.zeros(0, dtype=np.float32)
        return snap._label_matrix @ emb.one(q.normalise(text) or text)  # type: ignore[no-any-return]

    # -- sessions ------------------------------------------------------------------------------

    def check_session(self, snap: Snapshot, session: int, what: str = "session") -> int:
        known = snap.session_indices
        if session not in set(known):
            span = f"{known[0]}..{known[-1]}" if known else "none"
            raise NotFoundError(
                f"{what} {session} is not in environment '{snap.environment}' (sessions: {span}, {len(known)} in all)"
            )
        return session

    # -- objects -------------------------------------------------------------------------------

    def resolve(self, snap: Snapshot, reference: str) -> Any:
        """The one track a reference names: exact track id, then unique label, then a compatible label."""
        tracks = self.candidates(snap, reference)
        if len(tracks) == 1:
            return tracks[0]
        raise self._ambiguous(snap, reference, tracks)

    def candidates(self, snap: Snapshot, reference: str) -> list[Any]:
        """Every track a reference may name (one for a track id or a unique label; several when a label or
        description fits several equally), by track id; NotFoundError when none does.

        A memory built without re-identification (`use_reid` off in its configuration) keeps one track per
        sighting, so it answers a label as that method would: with the label's latest sighting."""
        found = self._matching(snap, reference)
        if len(found) > 1 and not snap.config.use_reid:  # a track id always names one
            return [max(found, key=lambda t: (t.last_seen_session or 0, t.created_session, t.track_id))]
        return found

    def _matching(self, snap: Snapshot, reference: str) -> list[Any]:
        ref = reference.strip()
        if not ref:
            raise InputError("object must not be empty", field="object")
        track = snap.by_id.get(ref) or snap.by_id.get(ref.upper())
        if track is not None:
            return [track]
        if not snap.tracks:
            raise NotFoundError(f"environment '{snap.environment}' has no objects yet")
        exact = snap.by_key.get(q.label_key(ref))
        if exact:
            return list(exact)
        # The labels re-identification would take for this one (ltmem.memory.labels: "couch" for a sofa).
        matcher = self.labels()
        fits = [lab for lab in snap.labels if matcher.compatible(ref, lab)]
        # labels the words alone relate to it come first: "white chair" names "white chair near trashbin", not the
        # "white desk" whose text cosine, lifted by the shared colour word, passes the synonym threshold
        fits = [lab for lab in fits if related_by_words(ref, lab)] or fits
        compatible = [t for lab in fits for t in snap.by_key[q.label_key(lab)]]
        if compatible:
            return sorted(compatible, key=lambda t: t.track_id)
        # No label is compatible: a "sofa" is not the chairs of a room without one, however close the words (0.61)
        raise self.unknown(snap, reference)

    def check_label(self, snap: Snapshot, label: str) -> None:
        """A label filter must name a label the environment holds: a typo is the same not-found error as an
        unknown object, never an empty result."""
        key = q.label_key(label)
        counted = (lab for per in self.label_counts(snap).values() for lab in per)
        if key in snap.by_key or any(q.label_key(lab) == key for lab in counted):
            return
        raise self.unknown(snap, label)

    def _ambiguous(self, snap: Snapshot, reference: str, tracks: Sequence[Any]) -> AmbiguousError:
        listed = "; ".join(
            f"{t.track_id} '{t.label}'" + (f" at {q.rounded(_pos(t))}" if _pos(t) is not None else "")
            for t in list(tracks)[:MAX_LISTED]
        )
        more = f" and {len(tracks) - MAX_LISTED} more" if len(tracks) > MAX_LISTED else ""
        return AmbiguousError(
            f"'{reference}' matches {len(tracks)} objects in environment '{snap.environment}': {listed}{more}; "
            "pass one track_id as object"
        )

    def unknown(self, snap: Snapshot, reference: str) -> NotFoundError:
        """The error for a reference that names no object: what exists, with close matches."""
        labels = snap.labels[:MAX_LISTED]
        more = f" and {len(snap.labels) - MAX_LISTED} more" if len(snap.labels) > MAX_LISTED else ""
        close = difflib.get_close_matches(reference.strip().lower(), [lab.lower() for lab in snap.labels], n=3)
        hint = f"; close matches: {', '.join(close)}" if close else ""
        return NotFoundError(
            f"no object matches '{reference}' in environment '{snap.environment}'{hint}; "
            f"known labels: {', '.join(labels)}{more}"
        )

    def find(self, snap: Snapshot, query: str, top_k: int) -> list[tuple[Any, float]]:
        """Candidate tracks for a description, best first: label similarity, times proximity to an anchor
        object for "X near Y" / "X next to Y" / "X by the Y"."""
        text = query.strip()
        if text in snap.by_id:
            return [(snap.by_id[text], 1.0)]
        target, anchor = _split_relation(text)
        sims = self.label_similarity(snap, target)
        score_by_label = {lab: float(max(s, 0.0)) for lab, s in zip(snap.labels, sims, strict=True)}
        for track in snap.by_key.get(q.label_key(target), []):
            score_by_label[track.label] = 1.0
        label_scores = np.array([score_by_label[lab] for lab in snap.labels], dtype=np.float64)
        track_label, positions, placed = self._arrays(snap)
        scores = label_scores[track_label] if len(track_label) else np.zeros(0)
        candidates = np.flatnonzero(scores >= FIND_MIN_SCORE)
        if anchor and len(candidates):
            asims = self.label_similarity(snap, anchor)
            best = float(asims.max()) if len(asims) else 0.0
            if best >= SEMANTIC_MIN_SCORE:
                anchor_labels = np.flatnonzero(asims >= best - 0.02)
                anchors = np.flatnonzero(np.isin(track_label, anchor_labels) & placed)
                if len(anchors):
                    factor = np.empty(len(candidates))
                    for start in range(0, len(candidates), 512):
                        chunk = candidates[start : start + 512]
                        diff = positions[chunk, None, :] - positions[None, anchors, :]
                        d = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
                        d[chunk[:, None] == anchors[None, :]] = np.inf  # an object is not near itself
                        d[~placed[chunk]] = np.inf
                        factor[start : start + len(chunk)] = 0.5 + 0.5 * np.exp(-d.min(axis=1) / NEAR_SCALE_M)
                    scores = scores.copy()
                    scores[candidates] *= factor
        # tracks are in track-id order, so a stable sort on the score breaks ties by track id
        ranked = candidates[np.argsort(-scores[candidates], kind="stable")][:top_k]
        return [(snap.tracks[i], float(scores[i])) for i in ranked]

    def _arrays(self, snap: Snapshot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per track: label index, best position (NaN when never placed) and whether it is placed."""
        if snap._arrays is None:
            index = {lab: i for i, lab in enumerate(snap.labels)}
            track_label = np.array([index[t.label] for t in snap.tracks], dtype=np.int64)
            positions = np.full((len(snap.tracks), 3), np.nan)
            for i, t in enumerate(snap.tracks):
                p = _pos(t)
                if p is not None:
                    positions[i] = p
            placed = ~np.isnan(positions).any(axis=1)
            snap._arrays = (track_label, np.nan_to_num(positions), placed)
        return snap._arrays

    def ranked(self, snap: Snapshot, by: str, most: bool) -> list[Any]:
        """Tracks ranked by `by` (volatility / moves / changes), cached per snapshot."""
        key = (by, most)
        if key not in snap._rankings:
            snap._rankings[key] = q.rank_tracks(snap.tracks, by=by, most=most)
        return snap._rankings[key]


def _signature(sessions: Sequence[SessionRecord]) -> tuple[Any, ...]:
    """What a snapshot is valid for: each session's content digest (a replaced session has another) and what
    ingesting decided of it (held, realigned)."""
    return tuple(
        (s.index, s.id, s.digest, s.held, s.observations, json.dumps(s.integrity, sort_keys=True))
        for s in sorted(sessions, key=lambda s: s.index)
    )


_RELATION = re.compile(r"\s+(?:near|next to|beside|by|close to|around|at|in front of|behind)\s+(?:the\s+)?", re.I)


def _split_relation(text: str) -> tuple[str, str | None]:
    parts = _RELATION.split(text, maxsplit=1)
    if len(parts) == 2 and parts[0].strip() and parts[1].strip():
        return parts[0].strip(), parts[1].strip()
    return text, None


def _pos(track: Any) -> Sequence[float] | None:
    return q.best_position(track.position, getattr(track, "hypotheses", None))
