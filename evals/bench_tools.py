"""Benchmark of the query tools (`ltmem bench --tools`). Prints figures; not a test.

    .venv/bin/python -m ltmem.evals.bench_tools [--objects 12,120] [--repeat 50] [--no-reference]
    .venv/bin/python -m ltmem.evals.bench_tools --synthetic [--memory DIR] [--tracks 10000] [--repeat 200]

By default, side by side with the MCP reference memory server on simulated scenes (ltmem.evals.bench_reference):
per question both servers' p50 / p95 over stdio and the result tokens, the handshake of both, and the wall time
and peak memory of `ltmem ask` and `ltmem tool`. `--synthetic`: p50 / p99 per tool in-process and over MCP
stdio on a memory of 10,000 tracks and 100,000 events, built once with the store's write API (one event per
track and session) and reused on later runs, and tokens per question for the LLM path.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..store.location import PgLocation

COLOURS = ("red", "green", "blue", "white", "black", "brown", "grey", "yellow", "orange", "purple")
NOUNS = (
    "chair",
    "table",
    "box",
    "basket",
    "bag",
    "lamp",
    "bin",
    "cart",
    "monitor",
    "crate",
    "shelf",
    "stool",
    "bottle",
    "backpack",
    "printer",
    "sofa",
    "desk",
    "bucket",
    "ladder",
    "fan",
)


def build_memory(path: Path, tracks: int, sessions: int, seed: int = 0) -> float:
    """A synthetic memory: `tracks` tracks, one event per track and session (APPEAR first, then mostly NONE,
    some MOVE, DISAPPEAR, REAPPEAR). Returns the build time in seconds."""
    from ..memory.engine import SessionOutcome
    from ..memory.integrity import IntegrityCheck
    from ..memory.state import EnvironmentState, TrackState
    from ..models import Event, EventType, IntegrityStatus, SessionRecord, Status
    from ..store.sqlite import SqliteStore

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    env = "bench"
    state = EnvironmentState(environment=env)
    labels = [f"{c} {n}" for c in COLOURS for n in NOUNS]
    for i in range(tracks):
        tid = state.new_track_id()
        v = float(rng.uniform(0.02, 0.95))
        pos = tuple(float(x) for x in rng.uniform(0, 100, 3))
        state.tracks[tid] = TrackState(tid, labels[i % len(labels)], 1, v, v, Status.PRESENT, pos, 1)  # type: ignore[arg-type]
    with SqliteStore(path) as store:
        for k in range(1, sessions + 1):
            events: list[Event] = []
            counts: dict[str, int] = {}
            for t in state.tracks.values():
                roll = rng.random()
                prev = t.position
                if k == 1:
                    etype = EventType.APPEAR
                elif t.status is Status.ABSENT:
                    etype = EventType.REAPPEAR if roll < 0.5 else EventType.NONE
                elif roll < t.volatility * 0.3:
                    etype = EventType.MOVE
                elif roll > 0.97:
                    etype = EventType.DISAPPEAR
                else:
                    etype = EventType.NONE
                if etype in (EventType.MOVE, EventType.REAPPEAR):
                    t.position = tuple(float(x) for x in rng.uniform(0, 100, 3))  # type: ignore[assignment]
                if etype is EventType.DISAPPEAR:
                    t.status = Status.ABSENT
                elif etype is not EventType.NONE or t.status is Status.PRESENT:
                    t.status = Status.PRESENT
                    t.last_seen_session = k
                    counts[t.label] = counts.get(t.label, 0) + 1
                if etype is not EventType.NONE:
                    t.change_count += 1
                if etype is EventType.MOVE:
                    t.move_count += 1
                disp = None if prev is None or t.position is None else math.dist(prev, t.position)
                events.append(
                    Event(
                        environment=env,
                        session=k,
                        track_id=t.track_id,
                        type=etype,
                        position=t.position if t.status is Status.PRESENT else None,
                        previous_position=prev if etype is not EventType.APPEAR else None,
                        displacement_m=disp if etype is EventType.MOVE else None,
                    )
                )
            state.last_session = state.last_applied_session = k
            record = SessionRecord(environment=env, index=k, id=f"S{k}", observations=sum(counts.values()))
            outcome = SessionOutcome(
                state=state,
                record=record,
                events=events,
                observations=[],
                volatility=[(t.track_id, k, t.volatility) for t in state.tracks.values()],
                label_counts=counts,
                integrity=IntegrityCheck(IntegrityStatus.UNVERIFIABLE, 0),
                changed_tracks=set(state.tracks),
            )
            with store.transaction() as conn:
                store.apply(conn, outcome, {"bench": k}, f"bench-{k}", None)
    return time.perf_counter() - t0


def percentiles(samples_s: list[float]) -> tuple[float, float]:
    ms = sorted(s * 1000 for s in samples_s)
    p99 = ms[min(len(ms) - 1, math.ceil(0.99 * len(ms)) - 1)]
    return statistics.median(ms), p99


def cases(memory: Any) -> dict[str, dict[str, Any]]:
    snap = memory.snapshot(None)
    track = snap.tracks[len(snap.tracks) // 2]
    mover = max(snap.tracks[:2000], key=lambda t: t.move_count)
    return {
        "get_live": {"object": track.track_id},
        "get_live(as_of)": {"object": track.track_id, "as_of_session": 5},
        "get_live(page)": {"limit": 100},
        "list_events": {"limit": 50},
        "list_events(object)": {"object": mover.track_id},
        "get_trajectory": {"object": mover.track_id},
        "volatility_rank": {"top_n": 10},
        "compare_sessions": {"object": mover.track_id, "session_a": 1, "session_b": 10},
        "find_objects": {"query": "the green basket near the red chair", "top_k": 5},
        "session_stats": {},
        "list_sessions": {},
        "memory_summary": {},
        "answer_query": {"type": "move_count", "object": mover.track_id},
    }


def tool_name(case: str) -> str:
    return case.split("(")[0]


def bench_in_process(mem: Path | PgLocation, repeat: int) -> dict[str, tuple[float, float]]:
    from ..store.opening import open_store
    from ..tools import registry
    from ..tools.memory import Memory

    store = open_store(mem, read_only=True)
    memory = Memory(store)
    out = {}
    for case, args in cases(memory).items():
        spec = registry.get(tool_name(case))
        for _ in range(3):
            spec(memory, args)  # warm caches (snapshot, label embeddings, the sentence model)
        samples = []
        for _ in range(repeat):
            t = time.perf_counter()
            registry.compact_json(spec(memory, args))
            samples.append(time.perf_counter() - t)
        out[case] = percentiles(samples)
    store.close()
    return out


def bench_stdio(mem: Path, repeat: int) -> dict[str, tuple[float, float]]:
    import anyio
    from mcp import Client
    from mcp.client.stdio import StdioServerParameters

    from ..store.sqlite import SqliteStore
    from ..tools.memory import Memory

    store = SqliteStore(mem, read_only=True)
    case_args = cases(Memory(store))
    store.close()
    params = StdioServerParameters(
        command=sys.executable, args=["-m", "ltmem", "serve", "--no-preload", "--memory", str(mem)]
    )

    async def go() -> dict[str, tuple[float, float]]:
        out = {}
        async with Client(params, read_timeout_seconds=120) as client:
            for case, args in case_args.items():
                for _ in range(3):
                    await client.call_tool(tool_name(case), args)
                samples = []
                for _ in range(repeat):
                    t = time.perf_counter()
                    result = await client.call_tool(tool_name(case), args)
                    samples.append(time.perf_counter() - t)
                    if result.is_error:
                        raise RuntimeError(f"{case}: {result.content}")
                out[case] = percentiles(samples)
        return out

    return anyio.run(go)


def tokens(text: str) -> int:
    """A tokenizer-free estimate: about 4 characters per token for English and JSON."""
    return math.ceil(len(text) / 4)


def wordpiece_tokens(text: str) -> int:
    """A second estimate: the bundled all-MiniLM-L6-v2 WordPiece tokenizer (offline)."""
    from ..tools.tokens import count_tokens

    return count_tokens(text)


def llm_tokens(mem: Path) -> list[tuple[str, int, int, int]]:
    """Tokens per question on the LLM path: (question, one-turn, two-turn) where one turn is system prompt + tool
    schemas + question + the answer_query call, and two turns add a `find_objects` round (schemas resent)."""
    from .. import prompts
    from ..store.sqlite import SqliteStore
    from ..tools import registry
    from ..tools.ask import AGENT_TOOLS, SUBMIT_TOOL
    from ..tools.memory import Memory

    store = SqliteStore(mem, read_only=True)
    memory = Memory(store)
    snap = memory.snapshot(None)
    mover = max(snap.tracks[:2000], key=lambda t: t.move_count)
    schema_text = json.dumps([*registry.openai_tools(AGENT_TOOLS, drop=("environment",)), SUBMIT_TOOL])
    fixed = tokens(prompts.load("agent")) + tokens(schema_text) + 40  # + environment line and message framing
    wp_fixed = wordpiece_tokens(prompts.load("agent")) + wordpiece_tokens(schema_text) + 40
    questions = [
        (f"How many times did {mover.track_id} move?", {"type": "move_count", "object": mover.track_id}),
        (
            f"What happened to {mover.track_id} at Session 6?",
            {"type": "event_at", "object": mover.track_id, "sessions": [6]},
        ),
        ("Which object moved most frequently?", {"type": "most_moved"}),
        (f"Where has {mover.track_id} been across all sessions?", {"type": "trajectory", "object": mover.track_id}),
    ]
    out = []
    for question, call in questions:
        completion = tokens(json.dumps(call)) + 10
        one = fixed + tokens(question) + completion
        found = registry.compact_json(registry.get("find_objects")(memory, {"query": mover.label, "top_k": 5}))
        two = one + fixed + tokens(question) + tokens(found) + completion
        wp_one = wp_fixed + wordpiece_tokens(question) + wordpiece_tokens(json.dumps(call)) + 10
        out.append((question, one, two, wp_one))
    store.close()
    return out


def main_synthetic(args: argparse.Namespace) -> int:
    from ..store.sqlite import SqliteStore

    if not (args.memory / "ltmem.sqlite").exists():
        print(f"building {args.tracks} tracks x {args.sessions} sessions in {args.memory} ...", flush=True)
        print(f"  built in {build_memory(args.memory, args.tracks, args.sessions):.1f} s")
    with SqliteStore(args.memory, read_only=True) as store:
        n_tracks = len(store.tracks("bench"))
        n_events = len(store.events("bench"))
    print(f"memory: {n_tracks} tracks, {n_events} events, {args.sessions} sessions; {args.repeat} calls per tool\n")
    local = bench_in_process(args.memory, args.repeat)
    remote = {} if args.skip_stdio else bench_stdio(args.memory, max(20, args.repeat // 4))
    print(f"{'tool':<22}{'in-process p50':>16}{'p99':>10}{'MCP stdio p50':>16}{'p99':>10}   (ms)")
    for case, (p50, p99) in local.items():
        r50, r99 = remote.get(case, (float("nan"), float("nan")))
        print(f"{case:<22}{p50:>16.2f}{p99:>10.2f}{r50:>16.2f}{r99:>10.2f}")
    print("\ntokens per question, LLM path (characters / 4; WordPiece count in brackets; schemas + prompt + results):")
    for question, one, two, wp_one in llm_tokens(args.memory):
        print(f"  {one:>5} [{wp_one:>5}] (one turn)  {two:>5} (with a find_objects turn)  {question}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m ltmem.evals.bench_tools",
        description="Query-side benchmark: side by side with the MCP reference memory server (default), or the "
        "large synthetic memory (--synthetic).",
    )
    parser.add_argument("--objects", default="12,120", help="scene sizes for the side-by-side (default 12,120)")
    parser.add_argument("--repeat", type=int, default=None, help="calls per question (default 50; 200 synthetic)")
    parser.add_argument("--runs", type=int, default=3, help="ltmem ask / ltmem tool runs per question (default 3)")
    parser.add_argument("--no-reference", action="store_true", help="skip the reference server")
    parser.add_argument("--synthetic", action="store_true", help="the 10,000-track synthetic memory instead")
    parser.add_argument("--memory", type=Path, default=Path(tempfile.gettempdir()) / "ltmem-bench-memory")
    parser.add_argument("--tracks", type=int, default=10_000)
    parser.add_argument("--sessions", type=int, default=10)
    parser.add_argument("--skip-stdio", action="store_true")
    args = parser.parse_args(argv)
    if args.synthetic:
        args.repeat = args.repeat or 200
        return main_synthetic(args)
    from .bench_reference import run_side_by_side

    try:
        sizes = [int(x) for x in args.objects.split(",") if x.strip()]
    except ValueError:
        parser.error(f"--objects: not a comma-separated list of integers: {args.objects!r}")
    return run_side_by_side(sizes, repeat=args.repeat or 50, runs=args.runs, reference=not args.no_reference)


if __name__ == "__main__":
    raise SystemExit(main())
