"""Helpers for the reliability tests: child-process environments and exports."""

from __future__ import annotations

import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PYTHON = sys.executable


def child_env() -> dict[str, str]:
    """Environment for `python -m ltmem` children: unbuffered output, no telemetry, no LLM endpoint."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("LTMEM_")}
    env.update(PYTHONUNBUFFERED="1", ANONYMIZED_TELEMETRY="False", HF_HUB_OFFLINE="1", TRANSFORMERS_OFFLINE="1")
    return env


def export_text(mem: Path) -> str | None:
    """The memory's export (None when there is no memory yet)."""
    from ltmem.store.sqlite import DB_NAME, SqliteStore

    if not (mem / DB_NAME).exists():
        return None
    with SqliteStore(mem, read_only=True) as store:
        return store.export().model_dump_json(by_alias=True, indent=1)
