"""The perception pipeline behind `ltmem perceive`: recordings -> lifted objects -> aligned sessions ->
validated `ltmem.session/v1` files plus an alignment report."""

from __future__ import annotations

import json
import logging
import re
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError
from .align import AlignConfig, AlignmentResult, align_sessions
from .embedding import ClassicalEmbedder, Embedder, describe
from .lift import LiftConfig, LiftedSession, lift_recording
from .observations import session_document
from .recording import Recording

log = logging.getLogger(__name__)

__all__ = ["PerceiveResult", "expand_recordings", "perceive", "session_file_name"]

REPORT_NAME = "alignment-report.json"


@dataclass
class PerceiveResult:
    files: list[Path]
    report_path: Path
    documents: list[dict[str, Any]] = field(default_factory=list)
    alignments: dict[str, AlignmentResult] = field(default_factory=dict)
    lifted: list[LiftedSession] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)


def expand_recordings(paths: Sequence[str | Path]) -> list[Path]:
    """Recording folders from the arguments: a folder with session.json is one recording; a folder
    without one stands for its sub-folders that have one (e.g. the output of `simulate --render`)."""
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            raise InputError("no such recording folder", file=str(p))
        if (p / "session.json").is_file() or not p.is_dir():
            out.append(p)
            continue
        subs = sorted(q for q in p.iterdir() if (q / "session.json").is_file())
        if not subs:
            raise InputError("neither a recording (no session.json) nor a folder of recordings", file=str(p))
        out.extend(subs)
    return out


def session_file_name(environment: str, index: int) -> str:
    return f"{environment}.s{index:03d}.json"


def perceive(
    recordings: Sequence[str | Path],
    out_dir: str | Path,
    *,
    embedder: Embedder | None = None,
    lift_config: LiftConfig | None = None,
    align_config: AlignConfig | None = None,
    gauge: int | None = None,
    progress: bool = True,
    images: bool = False,
) -> PerceiveResult:
    """Lift, align and write one validated session file per recording; every recording is opened and
    checked before any work starts, and nothing is written when one is bad. With `images`, each
    observation also gets an `image`: a crop of its largest view, `frames/<session id>/<n>.png` beside
    the session files."""
    from tqdm import tqdm

    from ..ingestion.session_files import validate_document

    paths = expand_recordings(recordings)
    recs = [Recording(p) for p in paths]
    by_env: dict[str, list[Recording]] = {}
    for rec in recs:
        by_env.setdefault(rec.environment, []).append(rec)
    for env, group in by_env.items():
        seen: dict[int, Recording] = {}
        for rec in group:
            if rec.index in seen:
                raise InputError(
                    f"session index {rec.index} of environment {env!r} is also used by {seen[rec.index].root}",
                    file=str(rec.root / "session.json"),
                    field="index",
                )
            seen[rec.index] = rec
    emb = embedder or ClassicalEmbedder()
    out = Path(out_dir)
    seconds = {"lift": 0.0, "align": 0.0, "write": 0.0}
    lifted: list[LiftedSession] = []
    disable = not progress
    t0 = time.perf_counter()
    with tqdm(total=len(recs), desc="sessions", unit="session", file=sys.stderr, disable=disable, position=0) as bar:
        for rec in sorted(recs, key=lambda r: (r.environment, r.index)):
            with tqdm(
                total=len(rec),
                desc=f"{rec.session_id} frames",
                unit="frame",
                file=sys.stderr,
                leave=False,
                disable=disable,
                position=1,
            ) as fbar:
                lifted.append(lift_recording(rec, config=lift_config, embedder=emb, progress=fbar.update))
            bar.update(1)
    seconds["lift"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    alignments: dict[str, AlignmentResult] = {}
    for env in sorted(by_env):
        env_sessions = [ls for ls in lifted if ls.recording.environment == env]
        n_pairs = max(0, 2 * len(env_sessions) - 3)
        with tqdm(total=n_pairs, desc=f"align {env}", unit="pair", file=sys.stderr, disable=disable) as abar:
            env_gauge = gauge if gauge is not None and any(ls.recording.index == gauge for ls in env_sessions) else None
            alignments[env] = align_sessions(env_sessions, config=align_config, gauge=env_gauge, progress=abar.update)
    seconds["align"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    documents: list[dict[str, Any]] = []
    files: list[Path] = []
    pending: list[tuple[Path, str]] = []
    crops: list[tuple[Path, Any]] = []
    for ls in lifted:
        rec = ls.recording
        sa = alignments[rec.environment].sessions[rec.index]
        doc = session_document(ls, sa.world_from_local, alignment=sa.summary(), embedder=describe(emb))
        if images:
            folder = f"frames/{rec.environment}/" + (re.sub(r"[^A-Za-z0-9._-]+", "_", rec.session_id) or "session")
            for k, (obj, obs) in enumerate(zip(ls.objects, doc["observations"], strict=True), start=1):
                crop = next((f.crop for f in sorted(obj.fragments, key=lambda f: -f.pixels) if f.crop), None)
                if crop is not None:
                    obs["image"] = f"{folder}/o{k}.png"
                    crops.append((out / obs["image"], crop[0]))
        name = out / session_file_name(rec.environment, rec.index)
        validate_document(doc, str(name))
        documents.append(doc)
        pending.append((name, json.dumps(doc, indent=1) + "\n"))
        if sa.flagged:
            log.warning("session %s of %s is %s: positions not trustworthy", rec.index, rec.environment, sa.status)
    if crops:
        import cv2

        for path, image in crops:
            path.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(path), image)
    for name, text in pending:
        name.write_text(text, encoding="utf-8")
        files.append(name)
    report = {
        "format": "ltmem.perception-report/v1",
        "seconds": {k: round(v, 3) for k, v in seconds.items()},
        "environments": {env: res.report() for env, res in sorted(alignments.items())},
        "sessions": [
            {
                "environment": ls.recording.environment,
                "index": ls.recording.index,
                "recording": str(ls.recording.root),
                "frames": ls.frames,
                "observations": len(ls.objects),
                "lift_seconds": round(ls.seconds, 3),
            }
            for ls in lifted
        ],
    }
    report_path = out / REPORT_NAME
    report_path.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    seconds["write"] = time.perf_counter() - t0
    return PerceiveResult(files, report_path, documents, alignments, lifted, seconds)
