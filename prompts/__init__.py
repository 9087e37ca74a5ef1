"""Prompts shipped with LT-Mem (agent system prompt, judge prompt), read as package data."""

from __future__ import annotations

from functools import cache
from importlib import resources

PROMPTS = ("agent", "judge", "prior")
"""Prompt names; each is a Markdown file `<name>.md` in this package."""


@cache
def load(name: str) -> str:
    """The text of prompt `name` (one of PROMPTS)."""
    if name not in PROMPTS:
        raise KeyError(f"unknown prompt {name!r}; known: {', '.join(PROMPTS)}")
    return resources.files(__name__).joinpath(f"{name}.md").read_text(encoding="utf-8").strip()
