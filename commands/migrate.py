"""`ltmem migrate --from SOURCE --to TARGET`: copy a whole memory between a folder (SQLite) and PostgreSQL."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import location

HELP = "copy a whole memory from SOURCE to an empty TARGET (a folder or a postgresql:// URL), verified by export"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--from",
        dest="source",
        required=True,
        type=location,
        metavar="SOURCE",
        help="the memory to copy (a folder or a PostgreSQL URL); read only",
    )
    parser.add_argument(
        "--to",
        dest="target",
        required=True,
        type=location,
        metavar="TARGET",
        help="an empty memory: a new folder, or an empty PostgreSQL database (created with createdb)",
    )


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..store.copy import copy_memory
    from ..store.opening import open_store
    from ..store.sqlite import DB_NAME
    from ._common import check_memory_opens

    if str(args.source) == str(args.target):
        raise InputError("is the same memory as --from", field="--to")
    check_memory_opens(args.source)
    if isinstance(args.target, Path) and args.target.exists():
        if not args.target.is_dir():
            raise InputError(f"{args.target} is a file, not a memory folder", field="--to")
        if any(args.target.iterdir()) and not (args.target / DB_NAME).exists():
            raise InputError(
                f"{args.target} holds files that are not a memory: name a new or empty folder", field="--to"
            )
    with open_store(args.source, read_only=True) as source, open_store(args.target) as target:
        report = copy_memory(source, target)
    total = sum(report.rows.values())
    print(
        f"copied {report.rows['environments']} environment(s), {report.rows['sessions']} session(s) ({total} rows)"
        f" from {args.source} to {args.target}; exports identical ({report.export_bytes} bytes). The vector index"
        " is rebuilt by the next ingest or `ltmem reindex`."
    )
    return 0
