"""A tool call as an MCP client meets it, without the MCP machinery: what `ltmem tool` runs and what the
server's handlers share. Importing the SDK costs ~0.4 s, more than a whole `ltmem tool` call should take."""

from __future__ import annotations

import logging
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import LtMemError
from .memory import Memory
from .registry import ToolSpec

log = logging.getLogger(__name__)


def failure_message(exc: BaseException, store: Any) -> str | None:
    """The text a known failure of a tool shows its caller; None for anything else (a bug)."""
    if isinstance(exc, LtMemError):
        return str(exc)
    if isinstance(exc, sqlite3.DatabaseError):
        from ..store.sqlite import DB_NAME, damaged, is_damage

        if is_damage(exc):
            return str(damaged(getattr(store, "db_path", Path(DB_NAME)), exc))
    return None


@dataclass(frozen=True)
class LocalResult:
    is_error: bool
    data: dict[str, Any] | None
    """The structured result (None on error)."""
    message: str
    """The text the MCP client sees (the error message on error)."""


def call_direct(spec: ToolSpec, memory: Memory, arguments: dict[str, Any]) -> LocalResult:
    """One call with the MCP server's result and error text (`Error executing tool NAME: ...`); a bug keeps
    its text out of the message, as the SDK does, and is logged at debug level."""
    try:
        data, text = spec.run_text(memory, spec.validate(arguments))
    except Exception as exc:
        message = failure_message(exc, memory.store)
        if message is None:
            log.debug("tool %s failed", spec.name, exc_info=True)
            return LocalResult(True, None, f"Error executing tool {spec.name}")
        return LocalResult(True, None, f"Error executing tool {spec.name}: {message}")
    return LocalResult(False, data, text)
