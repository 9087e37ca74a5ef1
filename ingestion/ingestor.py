"""Ingest: validate session files, run each through the reasoning layer in index order, commit.

Everything that can be checked is checked before the first write (schema, numbers, ids, embedding
dimensions, index conflicts, images), so bad input changes nothing. Each session is then one
transaction of its environment, from reading the state to the commit, so that writers of one environment
take turns (SQLite: one writer per file; PostgreSQL: an advisory lock per environment). The vector index
is refreshed after the commit, under the environment's lock again, and repaired first if a crash left it
behind.
"""

from __future__ import annotations

import logging
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import DEFAULT_CONFIG, Config
from ..errors import ConflictError, InputError
from ..memory import volatility as vol
from ..memory.engine import SessionOutcome, process_session
from ..memory.judge import Judge
from ..memory.labels import LabelSimilarity
from ..memory.reid import ExactRetriever
from ..memory.state import EnvironmentState
from ..store.base import SqlStore
from .session_files import LoadedSession, load_session, session_from_document

log = logging.getLogger(__name__)

ImageEmbedder = Callable[[Path], np.ndarray]


@dataclass
class SessionSummary:
    environment: str
    index: int
    id: str
    status: str
    """"ingested", "unchanged" (identical file already in memory) or "re-derived"."""
    observations: int = 0
    matches: int = 0
    new_tracks: int = 0
    holds: int = 0
    held: bool = False
    events: dict[str, int] = field(default_factory=dict)
    tokens: int = 0
    integrity: dict[str, Any] = field(default_factory=dict)

    def line(self) -> str:
        if self.status == "unchanged":
            return f"{self.environment} {self.id} (index {self.index}): already in memory, unchanged"
        ev = " ".join(f"{k}={v}" for k, v in sorted(self.events.items())) or "none"
        extra = f", {self.holds} held observations" if self.holds else ""
        return (
            f"{self.environment} {self.id} (index {self.index}): {self.observations} observations, "
            f"{self.matches} matches, {self.new_tracks} new tracks{extra}; events {ev}; "
            f"integrity: {integrity_text(self.integrity)}"
        )


def integrity_text(d: dict[str, Any]) -> str:
    """The integrity check's outcome in a few words: "verified (8 anchors, residual 0.05 m)"."""
    status = d.get("status", "unverifiable")
    if status == "verified":
        return f"verified ({d.get('anchors', 0)} anchors, residual {d.get('residual_m', 0.0):.2f} m)"
    if status in ("held", "realigned"):
        what = "held (alignment failure" if status == "held" else "realigned (corrected"
        shift, yaw = d.get("shift_m", 0.0), d.get("yaw_deg", 0.0)
        return f"{what}: shift {shift:.2f} m, yaw {yaw:.1f} deg, {d.get('anchors', 0)} anchors)"
    return f"unverifiable ({d.get('reason', 'too few anchors')})"


def compute_image_embeddings(loaded: LoadedSession, embedder: ImageEmbedder | None) -> dict[str, np.ndarray]:
    """Embeddings for observations that carry an `image` and no `embedding` (paths relative to the file); without
    an embedder such an observation is refused."""
    needed = [(i, o) for i, o in enumerate(loaded.session.observations) if o.embedding is None and o.image]
    if not needed:
        return {}
    base = loaded.path.parent if loaded.path is not None else Path.cwd()
    out: dict[str, np.ndarray] = {}
    for i, obs in needed:
        assert obs.image is not None
        path = base / obs.image
        if not path.resolve().is_relative_to(base.resolve()):  # the checked path is relative, but a link may lead out
            raise InputError(
                f"image {obs.image!r} leads outside the session's folder through a symbolic link",
                file=loaded.shown,
                field=f"observations[{i}].image",
            )
        if not path.is_file():
            raise InputError(f"image {obs.image!r} not found", file=loaded.shown, field=f"observations[{i}].image")
        if embedder is None:
            raise InputError(
                f"image {obs.image!r} has no embedding and no image embedder was given to compute one",
                file=loaded.shown,
                field=f"observations[{i}].image",
            )
        try:
            out[obs.id] = np.asarray(embedder(path), dtype=np.float32)
        except InputError:
            raise
        except Exception as exc:
            raise InputError(
                f"cannot read image {obs.image!r}: {exc}", file=loaded.shown, field=f"observations[{i}].image"
            ) from None
    return out


def _check_dimensions(loaded: LoadedSession, computed: dict[str, np.ndarray], dim: int | None) -> int | None:
    name = loaded.shown
    for i, obs in enumerate(loaded.session.observations):
        if obs.embedding is not None:
            n = len(obs.embedding)
        elif obs.id in computed:
            n = len(computed[obs.id])
        else:
            continue
        if dim is None:
            dim = n
        elif n != dim:
            raise InputError(
                f"embedding has {n} dimensions but environment {loaded.session.environment!r} uses {dim}",
                file=name,
                field=f"observations[{i}].embedding",
            )
    return dim


def _embeddings_for(loaded: LoadedSession, computed: dict[str, np.ndarray]) -> list[np.ndarray | None]:
    return [
        np.asarray(o.embedding, dtype=np.float32) if o.embedding is not None else computed.get(o.id)
        for o in loaded.session.observations
    ]


class Ingestor:
    """Ingest into one memory (SQLite or PostgreSQL); `index` is the vector index (None: exact search, nothing
    persisted).

    The models are handed in, never imported here: `image_embedder` computes the embedding of an observation that
    carries an `image` and no `embedding` (None: such an observation is refused), `label_similarity` is the text
    model behind label compatibility (None: only label keys and the specific-form rule decide; see
    `ltmem.memory.labels`). `ltmem.commands.shipped.Ingestor` passes the shipped ones."""

    def __init__(
        self,
        store: SqlStore,
        *,
        image_embedder: ImageEmbedder | None,
        label_similarity: LabelSimilarity | None,
        index: Any | None = None,
        config: Config = DEFAULT_CONFIG,
        judge: Judge | None = None,
        prior: vol.PriorFn | None = None,
    ) -> None:
        self.store = store
        self.index = index
        self.config = config
        self.judge = judge
        self.prior = prior
        self.image_embedder = image_embedder
        self.label_similarity = label_similarity

    def ensure_index(self, env: str) -> None:
        """Repair the vector index when a crash left it behind the store (or it was deleted)."""
        if self.index is None:
            return
        with self.store.transaction(env) as conn:
            self._repair_index(conn, env)

    def _repair_index(self, conn: Any, env: str) -> None:
        """Inside the environment's write transaction: no other writer touches its collection meanwhile."""
        if self.index is None:
            return
        last, indexed = self.store.index_status(env)
        if indexed != last or self.index.count(env) != self.store.appearance_count(env):
            log.warning("vector index of %s is behind the store; rebuilding it from the store", env)
            items = self.store.appearances(env)
            self.index.rebuild(env, items)
            self.store.write_indexed(conn, env, items, last, replace_all=True)

    def _index_changes(self, env: str, outcome: SessionOutcome) -> None:
        """Index new tracks, and tracks whose appearance drifted from their indexed vector.

        Re-writing a vector costs Chroma far more than adding one (about 1.5 ms each here), and a
        slightly stale vector only pre-filters candidates: scoring always uses the current appearance.
        """
        if self.index is None:
            return
        # In a second transaction of the environment: Chroma is written only under the environment's lock. If
        # another writer got in first (PostgreSQL), it found the index behind and rebuilt it: nothing to do.
        with self.store.transaction(env) as conn:
            if self.store.index_status(env)[0] != outcome.state.last_session:
                return
            indexed = self.store.indexed_vectors(env)
            floor = self.config.reid.reindex_below_cosine
            items = []
            for tid in sorted(outcome.changed_tracks):
                t = outcome.state.tracks.get(tid)
                if t is None or t.appearance is None:
                    continue
                old = indexed.get(tid)
                if old is None or float(np.dot(old, t.appearance)) < floor:
                    items.append((t.track_id, t.label, t.appearance))
            self.index.upsert(env, items)
            self.store.write_indexed(conn, env, items, outcome.state.last_session)

    def ingest(
        self,
        loaded: Sequence[LoadedSession],
        *,
        replace: bool = False,
        on_session: Callable[[SessionSummary], None] | None = None,
        progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None,
    ) -> list[SessionSummary]:
        by_env: dict[str, list[LoadedSession]] = defaultdict(list)
        for ls in loaded:
            by_env[ls.session.environment].append(ls)
        plans: list[tuple[str, list[tuple[LoadedSession, dict[str, np.ndarray]]], bool, list[LoadedSession]]] = []
        for env, items in sorted(by_env.items()):
            items.sort(key=lambda ls: ls.session.index)
            seen: dict[int, LoadedSession] = {}
            for ls in items:
                other = seen.get(ls.session.index)
                if other is not None and other.digest != ls.digest:
                    raise InputError(
                        f"session index {ls.session.index} of {env!r} is also used by {other.shown}",
                        file=ls.shown,
                        field="session.index",
                    )
                seen[ls.session.index] = ls
            # One snapshot: what another process commits meanwhile is seen by `_one`, under the lock.
            with self.store.snapshot():
                state = self.store.load_state(env)
                fresh: list[LoadedSession] = []
                unchanged: list[LoadedSession] = []
                rederive = False
                for ls in seen.values():
                    digest = self.store.session_digest(env, ls.session.index)
                    if digest == ls.digest:
                        unchanged.append(ls)
                        continue
                    if digest is not None or ls.session.index <= state.last_session:
                        if not replace:
                            what = (
                                "is already in memory with other content"
                                if digest
                                else "comes before sessions already in memory"
                            )
                            raise ConflictError(
                                f"{ls.shown}: session index {ls.session.index} of {env!r} {what}; "
                                "pass --replace to replace it and re-derive the sessions after it"
                            )
                        rederive = True
                    fresh.append(ls)
                _check_observation_ids(self.store, env, fresh)
            dim = state.embedding_dim
            prepared = []
            for ls in fresh:
                computed = compute_image_embeddings(ls, self.image_embedder)
                dim = _check_dimensions(ls, computed, dim)
                prepared.append((ls, computed))
            plans.append((env, prepared, rederive, unchanged))

        summaries: list[SessionSummary] = []
        for env, prepared, rederive, unchanged in plans:
            for ls in unchanged:
                s = SessionSummary(env, ls.session.index, ls.session.session_id, "unchanged")
                summaries.append(s)
                if on_session:
                    on_session(s)
            if rederive:
                summaries += self._rederive(env, prepared, on_session)
                continue
            steps = progress(prepared) if progress and len(prepared) > 3 else prepared
            for ls, computed in steps:
                s = self._one(env, ls, computed)
                summaries.append(s)
                if on_session:
                    on_session(s)
        return summaries

    def _run(
        self, state: EnvironmentState, ls: LoadedSession, computed: dict[str, np.ndarray], exact: bool
    ) -> SessionOutcome:
        retriever = (
            ExactRetriever(list(state.tracks.values()))
            if exact or self.index is None
            else self.index.retriever(state.environment)
        )
        return process_session(
            state,
            ls.session,
            _embeddings_for(ls, computed),
            config=self.config,
            judge=self.judge,
            retriever=retriever,
            prior=self.prior,
            label_similarity=self.label_similarity,
        )

    def _still_at(self, env: str, last: int) -> None:
        """Inside the write transaction: no other process ingested into `env` since its state was read."""
        now = self.store.index_status(env)[0]
        if now != last:
            raise ConflictError(
                f"another process ingested into {env!r} meanwhile (its last session is now {now}, was {last});"
                " nothing of this session was written: run the ingest again"
            )

    def _one(self, env: str, ls: LoadedSession, computed: dict[str, np.ndarray]) -> SessionSummary:
        """Read the state, decide and write the session in one transaction of the environment: a writer of the
        same environment in another process waits for it, then finds the session in memory or builds on it."""
        with self.store.transaction(env) as conn:
            digest = self.store.session_digest(env, ls.session.index)
            if digest == ls.digest:  # another process ingested this very file meanwhile
                return SessionSummary(env, ls.session.index, ls.session.session_id, "unchanged")
            state = self.store.load_state(env)
            if digest is not None or ls.session.index <= state.last_session:
                raise ConflictError(
                    f"session index {ls.session.index} of {env!r} was ingested by another process meanwhile"
                    f" {'with other content' if digest else 'after a later session'}; run the ingest again"
                )
            self._repair_index(conn, env)
            outcome = self._run(state, ls, computed, exact=False)
            self.store.apply(
                conn, outcome, ls.document, ls.digest, str(ls.path) if ls.path else None, computed, config=self.config
            )
        if self.index is not None:
            self._index_changes(env, outcome)
        return _summary(env, ls, outcome, "ingested")

    def _rederive(
        self,
        env: str,
        prepared: list[tuple[LoadedSession, dict[str, np.ndarray]]],
        on_session: Callable[[SessionSummary], None] | None,
    ) -> list[SessionSummary]:
        """Replace or insert sessions, then re-run every session of `env` in order, in one transaction."""
        docs: dict[int, tuple[LoadedSession, dict[str, np.ndarray]]] = {}
        last = self.store.index_status(env)[0]
        for doc, source, embs in self.store.stored_documents(env):
            ls = session_from_document(doc, source or "<stored>")
            docs[ls.session.index] = (LoadedSession(ls.session, Path(source) if source else None, ls.digest, doc), embs)
        replaced = {ls.session.index for ls, _ in prepared}
        for ls, computed in prepared:
            docs[ls.session.index] = (ls, computed)
        state = EnvironmentState(env)
        summaries = []
        with self.store.transaction(env) as conn:
            self._still_at(env, last)
            self.store.delete_environment(conn, env)
            for idx in sorted(docs):
                ls, computed = docs[idx]
                outcome = self._run(state, ls, computed, exact=True)
                self.store.apply(
                    conn,
                    outcome,
                    ls.document,
                    ls.digest,
                    str(ls.path) if ls.path else None,
                    computed,
                    config=self.config,
                )
                state = outcome.state
                summaries.append(_summary(env, ls, outcome, "ingested" if idx in replaced else "re-derived"))
        if self.index is not None:
            self.ensure_index(env)  # the re-derivation left it behind
        for s in summaries:
            if on_session:
                on_session(s)
        return summaries


def _summary(env: str, ls: LoadedSession, outcome: SessionOutcome, status: str) -> SessionSummary:
    r = outcome.record
    return SessionSummary(
        environment=env,
        index=r.index,
        id=r.id,
        status=status,
        observations=r.observations,
        matches=r.matches,
        new_tracks=r.new_tracks,
        holds=r.holds,
        held=r.held,
        events=outcome.counts_by_type(),
        tokens=r.tokens_prompt + r.tokens_completion,
        integrity=dict(r.integrity or {}),
    )


def _check_observation_ids(store: SqlStore, env: str, fresh: Sequence[LoadedSession]) -> None:
    """Observation ids are unique within an environment: a repeat, in another new file or in a session in memory
    (other than one being replaced), is refused naming both files."""
    seen: dict[str, LoadedSession] = {}
    for ls in fresh:
        for i, obs in enumerate(ls.session.observations):
            other = seen.setdefault(obs.id, ls)
            if other is not ls:
                raise InputError(
                    f"observation id {obs.id!r} is also in {other.shown} (session {other.session.index})",
                    file=ls.shown,
                    field=f"observations[{i}].id",
                )
    replaced = {ls.session.index for ls in fresh}
    stored = {k: v for k, v in store.observation_sources(env, list(seen)).items() if v[0] not in replaced}
    for ls in fresh:
        for i, obs in enumerate(ls.session.observations):
            if obs.id in stored:
                index, source = stored[obs.id]
                raise InputError(
                    f"observation id {obs.id!r} is already in memory, from {source or 'a stored session'}"
                    f" (session {index})",
                    file=ls.shown,
                    field=f"observations[{i}].id",
                )


def load_all(paths: Iterable[str | Path]) -> list[LoadedSession]:
    """Load and validate every file before anything is written."""
    return [load_session(p) for p in paths]
