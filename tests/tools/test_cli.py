"""`ltmem tools` and `ltmem tool` end to end on a real memory (subprocesses)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ltmem.tools import registry


@pytest.fixture(scope="module")
def memory() -> tuple[Path, dict]:
    from support.memories import shared_memory

    return shared_memory(seed=7)


def ltmem(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ltmem", *args], capture_output=True, text=True, timeout=120)


def test_tools_lists_every_tool_with_its_schema() -> None:
    out = ltmem("tools", "--json")
    assert out.returncode == 0
    doc = json.loads(out.stdout)
    assert [t["name"] for t in doc] == [t.name for t in registry.TOOLS]
    assert all(t["input_schema"]["type"] == "object" for t in doc)
    plain = ltmem("tools")
    assert plain.returncode == 0 and "get_live(object?: string" in plain.stdout


def test_tool_prints_the_structured_result(memory: tuple[Path, dict]) -> None:
    mem, truth = memory
    labels = [o["label"] for o in truth["objects"]]
    label = next(lab for lab in labels if labels.count(lab) == 1)
    out = ltmem("tool", "get_trajectory", "--memory", str(mem), "--args", json.dumps({"object": label}))
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["label"] == label and len(doc["points"]) == truth["sessions"]


def test_tool_errors_exit_nonzero_with_the_mcp_message(memory: tuple[Path, dict]) -> None:
    mem, _ = memory
    out = ltmem("tool", "get_live", "--memory", str(mem), "--args", '{"environment": "attic"}')
    assert out.returncode == 1 and out.stdout == ""
    assert out.stderr.startswith("Error executing tool get_live: unknown environment 'attic'")
    bad = ltmem("tool", "get_live", "--memory", str(mem), "--args", "{not json")
    assert bad.returncode == 1 and "--args" in bad.stderr
    unknown = ltmem("tool", "drop_tables", "--memory", str(mem))
    assert unknown.returncode == 1 and "unknown tool 'drop_tables'" in unknown.stderr
