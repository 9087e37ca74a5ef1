"""Where LT-Mem keeps its caches (encoded texts, the MCP server's kept answers): importing it loads nothing."""

from __future__ import annotations

import os
from pathlib import Path

CACHE_ENV = "LTMEM_CACHE_DIR"


def cache_dir() -> Path:
    """$LTMEM_CACHE_DIR, else $XDG_CACHE_HOME/ltmem, else ~/.cache/ltmem."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ltmem"
