"""The authors' published Lab-S / Lab-L memories (../shared/data/ltmem-demo) as ltmem.session/v1 documents.

Each object present in a session becomes one observation at its published world position, labelled by
the object's name; with `images=True` it also carries the path of its real frame (relative to the
session file written into that folder), for the visual embedder.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

DEFAULT_DEMO = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "ltmem-demo"
ENVIRONMENTS = ("lab-s", "lab-l")


def demo_root() -> Path:
    """Where the demo data lives: $LTMEM_DEMO_DATA, else ../shared/data/ltmem-demo beside the checkout."""
    return Path(os.environ.get("LTMEM_DEMO_DATA", DEFAULT_DEMO))


def load_memory(env: str, root: Path | None = None) -> dict[str, Any]:
    path = (root or demo_root()) / f"{env}-memory.json"
    return json.loads(path.read_text(encoding="utf-8"))  # type: ignore[no-any-return]


def sessions_from_memory(env: str, root: Path | None = None, *, images: bool = False) -> list[dict[str, Any]]:
    """One session document per published session, in order."""
    root = root or demo_root()
    memory = load_memory(env, root)
    docs = []
    for k, name in enumerate(memory["sessions"], start=1):
        observations = []
        for obj_name, obj in memory["objects"].items():
            entry = obj["sessions"].get(name) or {}
            if not entry.get("present") or not entry.get("position"):
                continue
            obs: dict[str, Any] = {
                "id": f"{name}/{obj_name.replace(' ', '-')}",
                "label": obj_name,
                "centroid": [float(v) for v in entry["position"]],
            }
            if entry.get("observationConfidence") is not None:
                obs["confidence"] = float(entry["observationConfidence"])
            if images and entry.get("observationImage"):
                image = root / entry["observationImage"]
                if image.is_file():
                    obs["image"] = str(Path(entry["observationImage"]))
            observations.append(obs)
        docs.append(
            {
                "schema": "ltmem.session/v1",
                "environment": env,
                "session": {"index": k, "id": f"S{k}"},
                "observations": observations,
            }
        )
    return docs


def write_sessions(env: str, out_dir: Path, root: Path | None = None, *, images: bool = False) -> list[Path]:
    """Write the documents; with images, files go into the demo folder's parent so paths resolve."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for doc in sessions_from_memory(env, root, images=images):
        p = out_dir / f"{env}-s{doc['session']['index']:02d}.json"
        p.write_text(json.dumps(doc, indent=1), encoding="utf-8")
        paths.append(p)
    return paths
