"""Fixtures for the MCP server tests: one real simulated memory per test session."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest

_TESTS = str(Path(__file__).resolve().parents[1])
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)


@pytest.fixture(scope="session")
def lab_memory() -> tuple[Path, dict[str, Any]]:
    from support.memories import shared_memory

    return shared_memory(seed=7)
