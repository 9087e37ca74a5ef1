"""`ltmem reindex`: rebuild the vector index from SQLite."""

from __future__ import annotations

import argparse

from ltmem.commands._common import add_environment, add_memory, add_vector_index, open_index

HELP = "rebuild the vector index (Chroma) from the SQLite store, the source of truth"


def configure(parser: argparse.ArgumentParser) -> None:
    add_memory(parser)
    add_environment(parser)
    add_vector_index(parser)


def run(args: argparse.Namespace) -> int:
    from ltmem.store.sqlite import SqliteStore

    with SqliteStore(args.memory) as store:
        envs = [store.resolve_environment(args.environment)] if args.environment else store.environments()
        index = open_index(args)
        for env in envs:
            items = store.appearances(env)
            index.rebuild(env, items)
            store.record_indexed(env, items, store.index_status(env)[0], replace_all=True)
            print(f"{env}: {len(items)} track vectors indexed")
    return 0
