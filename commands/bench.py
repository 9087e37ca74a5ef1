"""`ltmem bench`: the ingest scaling benchmark (see ltmem.evals.bench); `--tools`: the query-side benchmark
side by side with the MCP reference memory server (see ltmem.evals.bench_tools)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import location

HELP = (
    "benchmark ingest: time and peak memory per session at 100 / 1,000 / 10,000 observations, top-k vs exhaustive;"
    " --tools: the query side against the MCP reference memory server; --memory URL: SQLite beside PostgreSQL"
)


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of integers: {text!r}") from None
    if not sizes or any(n < 1 or n > 100000 for n in sizes):
        raise argparse.ArgumentTypeError("sizes must be between 1 and 100000")
    return sizes


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--sizes",
        type=_sizes,
        metavar="N,N,...",
        help="observations per session (default 100,1000,10000; with --memory, 1000)",
    )
    parser.add_argument("--json", type=Path, metavar="OUT", help="also write the figures as JSON")
    parser.add_argument(
        "--memory",
        type=location,
        metavar="URL",
        help="instead: SQLite beside the PostgreSQL database at URL (per-session ingest, tool p50, four environments"
        " in parallel over serial), at the first --sizes value (default 1000); writes only into schemas it drops",
    )
    parser.add_argument("--tracks", type=int, default=2000, help="with --memory: tracks of the tool benchmark's memory")
    tools = parser.add_argument_group("query side (--tools)")
    tools.add_argument(
        "--tools",
        action="store_true",
        help="benchmark the query side instead of ingest: tool calls "
        "over stdio beside the reference memory server (installed with npm into the cache folder), "
        "tokens per answer, handshakes, `ltmem ask` and `ltmem tool` wall time and memory",
    )
    tools.add_argument("--objects", type=_sizes, default=[12, 120], metavar="N,N", help="scene sizes (default 12,120)")
    tools.add_argument("--repeat", type=int, default=50, metavar="N", help="calls per question (default 50)")
    tools.add_argument("--no-reference", action="store_true", help="leave the reference server out")


def run(args: argparse.Namespace) -> int:
    if args.tools:
        from ..evals.bench_reference import run_side_by_side

        return run_side_by_side(args.objects, repeat=max(1, args.repeat), reference=not args.no_reference)
    if args.memory is not None:
        from ..errors import InputError
        from ..evals.bench_backends import main as compare
        from ..store.location import PgLocation

        if not isinstance(args.memory, PgLocation):
            raise InputError("must be a PostgreSQL URL (postgresql://USER@HOST:PORT/DB)", field="--memory")
        compare(args.memory, (args.sizes or [1000])[0], 10, args.tracks, 50, args.json)
        return 0
    from ..evals.bench import main

    main(args.sizes or [100, 1000, 10000], args.json)
    return 0
