"""`ltmem serve` over stdio: pipes are served by the event loop's own transport (long lines included), and
anything else (a file, a terminal) is left to the SDK's."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from support.processes import INIT, READY, read_replies


def _call(i: int, name: str, args: dict[str, Any]) -> dict[str, Any]:
    return {"jsonrpc": "2.0", "id": i, "method": "tools/call", "params": {"name": name, "arguments": args}}


def test_a_pipe_carries_a_line_longer_than_asyncio_s_default_limit(lab_memory: tuple[Path, dict[str, Any]]) -> None:
    mem, _ = lab_memory
    long = "x" * 200_000  # asyncio's StreamReader refuses lines over 64 KiB unless told otherwise
    lines = [INIT, READY, _call(2, "find_objects", {"query": long}), _call(3, "list_sessions", {})]
    cmd = [sys.executable, "-m", "ltmem", "serve", "--no-preload", "--memory", str(mem)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    assert proc.stdin and proc.stdout
    proc.stdin.write("".join(json.dumps(m) + "\n" for m in lines).encode())
    proc.stdin.flush()
    replies = read_replies(proc, {2, 3})
    assert proc.returncode == 0
    assert replies[2]["result"]["isError"] is True  # the query is over its length bound: refused, and answered
    assert replies[3]["result"]["structuredContent"]["sessions"]


def test_only_pipes_and_sockets_get_the_loop_s_transport(tmp_path: Path) -> None:
    probe = [sys.executable, "-c", "from ltmem.server.stdio import can_serve; print(can_serve())"]
    piped = subprocess.run(probe, stdin=subprocess.PIPE, capture_output=True, text=True, timeout=60)
    assert piped.stdout.strip() == "True", piped.stderr
    requests = tmp_path / "requests.jsonl"
    requests.write_text("{}\n")
    with requests.open("rb") as f:
        from_file = subprocess.run(probe, stdin=f, capture_output=True, text=True, timeout=60)
    assert from_file.stdout.strip() == "False", from_file.stderr
