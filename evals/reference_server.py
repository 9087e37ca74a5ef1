"""The MCP reference `memory` server (`@modelcontextprotocol/server-memory`, a knowledge graph in Node.js) as
a baseline for the tools benchmark: installed once with npm into the LT-Mem cache folder (never into the
repository), and loaded with the same scene as one entity per object and one observation string per sighting.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

PACKAGE = "@modelcontextprotocol/server-memory"


class Unavailable(Exception):
    """Why the reference server cannot run here (the benchmark prints it and skips that column)."""


def install(cache: Path) -> Path:
    """The server's entry script, installed under `cache/npm` on first use."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        raise Unavailable("node and npm are not on PATH")
    prefix = cache / "npm"
    entry = prefix / "node_modules" / PACKAGE / "dist" / "index.js"
    if not entry.is_file():
        prefix.mkdir(parents=True, exist_ok=True)
        cmd = [npm, "install", "--prefix", str(prefix), "--no-audit", "--no-fund", "--loglevel=error", PACKAGE]
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        except subprocess.TimeoutExpired:
            raise Unavailable(f"npm install {PACKAGE} did not finish in 600 s") from None
        if done.returncode != 0 or not entry.is_file():
            last = (done.stderr.strip().splitlines() or ["no output"])[-1]
            raise Unavailable(f"npm install {PACKAGE} failed: {last}")
    return entry


def version(entry: Path) -> str:
    import json

    try:
        return str(json.loads((entry.parents[1] / "package.json").read_text())["version"])
    except (OSError, ValueError, KeyError):
        return "?"


def server_params(entry: Path, graph_file: Path) -> Any:
    from mcp.client.stdio import StdioServerParameters

    env = {**os.environ, "MEMORY_FILE_PATH": str(graph_file)}
    return StdioServerParameters(command=shutil.which("node") or "node", args=[str(entry)], env=env)


def _xyz(position: Any) -> str:
    return "(" + ", ".join(f"{float(v):.2f}" for v in position) + ")"


def entities(trajectories: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One entity per object (`label (track id)`, type `object`), one observation per session it was seen in:
    'session 5: MOVE, at (x, y, z)' (the event word only where the memory recorded one)."""
    out = []
    for traj in trajectories:
        seen = []
        for point in traj["points"]:
            if not point.get("present") or point.get("position") is None:
                continue
            event = point.get("event")
            what = f"{event}, at" if event and event != "NONE" else "at"
            seen.append(f"session {point['session']}: {what} {_xyz(point['position'])}")
        out.append({"name": f"{traj['label']} ({traj['track_id']})", "entityType": "object", "observations": seen})
    return out
