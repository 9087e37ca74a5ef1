"""Every registered tool is documented in docs/querying.md, with each of its inputs."""

from __future__ import annotations

import re
from pathlib import Path

from ltmem.tools import registry

SECTION = Path(__file__).resolve().parents[2] / "docs" / "querying.md"


def _entries() -> dict[str, str]:
    text = SECTION.read_text(encoding="utf-8")
    tools_part = text.split("## Tools", 1)[1].split("\n## ", 1)[0]
    parts = re.split(r"^- `([a-z_]+)` — ", tools_part, flags=re.M)
    return {parts[i]: parts[i + 1] for i in range(1, len(parts) - 1, 2)}


def test_every_registered_tool_is_documented_with_its_inputs() -> None:
    entries = _entries()
    assert list(entries) == [t.name for t in registry.TOOLS]
    for spec in registry.TOOLS:
        for param in spec.input_schema["properties"]:
            assert f"`{param}`" in entries[spec.name], (spec.name, param)
        assert "Returns" in entries[spec.name]


def test_the_section_has_client_config_inspector_ask_and_llm_variables() -> None:
    text = SECTION.read_text(encoding="utf-8")
    for needle in ('"mcpServers"', "@modelcontextprotocol/inspector", "ltmem ask", "LTMEM_LLM_BASE_URL", "LTMEM_TOKEN"):
        assert needle in text
