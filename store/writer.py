"""The store's writer: one session's outcome, the vector index's mirror and an environment's removal, in SQL both
backends accept (`ltmem.store.sql`). Every write runs inside the caller's transaction or opens its own."""

from __future__ import annotations

import json
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config import Config, config_to_dict
from .sql import TABLES, Backend, Connection, blob, to_json, upsert

if TYPE_CHECKING:  # the write side's engine pulls in scipy (~0.5 s); readers never need it
    from ..memory.engine import SessionOutcome

_TRACK_COLUMNS = (
    "environment",
    "track_id",
    "label",
    "created_session",
    "v0",
    "volatility",
    "status",
    "position_json",
    "last_seen_session",
    "appearance",
    "support",
    "move_count",
    "change_count",
    "hypotheses_json",
    "pending_json",
    "residuals_json",
    "looks",
    "aliases_json",
)
UPSERT_TRACK = upsert("tracks", _TRACK_COLUMNS, ("environment", "track_id"))
UPSERT_VOLATILITY = upsert(
    "volatility", ("environment", "track_id", "session", "value"), ("environment", "track_id", "session")
)
UPSERT_CALIBRATION = upsert("calibration", ("environment", "samples_json"), ("environment",))
UPSERT_INDEXED = upsert("indexed_vectors", ("environment", "track_id", "vector"), ("environment", "track_id"))


class Writer(Backend):
    """Every write to a memory (see the module docstring)."""

    def apply(
        self,
        conn: Connection,
        outcome: SessionOutcome,
        document: dict[str, Any],
        digest: str,
        source: str | None,
        computed_embeddings: dict[str, np.ndarray] | None = None,
        *,
        config: Config | None = None,
    ) -> None:
        """Write one session's outcome inside the caller's transaction (with the configuration it was decided
        with, when given; otherwise the environment keeps the one it has)."""
        st, rec = outcome.state, outcome.record
        env = st.environment
        conn.execute(
            "INSERT INTO environments"
            " (name, embedding_dim, last_session, last_applied_session, next_track_number, config_json)"
            " VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT(name) DO UPDATE SET embedding_dim = excluded.embedding_dim,"
            " last_session = excluded.last_session, last_applied_session = excluded.last_applied_session,"
            " next_track_number = excluded.next_track_number,"
            " config_json = COALESCE(excluded.config_json, environments.config_json)",
            (
                env,
                st.embedding_dim,
                st.last_session,
                st.last_applied_session,
                st.next_track_number,
                None if config is None else json.dumps(config_to_dict(config), sort_keys=True),
            ),
        )
        conn.execute(
            "INSERT INTO sessions VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                env,
                rec.index,
                rec.id,
                rec.recorded_at,
                to_json(rec.metadata),
                digest,
                to_json(document),
                source,
                int(rec.held),
                rec.anchor_displacement_m,
                rec.anchors,
                rec.observations,
                rec.matches,
                rec.new_tracks,
                rec.holds,
                rec.judge_calls,
                rec.tokens_prompt,
                rec.tokens_completion,
                datetime.now(UTC).isoformat(timespec="seconds"),
                None if rec.integrity is None else to_json(rec.integrity),
            ),
        )
        conn.execute(UPSERT_CALIBRATION, (env, to_json(st.calibration.to_json())))
        conn.executemany(
            "INSERT INTO label_similarity VALUES (?, ?, ?) ON CONFLICT DO NOTHING",
            [(a, b, v) for (a, b), v in sorted(outcome.label_pairs.items())],
        )
        computed = computed_embeddings or {}
        conn.executemany(
            "INSERT INTO observations VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            [
                (
                    env,
                    o.session,
                    o.observation_id,
                    o.label,
                    o.centroid[0],
                    o.centroid[1],
                    o.centroid[2],
                    o.track_id,
                    o.decision.value,
                    o.score,
                    to_json(o.evidence),
                    o.volume,
                    o.confidence,
                    blob(computed.get(o.observation_id)),
                )
                for o in outcome.observations
            ],
        )
        conn.executemany(
            "INSERT INTO events (environment, session, track_id, type, observation_id, position_json,"
            " previous_position_json, displacement_m, decided_session, details_json)"
            " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            [
                (
                    env,
                    e.session,
                    e.track_id,
                    e.type.value,
                    e.observation_id,
                    None if e.position is None else to_json(e.position),
                    None if e.previous_position is None else to_json(e.previous_position),
                    e.displacement_m,
                    e.decided_session,
                    to_json(e.details),
                )
                for e in sorted(outcome.events, key=lambda e: (e.session, e.track_id or ""))
            ],
        )
        changed = [st.tracks[t] for t in sorted(outcome.changed_tracks) if t in st.tracks]
        conn.executemany(
            UPSERT_TRACK,
            [
                (
                    env,
                    t.track_id,
                    t.label,
                    t.created_session,
                    t.v0,
                    t.volatility,
                    t.status.value,
                    None if t.position is None else to_json(t.position),
                    t.last_seen_session,
                    blob(t.appearance),
                    t.support,
                    t.move_count,
                    t.change_count,
                    to_json([h.model_dump() for h in t.hypotheses]),
                    to_json(
                        [
                            {
                                "session": p.session,
                                "observation_id": p.observation_id,
                                "position": p.position,
                                "supported": p.supported,
                            }
                            for p in t.pending
                        ]
                    ),
                    to_json([round(x, 4) for x in t.residuals_m]),
                    t.looks,
                    to_json(list(t.aliases)),
                )
                for t in changed
            ],
        )
        conn.executemany(
            UPSERT_VOLATILITY,
            [(env, tid, s, v) for tid, s, v in outcome.volatility],
        )
        conn.executemany(
            "INSERT INTO label_counts VALUES (?, ?, ?, ?)",
            [(env, rec.index, label, n) for label, n in sorted(outcome.label_counts.items())],
        )

    def delete_environment(self, conn: Connection, env: str) -> None:
        # Every per-environment table (label similarities are shared by all environments, keyed by label).
        for table in (t for t in TABLES if t not in ("environments", "label_similarity")):
            conn.execute(f"DELETE FROM {table} WHERE environment = ?", (env,))
        conn.execute("DELETE FROM environments WHERE name = ?", (env,))

    def record_indexed(
        self, env: str, items: Sequence[tuple[str, str, np.ndarray]], session: int, *, replace_all: bool = False
    ) -> None:
        """After the index accepted `items`: mirror them and mark the index current up to `session`."""
        with self.transaction(env) as conn:
            self.write_indexed(conn, env, items, session, replace_all=replace_all)

    def write_indexed(
        self,
        conn: Connection,
        env: str,
        items: Sequence[tuple[str, str, np.ndarray]],
        session: int,
        *,
        replace_all: bool = False,
    ) -> None:
        """`record_indexed` inside the caller's transaction."""
        if replace_all:
            conn.execute("DELETE FROM indexed_vectors WHERE environment = ?", (env,))
        conn.executemany(UPSERT_INDEXED, [(env, tid, blob(vec)) for tid, _, vec in items])
        conn.execute("UPDATE environments SET indexed_session = ? WHERE name = ?", (session, env))
