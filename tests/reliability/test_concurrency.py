"""One `ltmem ingest` process writes while real reader processes read: plain readers holding a read-only
store open or reopening it, `ltmem export` and `ltmem tool` calls, and MCP servers over stdio and HTTP.
No reader sees an error ("database is locked" included) and every read shows whole sessions only."""

from __future__ import annotations

import json
import socket
import subprocess
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import anyio
import httpx2
import pytest
from mcp import Client, StdioServerParameters
from mcp.client.streamable_http import streamable_http_client
from reliability._helpers import PYTHON, child_env, clear_chroma_cache, export_text, reference_exports

from ltmem.cli import main
from ltmem.evals.simulate import simulate, write_simulation

SEED = 4242
SESSIONS = 16
TIMEOUT_S = 120.0
TOKEN = "reliability-token-0123456789"
READER = Path(__file__).resolve().parent / "_reader.py"


def summary_of(export_text: str) -> dict[str, Any]:
    """What memory_summary must report for a memory whose export is `export_text`."""
    ex = json.loads(export_text)
    return {
        "sessions": len(ex["sessions"]),
        "tracks": len(ex["tracks"]),
        "event_counts": dict(sorted(Counter(e["type"] for e in ex["events"]).items())),
    }


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Tally:
    """Reads, errors and inconsistent reads per reader, filled from several threads."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.reads: Counter[str] = Counter()
        self.errors: list[str] = []
        self.inconsistent: list[str] = []
        self.seen: dict[str, set[int]] = {}

    def read(self, who: str, k: int | None, ok: bool, detail: str = "") -> None:
        with self.lock:
            self.reads[who] += 1
            if k is not None:
                self.seen.setdefault(who, set()).add(k)
            if not ok:
                self.inconsistent.append(f"{who}: {detail}")

    def error(self, who: str, detail: str) -> None:
        with self.lock:
            self.errors.append(f"{who}: {detail[:300]}")


def cli_loop(name: str, argv: list[str], check: Any, tally: Tally, stop: threading.Event) -> None:
    """Run one short-lived ltmem process after another until `stop`."""
    while not stop.is_set():
        proc = subprocess.run([PYTHON, "-m", "ltmem", *argv], capture_output=True, env=child_env(), timeout=TIMEOUT_S)
        if proc.returncode != 0 or proc.stderr.strip():
            tally.error(name, proc.stderr.decode(errors="replace"))
            continue
        k, ok, detail = check(proc.stdout.decode())
        tally.read(name, k, ok, detail)
        stop.wait(0.2)  # leave the writer some CPU: each run is a whole Python start-up


async def mcp_readers(
    mem: Path, port: int, check: Any, tally: Tally, ready: threading.Event, stop: threading.Event
) -> None:
    stdio = StdioServerParameters(command=PYTHON, args=["-m", "ltmem", "serve", "--memory", str(mem)], env=child_env())
    url = f"http://127.0.0.1:{port}/mcp"
    connected = 0

    async def loop(name: str, client: Client, pause_s: float) -> None:
        nonlocal connected
        first = True
        while first or not stop.is_set():
            try:
                result = await client.call_tool("memory_summary", {})
                if result.is_error:
                    tally.error(name, str(result.content))
                else:
                    k, ok, detail = check(json.dumps(result.structured_content))
                    tally.read(name, k, ok, detail)
            except Exception as exc:  # any failure is reported
                tally.error(name, f"{type(exc).__name__}: {exc}")
            if first:
                first = False
                connected += 1
                if connected == 2:
                    ready.set()
            await anyio.sleep(pause_s)  # stays under the HTTP server's rate limit

    with anyio.fail_after(TIMEOUT_S):
        http = httpx2.AsyncClient(headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30)
        async with (
            Client(stdio, read_timeout_seconds=60) as stdio_client,
            http,
            Client(streamable_http_client(url, http_client=http)) as http_client,
            anyio.create_task_group() as tg,
        ):
            tg.start_soon(loop, "mcp-stdio", stdio_client, 0.01)
            tg.start_soon(loop, "mcp-http", http_client, 0.05)


def wait_for_port(port: int, proc: subprocess.Popen[bytes]) -> None:
    end = time.monotonic() + 60
    while time.monotonic() < end:
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else "server exited"
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.05)
    pytest.fail("the HTTP server did not listen in time")


def test_readers_never_see_errors_or_partial_sessions_while_one_process_ingests(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    result = simulate(SEED, sessions=SESSIONS)
    write_simulation(result, tmp_path / "scene")
    files = sorted((tmp_path / "scene" / "sessions").glob("*.json"))
    reference = reference_exports(files, tmp_path / "reference")
    clear_chroma_cache()
    (tmp_path / "reference.json").write_text(json.dumps(reference), encoding="utf-8")
    summaries = [summary_of(r) for r in reference]
    mem, stop_file = tmp_path / "mem", tmp_path / "stop"
    assert main(["ingest", "-q", "--memory", str(mem), str(files[0])]) == 0  # servers need a memory to open
    clear_chroma_cache()

    def check_export(text: str) -> tuple[int, bool, str]:
        k = len(json.loads(text)["sessions"])
        return k, text.rstrip("\n") == reference[k], f"export with {k} sessions differs from the reference"

    def check_summary(text: str) -> tuple[int, bool, str]:
        got = json.loads(text)
        k = int(got["sessions"])
        want = summaries[k]
        mine = {key: got[key] for key in want}
        return k, mine == want, f"summary at {k} sessions: {mine} != {want}"

    tally, stop, ready = Tally(), threading.Event(), threading.Event()
    port = free_port()
    http_server = subprocess.Popen(
        [PYTHON, "-m", "ltmem", "serve", "--memory", str(mem), "--transport", "http", "--port", str(port)],
        env={**child_env(), "LTMEM_TOKEN": TOKEN},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    readers = [
        subprocess.Popen(
            [PYTHON, str(READER), str(mem), str(tmp_path / "reference.json"), str(stop_file), mode],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=child_env(),
        )
        for mode in ("held", "reopen")
    ]
    threads: list[threading.Thread] = []
    try:
        wait_for_port(port, http_server)
        mcp = threading.Thread(
            target=lambda: anyio.run(mcp_readers, mem, port, check_summary, tally, ready, stop), daemon=True
        )
        mcp.start()
        for r in readers:
            assert r.stdout is not None and r.stdout.readline().strip() == b"ready"
        assert ready.wait(TIMEOUT_S), f"MCP clients did not connect: {tally.errors}"
        threads = [
            threading.Thread(
                target=cli_loop, args=("ltmem export", ["export", "--memory", str(mem)], check_export, tally, stop)
            ),
            threading.Thread(
                target=cli_loop,
                args=(
                    "ltmem tool",
                    ["tool", "memory_summary", "--memory", str(mem), "--compact"],
                    check_summary,
                    tally,
                    stop,
                ),
            ),
        ]
        for t in threads:
            t.start()
        writer = subprocess.run(
            [PYTHON, "-m", "ltmem", "ingest", "-q", "--memory", str(mem), *map(str, files)],
            capture_output=True,
            env=child_env(),
            timeout=TIMEOUT_S,
        )
        assert writer.returncode == 0, writer.stderr.decode()
        time.sleep(0.3)  # a few more reads of the finished memory
    finally:
        stop.set()
        stop_file.touch()
        for t in threads:
            t.join(TIMEOUT_S)
        if threads:
            mcp.join(TIMEOUT_S)
        http_server.terminate()
        http_server.wait(30)
    plain: list[dict[str, Any]] = []
    for r in readers:
        out, err = r.communicate(timeout=TIMEOUT_S)
        plain.append(json.loads(out.decode().strip().splitlines()[-1]))
        assert r.returncode == 0, err.decode()
    for i, p in enumerate(plain):
        tally.reads[f"reader{i}"] += p["reads"]
        tally.seen[f"reader{i}"] = set(p["seen"])
        tally.errors += [f"reader{i}: {e}" for e in p["errors"]]
        tally.inconsistent += [f"reader{i}: {p['mismatches']} mismatching exports"] if p["mismatches"] else []
    assert not tally.errors, tally.errors
    assert not tally.inconsistent, tally.inconsistent
    seen = set().union(*tally.seen.values())
    assert len(seen & set(range(2, SESSIONS))) >= 3, f"readers did not overlap the writer: saw {sorted(seen)}"
    with capsys.disabled():
        print(
            f"\nconcurrency: {len(tally.reads)} readers, {sum(tally.reads.values())} reads during a {SESSIONS}-session"
            f" ingest: {dict(tally.reads)}; distinct session counts seen: {len(seen)}"
        )


def test_two_concurrent_ingests_fail_cleanly_or_succeed_and_never_interleave_sessions(tmp_path: Path) -> None:
    """Not a supported set-up (one writer per memory), but a safe one: the loser stops with one line."""
    result = simulate(SEED + 1, sessions=10)
    write_simulation(result, tmp_path / "scene")
    files = sorted((tmp_path / "scene" / "sessions").glob("*.json"))
    reference = reference_exports(files, tmp_path / "reference")
    clear_chroma_cache()
    mem = tmp_path / "mem"
    assert main(["ingest", "-q", "--memory", str(mem), *map(str, files[:2])]) == 0
    clear_chroma_cache()
    # one writer takes every file, the other only the later ones: without a check inside the write transaction,
    # the second could commit session 6 derived from a state that lacks sessions 3-5
    argvs = [[*map(str, files)], [*map(str, files[5:])]]
    procs = [
        subprocess.Popen(
            [PYTHON, "-m", "ltmem", "ingest", "-q", "--memory", str(mem), *argv],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=child_env(),
        )
        for argv in argvs
    ]
    for p in procs:
        out, err = p.communicate(timeout=TIMEOUT_S)
        text = err.decode()
        assert "Traceback" not in text, text
        assert p.returncode in (0, 1), text
        if p.returncode == 1:
            errors = [line for line in text.splitlines() if line.startswith("ltmem ingest: error:")]
            assert len(errors) == 1, text
    text = export_text(mem)
    assert text is not None
    held = [int(x["index"]) for x in json.loads(text)["sessions"]]
    # whatever got in is exactly an uninterrupted ingest of those sessions (indices may skip: 1, 2, 6, 7, ...)
    alone = reference_exports([files[i - 1] for i in held], tmp_path / "alone")
    clear_chroma_cache()
    assert text == alone[-1], f"the memory holding sessions {held} is not an uninterrupted ingest of them"
    args = ["--replace"] if held != list(range(1, len(held) + 1)) else []
    assert main(["ingest", "-q", "--memory", str(mem), *args, *map(str, files)]) == 0
    assert export_text(mem) == reference[-1]
