"""`ltmem export`: the memory as one ltmem.export/v1 JSON document."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

from ..errors import InputError
from ._common import add_environment, add_memory
from ._outputs import check_export_target

HELP = "print the memory (sessions, tracks, events) as one ltmem.export/v1 JSON document"


def configure(parser: argparse.ArgumentParser) -> None:
    add_memory(parser)
    add_environment(parser)
    parser.add_argument(
        "--out",
        "-o",
        type=Path,
        metavar="FILE",
        help="write to FILE instead of stdout (a new file, or an earlier export, which is replaced)",
    )


def write_atomically(path: Path, text: str) -> None:
    """Write a sibling temporary file and rename it over `path`: a crash or a full disk never leaves half a file."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with tmp.open("w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise InputError(f"cannot write {path}: {exc.strerror}", field="--out") from None


def run(args: argparse.Namespace) -> int:
    from ..models import EXPORT_SCHEMA
    from ..store.opening import open_store

    if args.out:
        check_export_target(args.out, option="--out", schema=EXPORT_SCHEMA)
    with open_store(args.memory, read_only=True) as store:
        text = store.export(args.environment).model_dump_json(by_alias=True, indent=1)
    if args.out:
        write_atomically(args.out, text + "\n")
    else:
        sys.stdout.write(text + "\n")
    return 0
