"""The stdio transport without worker threads: the SDK's `stdio_server` reads each line and writes each reply
through `anyio.wrap_file`, a thread hand-off per line that costs about a millisecond a call on 2 busy cores.
Here the pipes are read and written by the event loop itself (asyncio pipe transports), and the SDK's own
`stdio_server` is given them as its streams, so framing, parsing and the session stay the SDK's.

As the SDK does, the wire is taken off fd 0 and 1 while serving (fd 0 reads /dev/null, fd 1 goes to stderr),
so a stray print cannot corrupt the protocol. Only pipes and sockets are served this way: making a terminal or
a file non-blocking would change it for other processes, so those keep the SDK's transport.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import stat
from collections.abc import AsyncIterator
from typing import Any

MAX_LINE_BYTES = 64 * 1024 * 1024
"""Longest JSON-RPC line read (asyncio's default of 64 KiB is too small for a client's long arguments)."""


def _pipe_or_socket(fd: int) -> bool:
    try:
        mode = os.fstat(fd).st_mode
    except OSError:
        return False
    return stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode)


def can_serve() -> bool:
    """Whether stdin and stdout are both pipes or sockets (what MCP clients launch servers with)."""
    return _pipe_or_socket(0) and _pipe_or_socket(1)


class _Lines:
    """`async for line in stdin`, as the SDK's reader iterates its stdin."""

    def __init__(self, reader: asyncio.StreamReader) -> None:
        self._reader = reader

    def __aiter__(self) -> _Lines:
        return self

    async def __anext__(self) -> str:
        line = await self._reader.readline()
        if not line:
            raise StopAsyncIteration
        return line.decode("utf-8", errors="replace")


class _Writer:
    """`await stdout.write(text)` and `await stdout.flush()`, as the SDK's writer uses its stdout."""

    def __init__(self, writer: asyncio.StreamWriter) -> None:
        self._writer = writer

    async def write(self, text: str) -> None:
        self._writer.write(text.encode("utf-8"))

    async def flush(self) -> None:
        await self._writer.drain()


@contextlib.asynccontextmanager
async def pipe_streams() -> AsyncIterator[tuple[Any, Any]]:
    """(stdin, stdout) for `mcp.server.stdio.stdio_server(stdin, stdout)`, over private duplicates of fd 0 and 1."""
    loop = asyncio.get_running_loop()
    wire_in, wire_out = os.dup(0), os.dup(1)
    saved_in, saved_out = os.dup(0), os.dup(1)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.dup2(2, 1)
    os.close(null)
    reader = asyncio.StreamReader(limit=MAX_LINE_BYTES)
    transports: list[asyncio.BaseTransport] = []
    try:
        rt, _ = await loop.connect_read_pipe(
            lambda: asyncio.StreamReaderProtocol(reader), os.fdopen(wire_in, "rb", buffering=0)
        )
        transports.append(rt)
        wt, wp = await loop.connect_write_pipe(asyncio.streams.FlowControlMixin, os.fdopen(wire_out, "wb", buffering=0))
        transports.append(wt)
        writer = asyncio.StreamWriter(wt, wp, None, loop)
        yield _Lines(reader), _Writer(writer)
    finally:
        for transport in transports:
            transport.close()
        await asyncio.sleep(0)  # let the transports close their descriptors
        with contextlib.suppress(OSError):
            os.set_blocking(saved_in, True)  # the pipe transports made the wire non-blocking
            os.set_blocking(saved_out, True)
        os.dup2(saved_in, 0)
        os.dup2(saved_out, 1)
        os.close(saved_in)
        os.close(saved_out)


async def serve(server: Any) -> None:
    """Run an `MCPServer` over stdio: on pipes with the loop's own transports, else with the SDK's."""
    from mcp.server.stdio import stdio_server

    low = getattr(server, "_lowlevel_server", None)  # what the SDK's run_stdio_async runs
    if low is None or not can_serve():
        await server.run_stdio_async()
        return
    async with pipe_streams() as (stdin, stdout), stdio_server(stdin, stdout) as (read_stream, write_stream):
        await low.run(read_stream, write_stream, low.create_initialization_options())
