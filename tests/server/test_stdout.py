"""On stdio, stdout carries the protocol only: every line is one JSON-RPC message, logs go to stderr."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from support.processes import read_replies


def test_stdout_is_pure_json_rpc_and_logs_go_to_stderr(lab_memory: tuple[Path, dict[str, Any]]) -> None:
    mem, _ = lab_memory
    messages = [
        {
            "jsonrpc": "2.0",
            "id": 1,
            "method": "initialize",
            "params": {
                "protocolVersion": "2025-06-18",
                "capabilities": {},
                "clientInfo": {"name": "t", "version": "0"},
            },
        },
        {"jsonrpc": "2.0", "method": "notifications/initialized"},
        {
            "jsonrpc": "2.0",
            "id": 2,
            "method": "tools/call",
            "params": {"name": "get_live", "arguments": {"environment": "attic"}},
        },
        {"jsonrpc": "2.0", "id": 3, "method": "tools/call", "params": {"name": "list_sessions", "arguments": {}}},
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "ltmem", "-v", "serve", "--no-preload", "--memory", str(mem)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdin and proc.stdout and proc.stderr
    proc.stdin.write("".join(json.dumps(m) + "\n" for m in messages).encode())
    proc.stdin.flush()
    replies = read_replies(proc, {2, 3})
    stderr = proc.stderr.read().decode()
    assert replies[2]["result"]["isError"] is True
    assert "unknown environment 'attic'" in replies[2]["result"]["content"][0]["text"]
    assert len(replies[3]["result"]["structuredContent"]["sessions"]) == 10
    assert "attic" in stderr  # the server's own log line, on stderr
