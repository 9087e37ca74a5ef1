"""Arguments and helpers that several commands share."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

DEFAULT_MEMORY = os.environ.get("LTMEM_MEMORY", ".ltmem")


def add_memory(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--memory",
        "-m",
        type=Path,
        default=Path(DEFAULT_MEMORY),
        metavar="DIR",
        help=f"memory folder (SQLite file and vector index); default $LTMEM_MEMORY or {DEFAULT_MEMORY}",
    )


def add_environment(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--environment", "-e", metavar="E", help="environment name (default: the only one)")


def add_vector_index(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--chroma-url",
        metavar="URL",
        default=os.environ.get("LTMEM_CHROMA_URL"),
        help="use a Chroma server (e.g. http://127.0.0.1:8000) instead of the embedded index;"
        " default $LTMEM_CHROMA_URL",
    )


def open_index(args: argparse.Namespace) -> Any:
    from ltmem.store.vectors import ChromaIndex

    return ChromaIndex(args.memory, url=getattr(args, "chroma_url", None))


def check_memory_opens(memory: Path) -> None:
    """Open the store read-only and close it: a missing or damaged memory is one line before any server starts
    (inside a server's lifespan it would be a traceback)."""
    from ltmem.errors import NotFoundError
    from ltmem.store.sqlite import SqliteStore

    if not memory.exists():
        raise NotFoundError(f"no memory at {memory}: run `ltmem ingest --memory {memory} ...` first")
    with SqliteStore(memory, read_only=True) as store:
        store.environments()
