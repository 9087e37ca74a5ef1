"""Look-alike replays of the authors' labs: every pair of a lab's objects observed under one label.

Every object of Lab-S and Lab-L has a label of its own, so in the plain replay each observation faces a single
compatible track and appearance decides nothing there (docs/evaluation.md, Real-data replay). Two objects of one
label, the usual case in a lab with two chairs, are where the real crops must tell objects apart, and where a
crop of a moved object, seen against another background, can look like another object. For each pair (a, b) of
a lab's objects, b is observed under a's label (ids, positions and frames unchanged, so the authors' events stay
the truth), and the lab is replayed with visual embeddings and with label and geometry only.
"""

from __future__ import annotations

import itertools
import statistics
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from . import ltmem_demo, replay

Job = tuple[str, str, str]
"""(environment, object whose label both carry, object renamed)."""


def pairs(memory: dict[str, Any]) -> list[tuple[str, str]]:
    """Every unordered pair of the lab's objects, in name order."""
    return list(itertools.combinations(sorted(memory["objects"]), 2))


def replay_look_alikes(
    root: str | Path,
    *,
    environments: tuple[str, ...] = ltmem_demo.ENVIRONMENTS,
    progress: Callable[[Iterable[Job]], Iterable[Job]] | None = None,
) -> dict[str, Any]:
    """Replay each lab once per pair of its objects and appearance mode; per pair the event agreement F1 and
    the tracks, per lab a summary (see `summarise`)."""
    root = Path(root)
    memories = {env: ltmem_demo.load_memory(env, root) for env in environments}
    jobs: list[Job] = [(env, a, b) for env in environments for a, b in pairs(memories[env])]
    base = {(env, mode): replay.documents(env, root, mode) for env in environments for mode in replay.APPEARANCES}
    rows = []
    with tempfile.TemporaryDirectory(prefix="ltmem-lookalikes-") as tmp:
        for n, (env, a, b) in enumerate(progress(jobs) if progress else jobs):
            row: dict[str, Any] = {"environment": env, "objects": [a, b], "label": a}
            for mode in replay.APPEARANCES:
                docs = replay.relabelled(base[(env, mode)], {b: a})
                r = replay.replay_environment(env, root, Path(tmp) / f"{n}-{mode}", mode, docs, questions=False)
                row[mode] = {"f1": r["event_agreement"]["f1"], "tracks": r["tracks"], "held": r["held_sessions"]}
            rows.append(row)
    objects = {env: len(m["objects"]) for env, m in memories.items()}
    return {"source": str(root), "pairs": rows, "summary": summarise(rows, objects)}


def summarise(rows: list[dict[str, Any]], objects: dict[str, int]) -> dict[str, dict[str, Any]]:
    """Per lab: mean F1 with images and without, the pairs where images agree less (and more) with the authors,
    the worst pair, and the most tracks any replay with images made (against the lab's objects)."""
    out: dict[str, dict[str, Any]] = {}
    for env in objects:
        mine = [r for r in rows if r["environment"] == env]
        if not mine:
            continue
        gap = [r["image"]["f1"] - r["none"]["f1"] for r in mine]
        worst = min(range(len(mine)), key=lambda k: gap[k])
        out[env] = {
            "pairs": len(mine),
            "objects": objects[env],
            "f1_image": statistics.fmean(r["image"]["f1"] for r in mine),
            "f1_none": statistics.fmean(r["none"]["f1"] for r in mine),
            "image_worse": sum(g < -1e-9 for g in gap),
            "image_better": sum(g > 1e-9 for g in gap),
            "worst": {"objects": mine[worst]["objects"], "gap": gap[worst]},
            "max_tracks_image": max(r["image"]["tracks"] for r in mine),
        }
    return out


def format_look_alikes(report: dict[str, Any]) -> str:
    lines = [
        "Look-alike replays: each pair of a lab's objects observed under one label (their output taken as truth)",
        "",
        "lab    pairs  F1 images  F1 label+geometry  images worse / better  worst pair (images - none)  max tracks",
    ]
    for env, s in report["summary"].items():
        a, b = s["worst"]["objects"]
        lines.append(
            f"{env:<6} {s['pairs']:>5}  {s['f1_image']:>9.3f}  {s['f1_none']:>17.3f}  "
            f"{s['image_worse']:>12} / {s['image_better']:<6}  {a} + {b} ({s['worst']['gap']:+.3f})  "
            f"{s['max_tracks_image']} for {s['objects']} objects"
        )
    worse = [r for r in report["pairs"] if r["image"]["f1"] < r["none"]["f1"] - 1e-9]
    if worse:
        lines += ["", "pairs where images agree less than label + geometry:"]
        for r in sorted(worse, key=lambda r: r["image"]["f1"] - r["none"]["f1"]):
            lines.append(
                f"  {r['environment']}: {' + '.join(r['objects'])} as '{r['label']}': "
                f"{r['image']['f1']:.3f} against {r['none']['f1']:.3f} ({r['image']['tracks']} tracks)"
            )
    return "\n".join(lines)
