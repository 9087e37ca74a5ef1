"""`ltmem bench`: the ingest scaling benchmark (see ltmem.evals.bench)."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "benchmark ingest: time and peak memory per session at 100 / 1,000 / 10,000 observations, top-k vs exhaustive"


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
        default=[100, 1000, 10000],
        metavar="N,N,...",
        help="observations per session (default 100,1000,10000)",
    )
    parser.add_argument("--json", type=Path, metavar="OUT", help="also write the figures as JSON")


def run(args: argparse.Namespace) -> int:
    from ltmem.evals.bench import main

    main(args.sizes, args.json)
    return 0
