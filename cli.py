"""`ltmem` console script: one argparse parser, one module per subcommand in `ltmem.commands`.

Each command module exposes `HELP` (one line), `configure(parser)` and `run(args) -> int`, and keeps
heavy imports inside `run` so that `ltmem --help` and the MCP server start fast. Known errors
(LtMemError) become one line on stderr and exit code 1; anything else is a bug and shows a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sqlite3
import sys
from collections.abc import Sequence
from typing import Any

from . import __version__
from .errors import LtMemError

# Order is the order `ltmem --help` lists them in.
COMMANDS: tuple[str, ...] = (
    "demo",
    "ingest",
    "export",
    "reindex",
    "check",
    "migrate",
    "serve",
    "tools",
    "tool",
    "ask",
    "simulate",
    "perceive",
    "eval",
    "bench",
)


def _available() -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for name in COMMANDS:
        try:
            out.append((name, importlib.import_module(f"ltmem.commands.{name}")))
        except ModuleNotFoundError as exc:
            if exc.name != f"ltmem.commands.{name}":
                raise
    return out


def _chosen(argv: Sequence[str] | None) -> str | None:
    """The command `argv` names (its first word that is not an option); top-level options take no value."""
    words = sys.argv[1:] if argv is None else argv
    return next((w for w in words if not w.startswith("-")), None)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole parser; with `only` (a command name), that command's options alone are configured: some
    commands' options import their module's data (e.g. eval's method list), which a `tool` call need not pay."""
    parser = argparse.ArgumentParser(
        prog="ltmem",
        description="LT-Mem: a lifelong, object-level memory of the places a robot revisits.",
    )
    parser.add_argument("--version", action="version", version=f"ltmem {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug detail to stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in _available():
        help_text = module.HELP
        p = sub.add_parser(name, help=help_text, description=help_text)
        if only is None or only == name:
            module.configure(p)
            p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    chosen = _chosen(argv)
    parser = build_parser(chosen if chosen in COMMANDS else None)
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except LtMemError as exc:
        print(f"ltmem {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except sqlite3.DatabaseError as exc:  # a damaged page found mid-read, after the store opened fine
        from pathlib import Path

        from .store.sqlite import DB_NAME, damaged, is_damage

        if not is_damage(exc):
            raise
        memory = getattr(args, "memory", None)
        print(f"ltmem {args.command}: error: {damaged(Path(memory or '.') / DB_NAME, exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"ltmem {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1
