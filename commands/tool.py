"""`ltmem tool NAME --args JSON`: call one query tool and print its structured result as JSON."""

from __future__ import annotations

import argparse
import json
import sys

from ._common import add_memory, check_memory_opens

HELP = "call one query tool (see `ltmem tools`) and print its JSON result"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", help="tool name, e.g. get_live")
    add_memory(parser)
    parser.add_argument("--args", default="{}", metavar="JSON", help="tool arguments as a JSON object")
    parser.add_argument("--compact", action="store_true", help="one line of JSON instead of indented")


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..ingestion.session_files import parse_json_strict
    from ..store.opening import open_store
    from ..tools.calls import call_direct
    from ..tools.memory import Memory
    from ..tools.registry import get

    spec = get(args.name)  # unknown tool: a clear error before opening anything
    # Strict JSON: NaN or Infinity would reach the server as null and be dropped silently.
    arguments = parse_json_strict(args.args, "--args")
    if not isinstance(arguments, dict):
        raise InputError("must be a JSON object", field="--args")
    spec.validate(arguments)  # one line naming the field, where the SDK's message spans several
    check_memory_opens(args.memory)
    # The same call, result and error text as over MCP (ltmem.tools.calls), without starting an MCP server.
    with open_store(args.memory, read_only=True) as store:  # a folder or a PostgreSQL URL
        result = call_direct(spec, Memory(store), arguments)
    if result.is_error:
        print(result.message, file=sys.stderr)
        return 1
    print(json.dumps(result.data, indent=None if args.compact else 2, ensure_ascii=False))
    return 0
