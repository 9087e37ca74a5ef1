"""Fixtures for the MCP server tests: one real simulated memory per test session."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest


@pytest.fixture(scope="session")
def lab_memory() -> tuple[Path, dict[str, Any]]:
    from support.memories import shared_memory

    return shared_memory(seed=7)
