"""The export: a whole memory (or one environment) as one `ltmem.export/v1` document, read in one snapshot."""

from __future__ import annotations

from typing import Any

from ..config import config_to_dict
from ..models import EXPORT_SCHEMA, Export, ExportEvent, ExportSession, ExportTrack, ExportTrackState
from .readers import Readers


def export_memory(store: Readers, env: str | None = None) -> Export:
    """The whole memory (or one environment) as one `ltmem.export/v1` document."""
    envs = [store.resolve_environment(env)] if env is not None else store.environments()
    sessions: list[ExportSession] = []
    tracks: list[ExportTrack] = []
    events: list[ExportEvent] = []
    calibration: list[dict[str, Any]] = []
    configs: list[dict[str, Any]] = []
    with store.snapshot():
        for e in envs:
            sessions += [
                ExportSession(
                    environment=e,
                    index=s.index,
                    id=s.id,
                    recorded_at=s.recorded_at,
                    held=s.held,
                    integrity=s.integrity,
                )
                for s in store.sessions(e)
            ]
            obs_by_track, labels_by_track = store.track_observations(e)
            for t in store.tracks(e):
                tracks.append(
                    ExportTrack(
                        environment=e,
                        track_id=t.track_id,
                        label=t.label,
                        label_variants=[lab for lab in labels_by_track.get(t.track_id, {}) if lab != t.label],
                        observation_ids=obs_by_track.get(t.track_id, []),
                        volatility=round(t.volatility, 6),
                        move_count=t.move_count,
                        change_count=t.change_count,
                        state=ExportTrackState(
                            status=t.status,
                            position=t.position,
                            last_seen_session=t.last_seen_session,
                            hypotheses=t.hypotheses,
                        ),
                    )
                )
            for ev in sorted(store.events(e), key=lambda x: (x.session, x.track_id or "", x.id or 0)):
                events.append(
                    ExportEvent(
                        environment=e,
                        track_id=ev.track_id,
                        session=ev.session,
                        type=ev.type,
                        observation_id=ev.observation_id,
                        position=ev.position,
                        previous_position=ev.previous_position,
                        displacement_m=ev.displacement_m,
                    )
                )
            samples = store.calibration_samples(e)  # one read, two fits
            across = samples.fit_across_labels()
            calibration.append(
                {
                    "environment": e,
                    "appearance": samples.fit().summary(),
                    "across_labels": {"auc": across.auc, "informativeness": across.informativeness},
                }
            )
            built_with = store.config(e)
            configs.append({"environment": e, "config": None if built_with is None else config_to_dict(built_with)})
    return Export(
        schema=EXPORT_SCHEMA,
        sessions=sessions,
        tracks=tracks,
        events=events,
        calibration=calibration,
        configs=configs,
    )
