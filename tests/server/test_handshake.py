"""`ltmem serve` over stdio answers the opening requests from the SDK's kept answers while the SDK loads, and
the SDK still answers every request once: its answer replaces a kept one that differs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from support.processes import INIT, READY

from ltmem.server.handshake import FILE_NAME, Answers, fingerprint, request_key

LIST = {"jsonrpc": "2.0", "id": 2, "method": "tools/list", "params": {}}
CALL = {"jsonrpc": "2.0", "id": 3, "method": "tools/call", "params": {"name": "list_sessions", "arguments": {}}}


def _converse(mem: Path, cache: Path) -> list[dict[str, Any]]:
    """Every message the server writes for the four lines above: read until the three replies came, then the
    rest until it exits at the end of its input."""
    cmd = [sys.executable, "-m", "ltmem", "serve", "--no-preload", "--memory", str(mem)]
    env = {**os.environ, "LTMEM_CACHE_DIR": str(cache)}
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    assert proc.stdin and proc.stdout and proc.stderr
    proc.stdin.write("".join(json.dumps(m) + "\n" for m in (INIT, READY, LIST, CALL)).encode())
    proc.stdin.flush()
    replies: list[dict[str, Any]] = []
    try:
        while {1, 2, 3} - {r.get("id") for r in replies}:
            line = proc.stdout.readline()
            if not line:
                break
            replies.append(json.loads(line))
    finally:
        proc.stdin.close()
        rest, err = proc.stdout.read(), proc.stderr.read()
        proc.wait(timeout=120)
    replies += [json.loads(line) for line in rest.decode().splitlines()]
    assert proc.returncode == 0, err.decode()
    return replies


def _by_id(replies: list[dict[str, Any]]) -> dict[Any, dict[str, Any]]:
    ids = [r.get("id") for r in replies]
    assert sorted(ids) == [1, 2, 3], ids  # each request answered once: the SDK's answer to an early one dropped
    return {r["id"]: r for r in replies}


def test_the_sdk_s_answers_are_kept_and_sent_early_on_the_next_start(
    lab_memory: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    mem, _ = lab_memory
    first = _by_id(_converse(mem, tmp_path))
    kept = json.loads((tmp_path / FILE_NAME).read_text())
    assert kept["fingerprint"] == fingerprint()
    assert kept["results"][request_key(INIT)] == first[1]["result"]
    assert kept["results"][request_key(LIST)] == first[2]["result"]
    assert request_key(CALL) is None  # a tool call is never kept

    # A kept answer that is not the server's any more: sent early (so the early path ran), then replaced.
    kept["results"][request_key(INIT)]["instructions"] = "kept earlier"
    (tmp_path / FILE_NAME).write_text(json.dumps(kept))
    second = _by_id(_converse(mem, tmp_path))
    assert second[1]["result"]["instructions"] == "kept earlier"
    assert second[2] == first[2]
    assert second[3]["result"]["structuredContent"]["sessions"]
    assert Answers(tmp_path / FILE_NAME, fingerprint()).get(request_key(INIT)) == first[1]["result"]


def test_answers_kept_for_other_code_are_not_used(tmp_path: Path) -> None:
    path = tmp_path / FILE_NAME
    path.write_text(json.dumps({"fingerprint": "other", "results": {request_key(LIST): {"tools": []}}}))
    assert Answers(path, fingerprint()).results == {}
    path.write_text("not json")
    assert Answers(path, fingerprint()).results == {}


def test_a_missing_memory_is_one_line_before_serving(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "ltmem", "serve", "--memory", str(tmp_path / "none")]
    done = subprocess.run(cmd, input=json.dumps(INIT).encode() + b"\n", capture_output=True, timeout=60)
    assert done.returncode == 1 and done.stdout == b""
    assert done.stderr.decode().count("\n") == 1 and "no memory at" in done.stderr.decode()


def test_a_memory_that_does_not_open_is_one_line_on_a_pipe_too(tmp_path: Path) -> None:
    (tmp_path / "ltmem.sqlite").write_bytes(b"not a database" * 100)
    cmd = [sys.executable, "-m", "ltmem", "serve", "--memory", str(tmp_path)]
    done = subprocess.run(cmd, input=json.dumps(INIT).encode() + b"\n", capture_output=True, timeout=60)
    err = done.stderr.decode()
    assert done.returncode == 1 and err.count("\n") == 1 and "Traceback" not in err, err
