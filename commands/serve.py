"""`ltmem serve`: the memory as an MCP server over stdio (default) or streamable HTTP."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._common import add_memory, check_memory_opens

HELP = "serve the memory to MCP clients (stdio, or streamable HTTP with --transport http)"


def _port(text: str) -> int:
    from ..server.http import check_port

    try:
        return check_port(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def configure(parser: argparse.ArgumentParser) -> None:
    add_memory(parser)
    parser.add_argument("--transport", choices=("stdio", "http"), default="stdio", help="default: stdio")
    parser.add_argument("--host", default="127.0.0.1", help="HTTP bind address (default 127.0.0.1)")
    parser.add_argument("--port", type=_port, default=8765, help="HTTP port, 1..65535 (default 8765)")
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
        help="file whose first line is the HTTP bearer token; without it, $LTMEM_TOKEN holds the token itself "
        "(not a path); a token is required off loopback",
    )


def run(args: argparse.Namespace) -> int:
    if args.transport == "http":  # arguments first, then the memory
        from ..server.app import build_server
        from ..server.http import check_bind, check_path, resolve_token, run_http

        token = resolve_token(args.token_file)
        check_bind(args.host, token)
        check_path(args.path)
        check_memory_opens(args.memory)
        run_http(
            build_server(args.memory, preload_embedder=not args.no_preload), args.host, args.port, token, path=args.path
        )
        return 0
    from ..server.stdio import run as run_stdio

    if isinstance(args.memory, Path) and not args.memory.exists():
        check_memory_opens(args.memory)  # its one line for a missing folder, before anything else is imported
    run_stdio(lambda: _build(args))  # opened and built (the SDK imported) while the first requests are read
    return 0


def _build(args: argparse.Namespace) -> object:
    """The stdio server, once its memory opened: a damaged memory ends `ltmem serve` with one line here, maybe
    after the client's opening request had its kept answer."""
    check_memory_opens(args.memory)
    from ..server.app import build_server

    return build_server(args.memory, preload_embedder=not args.no_preload)
