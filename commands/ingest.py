"""`ltmem ingest`: validate session files and ingest them in index order."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from ._common import add_memory, add_vector_index, open_index

HELP = "validate ltmem.session/v1 files and ingest them into the memory, in index order"


def configure(parser: argparse.ArgumentParser) -> None:
    add_memory(parser)
    parser.add_argument("files", nargs="+", type=Path, metavar="FILE", help="session files (ltmem.session/v1 JSON)")
    parser.add_argument(
        "--replace",
        action="store_true",
        help="replace sessions whose index is already used (or insert earlier ones) and re-derive what follows",
    )
    parser.add_argument(
        "--judge",
        choices=("deterministic", "llm"),
        default="deterministic",
        help="who decides ambiguous re-identifications: the evidence rule (default) or an OpenAI-compatible LLM "
        "(LTMEM_LLM_BASE_URL, LTMEM_LLM_MODEL, LTMEM_LLM_API_KEY)",
    )
    parser.add_argument(
        "--llm-prior", action="store_true", help="ask the LLM once per label for the volatility prior V0"
    )
    parser.add_argument(
        "--realign",
        action="store_true",
        help="apply the integrity check's estimated frame correction to a misaligned session and process it, "
        "instead of holding it (the correction is recorded with the session)",
    )
    parser.add_argument("--quiet", "-q", action="store_true", help="no per-session lines")
    add_vector_index(parser)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..config import DEFAULT_CONFIG
    from ..ingestion.ingestor import SessionSummary, load_all
    from ..store.opening import open_store
    from .shipped import Ingestor

    loaded = load_all(args.files)
    judge = prior = None
    if args.judge == "llm" or args.llm_prior:
        from ..llm.judge import LlmJudge, LlmPrior

        if args.judge == "llm":
            judge = LlmJudge.from_env()
        if args.llm_prior:
            prior = LlmPrior.from_env()
    config = DEFAULT_CONFIG
    if args.realign:
        config = replace(config, alignment=replace(config.alignment, realign=True))
    with open_store(args.memory) as store:
        ingestor = Ingestor(store, index=open_index(args), config=config, judge=judge, prior=prior)

        def report(s: SessionSummary) -> None:
            if not args.quiet:
                tqdm.write(s.line(), file=sys.stdout)

        def bar(items):  # type: ignore[no-untyped-def]
            return tqdm(items, desc="ingest", unit="session", file=sys.stderr, disable=not sys.stderr.isatty())

        summaries = ingestor.ingest(loaded, replace=args.replace, on_session=report, progress=bar)
    done = sum(1 for s in summaries if s.status != "unchanged")
    print(f"{done} session(s) ingested, {len(summaries) - done} unchanged; memory: {args.memory}", file=sys.stderr)
    return 0
