"""`ltmem serve`: the memory as an MCP server over stdio (default) or streamable HTTP."""

from __future__ import annotations

import argparse
from pathlib import Path

from ltmem.commands._common import add_memory, check_memory_opens

HELP = "serve the memory to MCP clients (stdio, or streamable HTTP with --transport http)"


def configure(parser: argparse.ArgumentParser) -> None:
    add_memory(parser)
    parser.add_argument("--transport", choices=("stdio", "http"), default="stdio", help="default: stdio")
    parser.add_argument("--host", default="127.0.0.1", help="HTTP bind address (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8765, help="HTTP port (default 8765)")
    parser.add_argument("--path", default="/mcp", help="HTTP endpoint path (default /mcp)")
    parser.add_argument(
        "--no-preload",
        action="store_true",
        help="load the sentence model on first use instead of in the background at start",
    )
    parser.add_argument(
        "--token-file",
        type=Path,
        metavar="FILE",
        help="bearer token for HTTP (first line); default $LTMEM_TOKEN; required off loopback",
    )


def run(args: argparse.Namespace) -> int:
    from ltmem.server.app import build_server
    from ltmem.server.http import check_bind, resolve_token, run_http

    check_memory_opens(args.memory)
    if args.transport == "http":
        token = resolve_token(args.token_file)
        check_bind(args.host, token)
        run_http(
            build_server(args.memory, preload_embedder=not args.no_preload), args.host, args.port, token, path=args.path
        )
        return 0
    build_server(args.memory, preload_embedder=not args.no_preload).run("stdio")
    return 0
