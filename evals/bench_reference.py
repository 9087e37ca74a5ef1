"""LT-Mem's MCP server side by side with the reference memory server on the same simulated scene, and the
start-up cost of the question path (`ltmem ask`, `ltmem tool`). Prints figures; asserts nothing.

Both servers run over stdio under the same Python MCP client. Each question is one call on each side: ours the
tool an agent would pick, the reference's the `search_nodes` or `read_graph` call that finds the same facts in
its graph. Tokens are the WordPiece tokens of the result text the model reads (ltmem.tools.tokens).
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SEED = 1
SESSIONS = 10
HANDSHAKES = 5


@dataclass(frozen=True)
class Question:
    text: str
    ours: tuple[str, dict[str, Any]]
    reference: tuple[str, dict[str, Any]]


@dataclass(frozen=True)
class Timing:
    p50_ms: float
    p95_ms: float
    tokens: int


def scene_memory(root: Path, objects: int) -> Path:
    """The simulated lab with `objects` objects over 10 sessions, ingested once into `root` and reused."""
    from ..store.schema import SCHEMA_VERSION

    folder = root / f"lab-{objects}-seed{SEED}-schema{SCHEMA_VERSION}"  # a newer ltmem builds its own
    mem = folder / "memory"
    if (folder / "done").is_file():
        return mem
    # An unfinished build of ours holds only what we write there; anything else is not ours to remove.
    if folder.is_symlink() or (folder.exists() and {p.name for p in folder.iterdir()} - {"scene", "memory"}):
        from ..errors import InputError

        raise InputError(f"{folder} holds files the benchmark did not write: move them away or remove it yourself")
    shutil.rmtree(folder, ignore_errors=True)
    from ..commands.shipped import Ingestor
    from ..ingestion.ingestor import load_all
    from ..store.sqlite import SqliteStore
    from ..store.vectors import ChromaIndex
    from .simulate import simulate, write_simulation

    result = simulate(SEED, scene="lab", objects=objects, sessions=SESSIONS)
    paths = [p for p in write_simulation(result, folder / "scene") if p.parent.name == "sessions"]
    with SqliteStore(mem) as store:
        Ingestor(store, index=ChromaIndex(mem)).ingest(load_all(paths))
    (folder / "done").touch()
    return mem


def _call(memory: Any, name: str, args: dict[str, Any]) -> dict[str, Any]:
    from ..tools import registry

    spec = registry.get(name)
    return spec.run(memory, spec.validate(args))


def scene_facts(mem: Path) -> tuple[list[Question], list[dict[str, Any]], list[str]]:
    """The questions, the reference server's entities, and the ask questions for one memory."""
    from ..store.sqlite import SqliteStore
    from ..tools.memory import Memory
    from . import reference_server

    with SqliteStore(mem, read_only=True) as store:
        memory = Memory(store)
        snap = memory.snapshot(None)
        tracks = sorted(snap.tracks, key=lambda t: t.track_id)
        unique = [t for t in tracks if sum(u.label == t.label for u in tracks) == 1] or tracks
        mover = max(unique, key=lambda t: t.move_count)
        steady = min(unique, key=lambda t: (t.change_count, t.move_count))
        trajectories = [_call(memory, "get_trajectory", {"object": t.track_id}) for t in tracks]
        last = snap.session_indices[-1]
        mid = snap.session_indices[len(snap.session_indices) // 2]
    m, s = mover.track_id, steady.track_id

    def search(track: Any) -> tuple[str, dict[str, Any]]:
        return "search_nodes", {"query": track.label}

    graph: tuple[str, dict[str, Any]] = ("read_graph", {})
    changes = ["APPEAR", "DISAPPEAR", "MOVE", "REAPPEAR"]
    questions = [
        Question(f"Where is the {mover.label} now?", ("get_live", {"object": m}), search(mover)),
        Question(
            f"How many times did the {mover.label} move?",
            ("answer_query", {"type": "move_count", "object": m}),
            search(mover),
        ),
        Question(
            f"When did the {mover.label} first appear?",
            ("answer_query", {"type": "first_appearance", "object": m}),
            search(mover),
        ),
        Question(
            f"What happened to the {mover.label} in session {mid}?",
            ("list_events", {"object": m, "session_from": mid, "session_to": mid}),
            search(mover),
        ),
        Question(
            f"Was the {mover.label} in the same place in S1 and S{last}?",
            ("compare_sessions", {"object": m, "session_a": 1, "session_b": last}),
            search(mover),
        ),
        Question(
            f"Can I use the {steady.label} as a landmark?",
            ("answer_query", {"type": "landmark", "object": s}),
            search(steady),
        ),
        Question("Which object moved most frequently?", ("volatility_rank", {"by": "moves", "top_n": 3}), graph),
        Question(
            f"What changed in session {mid}?",
            ("list_events", {"session_from": mid, "session_to": mid, "types": changes}),
            graph,
        ),
        Question("Every event (first page, unfiltered)", ("list_events", {}), graph),
    ]
    ask = [  # worded unlike the router's prototypes, so that the sentence model runs on each
        "What gets moved around the most?",
        f"How often has the {mover.label} been moved?",
        f"When was the {mover.label} seen for the first time?",
        f"Is the {mover.label} in the same spot in S1 and S{last}?",
        f"Where's the {steady.label} at the moment?",
    ]
    return questions, reference_server.entities(trajectories), ask


def _result_text(result: Any) -> str:
    return "".join(getattr(c, "text", "") for c in result.content)


async def _measure(params: Any, questions: list[Question], side: str, repeat: int, load: Any) -> list[Timing]:
    from mcp import Client

    from ..tools.tokens import count_tokens

    out = []
    async with Client(params, read_timeout_seconds=120) as client:
        if load is not None:
            created = await client.call_tool("create_entities", {"entities": load})
            if created.is_error:
                raise RuntimeError(f"the reference server refused the scene: {_result_text(created)[:200]}")
        for q in questions:
            name, args = q.ours if side == "ours" else q.reference
            for _ in range(3):
                result = await client.call_tool(name, args)
            if result.is_error:
                raise RuntimeError(f"{side} {name} {args}: {_result_text(result)[:300]}")
            samples = []
            for _ in range(repeat):
                t = time.perf_counter()
                await client.call_tool(name, args)
                samples.append((time.perf_counter() - t) * 1000)
            samples.sort()
            p95 = samples[min(len(samples) - 1, int(0.95 * len(samples)))]
            out.append(Timing(statistics.median(samples), p95, count_tokens(_result_text(result))))
    return out


def raw_p50s(params: Any, questions: list[Question], side: str, repeat: int) -> list[float]:
    """p50 (ms) per question over the same stdio, from a bare JSON-RPC client: the server and the pipe alone,
    without the SDK client's own work (it validates each result against the tool's output schema with
    jsonschema, which costs more the richer the schema and the longer the result)."""
    import json

    cmd = [params.command, *params.args]
    proc = subprocess.Popen(
        cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=params.env
    )
    assert proc.stdin is not None and proc.stdout is not None
    ids = iter(range(1, 10**9))

    def send(message: dict[str, Any]) -> None:
        assert proc.stdin is not None
        proc.stdin.write((json.dumps(message) + "\n").encode())
        proc.stdin.flush()

    def request(method: str, params: dict[str, Any]) -> None:
        assert proc.stdout is not None
        i = next(ids)
        send({"jsonrpc": "2.0", "id": i, "method": method, "params": params})
        while json.loads(proc.stdout.readline()).get("id") != i:  # skips notifications
            pass

    out = []
    try:
        request(
            "initialize",
            {"protocolVersion": "2025-06-18", "capabilities": {}, "clientInfo": {"name": "bench", "version": "0"}},
        )
        send({"jsonrpc": "2.0", "method": "notifications/initialized"})
        for q in questions:
            name, args = q.ours if side == "ours" else q.reference
            for _ in range(3):
                request("tools/call", {"name": name, "arguments": args})
            samples = []
            for _ in range(repeat):
                t = time.perf_counter()
                request("tools/call", {"name": name, "arguments": args})
                samples.append((time.perf_counter() - t) * 1000)
            out.append(statistics.median(samples))
    finally:
        proc.stdin.close()
        proc.wait(timeout=60)
    return out


async def _handshake(params: Any, call: tuple[str, dict[str, Any]]) -> tuple[float, float]:
    """Seconds from spawn to initialized with `tools/list` answered (what a client waits for before it can offer
    the tools), and from spawn to the answer of a first tool call (`call`)."""
    from mcp import Client

    t = time.perf_counter()
    async with Client(params, read_timeout_seconds=120) as client:
        await client.list_tools()
        ready = time.perf_counter() - t
        await client.call_tool(*call)
        first = time.perf_counter() - t
    return ready, first


def _handshakes(params: Any, call: tuple[str, dict[str, Any]]) -> tuple[float, float]:
    """Medians over HANDSHAKES starts of `_handshake`."""
    import anyio

    runs = [anyio.run(_handshake, params, call) for _ in range(HANDSHAKES)]
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)


def _ours(mem: Path, env: dict[str, str]) -> Any:
    from mcp.client.stdio import StdioServerParameters

    return StdioServerParameters(command=sys.executable, args=["-m", "ltmem", "serve", "--memory", str(mem)], env=env)


_MEASURE = """
import os, subprocess, sys, time
t = time.perf_counter()
proc = subprocess.Popen(sys.argv[1:], stderr=subprocess.DEVNULL)
_, status, usage = os.wait4(proc.pid, 0)
print(f"MEASURED {time.perf_counter() - t} {usage.ru_maxrss} {os.waitstatus_to_exitcode(status)}", file=sys.stderr)
"""


def measured_run(cmd: list[str], env: dict[str, str]) -> tuple[float, float, int]:
    """Wall seconds, peak RSS (MB) and exit code of one run of `cmd`. A small Python process starts it and
    waits for it: a child forked straight from this one would count this process's memory in its peak."""
    done = subprocess.run([sys.executable, "-c", _MEASURE, *cmd], capture_output=True, text=True, env=env)
    line = next((x for x in done.stderr.splitlines() if x.startswith("MEASURED ")), None)
    if line is None:
        raise RuntimeError(f"could not measure {cmd}: {done.stderr[-300:]}")
    wall, rss_kb, code = line.split()[1:]
    return float(wall), int(rss_kb) / 1024, int(code)


def cli_figures(mem: Path, ask: list[str], runs: int, cache: Path) -> None:
    """`ltmem ask` on questions new to the vector cache (each run gets a copy of a cache that holds only the
    router's prototypes, the labels and one other question), and `ltmem tool`."""
    ltmem = [sys.executable, "-m", "ltmem"]
    base = cache / "base"
    cold = measured_run(
        [*ltmem, "ask", "--memory", str(mem), "Where did the things end up?"],
        {**os.environ, "LTMEM_CACHE_DIR": str(base)},
    )
    walls, rss, failed = [], [], 0
    for r in range(runs):
        for i, question in enumerate(ask):
            fresh = cache / f"run-{r}-{i}"
            shutil.copytree(base, fresh)
            env = {**os.environ, "LTMEM_CACHE_DIR": str(fresh)}
            wall, peak, code = measured_run([*ltmem, "ask", "--memory", str(mem), question], env)
            walls.append(wall)
            rss.append(peak)
            failed += code != 0
    print(
        f"  ltmem ask (deterministic), {len(walls)} runs of {len(ask)} questions new to the vector cache: wall "
        f"median {statistics.median(walls):.2f} s (max {max(walls):.2f}), peak RSS median "
        f"{statistics.median(rss):.0f} MB (max {max(rss):.0f}); {failed} exited non-zero"
    )
    again = [measured_run([*ltmem, "ask", "--memory", str(mem), ask[0]], env)[0] for _ in range(runs)]
    print(f"  ltmem ask, a question asked before: wall median {statistics.median(again):.2f} s")
    print(f"  ltmem ask, first run on an empty vector cache: {cold[0]:.2f} s, {cold[1]:.0f} MB")
    tool_walls, tool_rss = [], []
    for _ in range(max(5, runs)):
        wall, peak, code = measured_run(
            [*ltmem, "tool", "get_live", "--memory", str(mem), "--args", '{"object": "T0001"}'], env
        )
        tool_walls.append(wall)
        tool_rss.append(peak)
    print(
        f"  ltmem tool get_live, {len(tool_walls)} runs: wall median {statistics.median(tool_walls):.2f} s "
        f"(max {max(tool_walls):.2f}), peak RSS median {statistics.median(tool_rss):.0f} MB"
    )


def run_side_by_side(sizes: list[int], *, repeat: int = 50, runs: int = 3, reference: bool = True) -> int:
    import anyio

    from ..tools.cachedir import cache_dir
    from ..tools.tokens import TOKENIZER
    from . import reference_server

    root = Path(tempfile.gettempdir()) / "ltmem-bench-scenes"
    work = Path(tempfile.mkdtemp(prefix="ltmem-bench-"))
    env = {**os.environ, "LTMEM_CACHE_DIR": str(work / "warm")}
    entry: Path | None = None
    if reference:
        try:
            entry = reference_server.install(cache_dir())
        except reference_server.Unavailable as exc:
            print(f"reference server: skipped ({exc})")
    else:
        print("reference server: skipped (--no-reference)")
    load = os.getloadavg()[0]
    print(
        f"{os.cpu_count()} cores, load average {load:.1f} at start; {repeat} calls per question after 3 "
        f"warm-up calls; tokens: {TOKENIZER}"
    )
    if entry is not None:
        print(f"reference: {reference_server.PACKAGE} {reference_server.version(entry)} (node)")
    try:
        for n in sizes:
            mem = scene_memory(root, n)
            questions, entities, ask = scene_facts(mem)
            print(f"\nscene: simulated lab, {n} objects, {SESSIONS} sessions (seed {SEED}); memory {mem}")
            ours = anyio.run(_measure, _ours(mem, env), questions, "ours", repeat, None)
            raw = raw_p50s(_ours(mem, env), questions, "ours", repeat)
            ref: list[Timing | None] = [None] * len(questions)
            raw_ref: list[float] | None = None
            hs_ref: tuple[float, float] | None = None
            if entry is not None:
                graph = work / f"graph-{n}.jsonl"
                params = reference_server.server_params(entry, graph)
                try:
                    ref = list(anyio.run(_measure, params, questions, "reference", repeat, entities))
                    raw_ref = raw_p50s(params, questions, "reference", repeat)  # the graph file is loaded by now
                    hs_ref = _handshakes(params, questions[0].reference)
                except Exception as exc:  # noqa: BLE001 (a baseline that fails is reported, not fatal)
                    print(f"reference server: failed at {n} objects ({type(exc).__name__}: {exc}); column skipped")
                    ref, raw_ref, hs_ref = [None] * len(questions), None, None
            hs = _handshakes(_ours(mem, env), questions[0].ours)
            _table(questions, ours, ref)
            _raw_table(questions, raw, raw_ref)
            line = f"  handshake (spawn to initialized and tools/list answered), median of {HANDSHAKES}: "
            line += f"ltmem {hs[0]:.2f} s"
            line += f", reference {hs_ref[0]:.2f} s" if hs_ref else ""
            line += f"; spawn to the first call answered ({questions[0].ours[0]}): ltmem {hs[1]:.2f} s"
            line += f", reference {hs_ref[1]:.2f} s" if hs_ref else ""
            print(line)
            if n == sizes[0]:
                cli_figures(mem, ask, runs, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"\nload average {os.getloadavg()[0]:.1f} at the end")
    return 0


def _table(questions: list[Question], ours: list[Timing], ref: list[Timing | None]) -> None:
    w = max(len(q.text) for q in questions) + 2
    print(
        f"  {'question':<{w}}{'ltmem call':<18}{'p50':>7}{'p95':>7}{'tokens':>8}   "
        f"{'reference call':<15}{'p50':>7}{'p95':>7}{'tokens':>8}   (ms)"
    )
    for q, a, b in zip(questions, ours, ref, strict=True):
        right = f"{q.reference[0]:<15}{b.p50_ms:>7.2f}{b.p95_ms:>7.2f}{b.tokens:>8}" if b else "-"
        print(f"  {q.text:<{w}}{q.ours[0]:<18}{a.p50_ms:>7.2f}{a.p95_ms:>7.2f}{a.tokens:>8}   {right}")
    core = slice(0, len(questions) - 1)  # the unfiltered event list is shown, not summed
    mine = sum(t.tokens for t in ours[core])
    p50s = statistics.median(t.p50_ms for t in ours)
    summary = f"  tokens over the first {len(ours) - 1} questions: ltmem {mine}"
    if all(ref):
        theirs = sum(t.tokens for t in ref[core] if t)
        summary += f", reference {theirs} ({theirs / max(mine, 1):.1f}x ours)"
        summary += f"; median of the p50s: ltmem {p50s:.2f} ms, reference "
        summary += f"{statistics.median(t.p50_ms for t in ref if t):.2f} ms"
    else:
        summary += f"; median of the p50s: ltmem {p50s:.2f} ms"
    print(summary)


def _raw_table(questions: list[Question], ours: list[float], ref: list[float] | None) -> None:
    print("  p50 (ms) from a bare JSON-RPC client (server and pipe only, no result validation):")
    w = max(len(q.text) for q in questions) + 2
    for i, q in enumerate(questions):
        right = f"   reference {ref[i]:>7.2f}" if ref else ""
        print(f"    {q.text:<{w}}ltmem {ours[i]:>7.2f}{right}")
    line = f"    median: ltmem {statistics.median(ours):.2f}"
    if ref:
        line += f", reference {statistics.median(ref):.2f}"
    print(line)
