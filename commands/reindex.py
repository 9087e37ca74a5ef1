"""`ltmem reindex`: rebuild the vector index from SQLite (an embedded index that is broken is moved aside first)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from ._common import add_environment, add_memory, add_vector_index, open_index

HELP = "rebuild the vector index (Chroma) from the store (SQLite or PostgreSQL), the source of truth"


def configure(parser: argparse.ArgumentParser) -> None:
    add_memory(parser)
    add_environment(parser)
    add_vector_index(parser)


def _rebuild(store: Any, envs: list[str], index: Any) -> None:
    for env in envs:
        with store.transaction(env) as conn:  # no ingest of `env` writes its collection meanwhile
            items = store.appearances(env)
            index.rebuild(env, items)
            store.write_indexed(conn, env, items, store.index_status(env)[0], replace_all=True)
        print(f"{env}: {len(items)} track vectors indexed")


def _move_aside(folder: Path) -> Path:
    """Keep the broken index for inspection (never delete it); the rebuilt one takes its place."""
    target = folder.with_name(f"{folder.name}.broken-{time.strftime('%Y%m%dT%H%M%S')}")
    n = 1
    while target.exists():
        n += 1
        target = folder.with_name(f"{folder.name}.broken-{time.strftime('%Y%m%dT%H%M%S')}-{n}")
    folder.rename(target)
    return target


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError, VectorIndexError
    from ..store.location import PgLocation
    from ..store.opening import open_store

    if isinstance(args.memory, PgLocation) and not args.chroma_url:
        raise InputError(
            "a PostgreSQL memory's vector index is a Chroma server: name it (e.g. http://127.0.0.1:8000)",
            field="--chroma-url",
        )
    with open_store(args.memory) as store:
        envs = [store.resolve_environment(args.environment)] if args.environment else store.environments()
        try:
            _rebuild(store, envs, open_index(args))
        except VectorIndexError as exc:
            folder = args.memory / "chroma"
            if args.chroma_url or not folder.is_dir():
                raise
            from chromadb.api.shared_system_client import SharedSystemClient

            moved = _move_aside(folder)
            print(f"ltmem reindex: {exc}: moved {folder} aside to {moved}; rebuilding it from SQLite", file=sys.stderr)
            SharedSystemClient.clear_system_cache()  # chromadb caches the client of the old folder by path
            _rebuild(store, envs, open_index(args))
    return 0
