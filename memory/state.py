"""The working state of one environment between sessions: what the engine reads and updates.

The store loads it before a session and writes back what the engine changed; nothing here persists.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..models import Hypothesis, Status, Vec3
from .calibration import CalibrationSamples
from .labels import label_key


@dataclass
class PendingSession:
    """A session whose event waits for a multi-hypothesis decision."""

    session: int
    observation_id: str
    position: Vec3
    supported: int
    """Index into the track's hypotheses that this observation supported."""


@dataclass
class TrackState:
    """One track's mutable working state, which the engine changes in place during a session. The store keeps it
    as a row (the query side reads that as ltmem.store.readers.StoredTrack) and exports it as
    ltmem.models.ExportTrack."""

    track_id: str
    label: str
    created_session: int
    v0: float
    volatility: float
    status: Status
    position: Vec3 | None
    """Committed (confirmed) position; None only before a track was ever placed."""
    last_seen_session: int | None
    appearance: np.ndarray | None = None
    """Unit-norm running appearance; None when observations carry no embedding."""
    looks: int = 0
    """Embeddings blended into `appearance` (calibration.effective_looks turns them into independent sightings)."""
    aliases: tuple[str, ...] = ()
    """Labels the track was re-identified under that label compatibility does not relate to its own (an object
    renamed in place, a detector's synonym the text model misses): its other names wherever labels are compared."""
    support: int = 1
    """Observations averaged into `position` since the last committed change."""
    move_count: int = 0
    change_count: int = 0
    residuals_m: list[float] = field(default_factory=list)
    """Displacements in the latest sessions judged unchanged (at most ChangeConfig.max_residuals): its own position
    noise."""
    hypotheses: list[Hypothesis] = field(default_factory=list)
    """Competing locations while MULTI_HYPOTHESIS; index 0 is the committed one. Empty otherwise."""
    pending: list[PendingSession] = field(default_factory=list)

    @property
    def multi_hypothesis(self) -> bool:
        return bool(self.hypotheses)

    def best_position(self) -> Vec3 | None:
        """The highest-confidence hypothesis answers present-state queries."""
        if self.hypotheses:
            return max(self.hypotheses, key=lambda h: h.confidence).position
        return self.position

    def copy(self) -> TrackState:
        return replace(
            self,
            hypotheses=[h.model_copy() for h in self.hypotheses],
            pending=[replace(p) for p in self.pending],
            residuals_m=list(self.residuals_m),
        )

    def names(self) -> tuple[str, ...]:
        """Its label, then its aliases."""
        return (self.label, *self.aliases)

    def name_keys(self) -> list[str]:
        """The label keys of its names, sorted (what every label comparison indexes it by)."""
        return sorted({label_key(n) for n in self.names()})

    def reference_positions(self) -> list[Vec3]:
        if self.hypotheses:
            return [h.position for h in self.hypotheses]
        return [self.position] if self.position is not None else []


@dataclass
class EnvironmentState:
    environment: str
    tracks: dict[str, TrackState] = field(default_factory=dict)
    last_session: int = 0
    """Index of the last ingested (held or not) session."""
    last_applied_session: int = 0
    """Index of the last session that was not held."""
    next_track_number: int = 1
    embedding_dim: int | None = None
    calibration: CalibrationSamples = field(default_factory=CalibrationSamples)
    """The appearance calibration's samples (replaced, never changed in place)."""
    label_similarities: dict[tuple[str, str], float] = field(default_factory=dict)
    """Text-model similarities of label pairs already computed (a cache the store persists)."""
    unverified_sessions: frozenset[int] = frozenset()
    """Applied sessions after the first that do not vouch for their frame (`vouching.vouches`: unverifiable, or
    verified with an estimated shift of tau_align or more); the store reads them from the sessions' recorded
    outcomes."""

    def new_track_id(self) -> str:
        track_id = f"T{self.next_track_number:04d}"
        self.next_track_number += 1
        return track_id

    def clone(self) -> EnvironmentState:
        """A copy the engine may change freely. Appearance arrays are shared: they are replaced, never
        written in place."""
        return replace(
            self,
            tracks={tid: t.copy() for tid, t in self.tracks.items()},
            label_similarities=dict(self.label_similarities),
        )
