"""Writing a simulation to disk (`ltmem simulate`): one `ltmem.session/v1` file per session and the
`ltmem.groundtruth/v1` document, plus the counts `ltmem simulate` reports."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from .scene import SimulationResult


def session_filename(environment: str, index: int, total: int) -> str:
    return f"{environment}-s{index:0{max(2, len(str(total)))}d}.json"


def readable_json(document: dict[str, Any]) -> str:
    """JSON with one line per top-level field, list item or mapping entry: diffable and easy to skim."""

    def compact(value: Any) -> str:
        return json.dumps(value, separators=(", ", ": "), ensure_ascii=False)

    lines = []
    for key, value in document.items():
        if isinstance(value, list) and any(isinstance(v, list | dict) for v in value):
            body = ",\n".join(f"  {compact(v)}" for v in value)
            lines.append(f"{compact(key)}: [\n{body}\n ]")
        elif isinstance(value, dict) and value:
            body = ",\n".join(f"  {compact(k)}: {compact(v)}" for k, v in value.items())
            lines.append(f"{compact(key)}: {{\n{body}\n }}")
        else:
            lines.append(f"{compact(key)}: {compact(value)}")
    return "{\n " + ",\n ".join(lines) + "\n}\n"


def write_simulation(result: SimulationResult, out_dir: str | Path) -> list[Path]:
    """Write `out_dir/sessions/<env>-sNN.json` and `out_dir/ground_truth.json`; returns the paths written.

    Session files of the same environment left in `sessions/` by an earlier, longer run are removed, so that
    the folder holds exactly this simulation."""
    out = Path(out_dir)
    folder = out / "sessions"
    folder.mkdir(parents=True, exist_ok=True)
    env = result.scene.environment
    total = len(result.sessions)
    written: list[Path] = []
    for doc in result.sessions:
        path = folder / session_filename(env, doc["session"]["index"], total)
        path.write_text(json.dumps(doc, separators=(",", ":")) + "\n", encoding="utf-8")
        written.append(path)
    pattern = re.compile(rf"^{re.escape(env)}-s\d+\.json$")
    for stale in folder.iterdir():
        if pattern.match(stale.name) and stale not in written:
            stale.unlink()
    gt = out / "ground_truth.json"
    gt.write_text(readable_json(result.ground_truth), encoding="utf-8")
    written.append(gt)
    return written


def summary(result: SimulationResult) -> dict[str, Any]:
    """Counts for a one-screen report: sessions, objects, observations, events by type, QA by type."""
    gt = result.ground_truth
    events: dict[str, int] = {}
    for e in gt["events"]:
        events[e["type"]] = events.get(e["type"], 0) + 1
    qa: dict[str, int] = {}
    for q in gt["qa"]:
        qa[q["type"]] = qa.get(q["type"], 0) + 1
    return {
        "environment": gt["environment"],
        "sessions": gt["sessions"],
        "objects": len(gt["objects"]),
        "observations": len(gt["observations"]),
        "events": dict(sorted(events.items())),
        "misaligned_sessions": gt["misaligned_sessions"],
        "partial_coverage_sessions": [s["index"] for s in gt["session_info"] if s["partial_coverage"]],
        "qa": len(gt["qa"]),
        "qa_by_type": dict(sorted(qa.items())),
    }
