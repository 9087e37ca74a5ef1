"""`ltmem export`: the memory as one ltmem.export/v1 JSON document."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ltmem.commands._common import add_environment, add_memory

HELP = "print the memory (sessions, tracks, events) as one ltmem.export/v1 JSON document"


def configure(parser: argparse.ArgumentParser) -> None:
    add_memory(parser)
    add_environment(parser)
    parser.add_argument("--out", "-o", type=Path, metavar="FILE", help="write to FILE instead of stdout")


def run(args: argparse.Namespace) -> int:
    from ltmem.store.sqlite import SqliteStore

    with SqliteStore(args.memory, read_only=True) as store:
        text = store.export(args.environment).model_dump_json(by_alias=True, indent=1)
    if args.out:
        args.out.write_text(text + "\n", encoding="utf-8")
    else:
        sys.stdout.write(text + "\n")
    return 0
