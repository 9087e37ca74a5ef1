"""Child processes of the tests (servers): stop them within a bounded wait."""

from __future__ import annotations

import subprocess
from typing import Any


def stop(proc: subprocess.Popen[Any]) -> None:
    """SIGTERM, then SIGKILL if the process has not exited within 10 s."""
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)


def read_replies(proc: subprocess.Popen[bytes], ids: set[Any], timeout_s: float = 60) -> dict[Any, dict[str, Any]]:
    """JSON-RPC replies from a stdio server's stdout, by id, until those `ids` have come (or the deadline, or EOF);
    then stdin is closed and the server waited for. Every stdout line must be one JSON message."""
    import json
    import selectors
    import time

    assert proc.stdin and proc.stdout
    replies: dict[Any, dict[str, Any]] = {}
    selector = selectors.DefaultSelector()
    selector.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    try:
        while not ids <= set(replies) and time.monotonic() < deadline:
            if selector.select(timeout=max(0.0, deadline - time.monotonic())):
                line = proc.stdout.readline()
                if not line:
                    break
                reply = json.loads(line)
                replies[reply.get("id")] = reply
    finally:
        proc.stdin.close()
        proc.wait(timeout=30)
    return replies


INIT = {
    "jsonrpc": "2.0",
    "id": 1,
    "method": "initialize",
    "params": {"protocolVersion": "2025-06-18", "capabilities": {}, "clientInfo": {"name": "t", "version": "0"}},
}
"""A client's opening request over stdio (JSON-RPC), and the notification that follows its answer."""
READY = {"jsonrpc": "2.0", "method": "notifications/initialized"}
