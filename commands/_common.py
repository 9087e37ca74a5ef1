"""Arguments and helpers that several commands share."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..store.location import PgLocation

DEFAULT_MEMORY = os.environ.get("LTMEM_MEMORY", ".ltmem")


def location(text: str) -> Path | PgLocation:
    """argparse's type for a memory: a folder, or a PostgreSQL URL (a malformed one is argparse's one-line error)."""
    from ..errors import InputError
    from ..store.location import parse_location

    try:
        return parse_location(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(exc.detail) from None


def add_memory(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--memory",
        "-m",
        type=location,
        default=DEFAULT_MEMORY,
        metavar="DIR|URL",
        help="memory folder (SQLite file and vector index) or PostgreSQL URL (postgresql://USER@HOST:PORT/DB);"
        f" default $LTMEM_MEMORY or {DEFAULT_MEMORY}",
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
    """The vector index: embedded in a memory folder, or a Chroma server. A PostgreSQL memory has no folder:
    without a server it is ingested with exact search (None)."""
    from ..store.location import PgLocation
    from ..store.vectors import ChromaIndex

    url = getattr(args, "chroma_url", None)
    if isinstance(args.memory, PgLocation):
        return ChromaIndex(url=url) if url else None
    return ChromaIndex(args.memory, url=url)


def check_memory_opens(memory: Path | PgLocation) -> None:
    """Open the store read-only and close it: a missing or damaged memory is one line before any server starts
    (inside a server's lifespan it would be a traceback)."""
    from ..errors import NotFoundError
    from ..store.opening import open_store

    if isinstance(memory, Path) and not memory.exists():
        raise NotFoundError(f"no memory at {memory}: run `ltmem ingest --memory {memory} ...` first")
    with open_store(memory, read_only=True) as store:
        store.environments()
