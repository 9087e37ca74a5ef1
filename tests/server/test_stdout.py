"""On stdio, stdout carries the protocol only: every line is one JSON-RPC message, logs go to stderr."""

from __future__ import annotations

import json
import selectors
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


def test_stdout_is_pure_json_rpc_and_logs_go_to_stderr(lab_memory: tuple[Path, dict[str, Any]]) -> None:
    mem, _ = lab_memory
    messages = [
        {"jsonrpc": "2.0", "id": 1, "method": "initialize", "params": {
            "protocolVersion": "2025-06-18", "capabilities": {}, "clientInfo": {"name": "t", "version": "0"}}},
        {"jsonrpc": "2.0", "method": "notifications/initialized"},
        {"jsonrpc": "2.0", "id": 2, "method": "tools/call", "params": {"name": "get_live", "arguments": {
            "environment": "attic"}}},
        {"jsonrpc": "2.0", "id": 3, "method": "tools/call", "params": {"name": "list_sessions", "arguments": {}}},
    ]  # fmt: skip
    proc = subprocess.Popen(
        [sys.executable, "-m", "ltmem", "-v", "serve", "--no-preload", "--memory", str(mem)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdin and proc.stdout and proc.stderr
    proc.stdin.write("".join(json.dumps(m) + "\n" for m in messages).encode())
    proc.stdin.flush()
    replies: dict[Any, dict[str, Any]] = {}
    selector = selectors.DefaultSelector()
    selector.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + 60
    try:
        while not {2, 3} <= set(replies) and time.monotonic() < deadline:
            if selector.select(timeout=max(0.0, deadline - time.monotonic())):
                line = proc.stdout.readline()
                if not line:
                    break
                reply = json.loads(line)  # every stdout line is one JSON-RPC message
                replies[reply.get("id")] = reply
    finally:
        proc.stdin.close()
        proc.wait(timeout=30)
    stderr = proc.stderr.read().decode()
    assert replies[2]["result"]["isError"] is True
    assert "unknown environment 'attic'" in replies[2]["result"]["content"][0]["text"]
    assert len(replies[3]["result"]["structuredContent"]["sessions"]) == 10
    assert "attic" in stderr  # the server's own log line, on stderr
