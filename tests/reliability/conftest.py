"""Reliability tests run without any LTMEM_* setting of the caller (no LLM endpoint, no Chroma URL)."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(autouse=True)
def _no_llm_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for key in list(os.environ):
        if key.startswith("LTMEM_"):
            monkeypatch.delenv(key)
