"""The stdio transport without worker threads: the SDK's `stdio_server` reads each line and writes each reply
through `anyio.wrap_file`, a thread hand-off per line that costs about a millisecond a call on 2 busy cores.
Here the pipes are read and written by the event loop itself (asyncio pipe transports), and the SDK's own
`stdio_server` is given them as its streams, so framing, parsing and the session stay the SDK's.

As the SDK does, the wire is taken off fd 0 and 1 while serving (fd 0 reads /dev/null, fd 1 goes to stderr),
so a stray print cannot corrupt the protocol. Only pipes and sockets are served this way: making a terminal or
a file non-blocking would change it for other processes, so those keep the SDK's transport.

`run` reads the wire before the SDK has loaded: the opening requests get the SDK's kept answers at once, while
another thread imports and builds the server (`ltmem.server.handshake`).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import stat
from collections.abc import AsyncIterator, Callable, Iterator
from typing import Any

from .handshake import Answers, Replies, build_in_background, front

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

    def __init__(self, reader: asyncio.StreamReader, replies: Replies | None = None) -> None:
        self._reader = reader
        self._replies = replies

    def __aiter__(self) -> _Lines:
        return self

    async def __anext__(self) -> str:
        line = await self._reader.readline()
        if not line:
            raise StopAsyncIteration
        text = line.decode("utf-8", errors="replace")
        if self._replies is not None:
            self._replies.saw_request(text)
        return text


class _Writer:
    """`await stdout.write(text)` and `await stdout.flush()`, as the SDK's writer uses its stdout."""

    def __init__(self, writer: asyncio.StreamWriter, replies: Replies | None = None) -> None:
        self._writer = writer
        self._replies = replies

    async def write(self, text: str) -> None:
        if self._replies is None or self._replies.passes(text):
            self._writer.write(text.encode("utf-8"))

    async def flush(self) -> None:
        await self._writer.drain()


@contextlib.contextmanager
def claimed_wire() -> Iterator[tuple[int, int]]:
    """Private duplicates of fd 0 and 1 (the wire) while fd 0 reads /dev/null and fd 1 goes to stderr; both
    restored (blocking again) on exit."""
    wire_in, wire_out = os.dup(0), os.dup(1)
    saved_in, saved_out = os.dup(0), os.dup(1)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.dup2(2, 1)
    os.close(null)
    try:
        yield wire_in, wire_out
    finally:
        os.close(wire_in)
        os.close(wire_out)
        with contextlib.suppress(OSError):
            os.set_blocking(saved_in, True)  # the pipe transports made the wire non-blocking
            os.set_blocking(saved_out, True)
        os.dup2(saved_in, 0)
        os.dup2(saved_out, 1)
        os.close(saved_in)
        os.close(saved_out)


@contextlib.asynccontextmanager
async def pipe_streams(
    wire_in: int, wire_out: int, received: bytes = b"", replies: Replies | None = None
) -> AsyncIterator[tuple[Any, Any]]:
    """(stdin, stdout) for `mcp.server.stdio.stdio_server(stdin, stdout)` over duplicates of the wire's
    descriptors; `received`: bytes already read off the wire, read first."""
    loop = asyncio.get_running_loop()
    reader = asyncio.StreamReader(limit=MAX_LINE_BYTES)
    if received:
        reader.feed_data(received)
    transports: list[asyncio.BaseTransport] = []
    try:
        rt, _ = await loop.connect_read_pipe(
            lambda: asyncio.StreamReaderProtocol(reader), os.fdopen(os.dup(wire_in), "rb", buffering=0)
        )
        transports.append(rt)
        out = os.fdopen(os.dup(wire_out), "wb", buffering=0)
        wt, wp = await loop.connect_write_pipe(asyncio.streams.FlowControlMixin, out)
        transports.append(wt)
        writer = asyncio.StreamWriter(wt, wp, None, loop)
        yield _Lines(reader, replies), _Writer(writer, replies)
    finally:
        for transport in transports:
            transport.close()
        await asyncio.sleep(0)  # let the transports close their descriptors


async def _serve_pipes(server: Any, wire: tuple[int, int], received: bytes, replies: Replies | None) -> None:
    from mcp.server.stdio import stdio_server

    low = server._lowlevel_server  # what the SDK's run_stdio_async runs
    async with (
        pipe_streams(*wire, received, replies) as (stdin, stdout),
        stdio_server(stdin, stdout) as (read_stream, write_stream),
    ):
        await low.run(read_stream, write_stream, low.create_initialization_options())


async def serve(server: Any) -> None:
    """Run an `MCPServer` over stdio: on pipes with the loop's own transports, else with the SDK's."""
    if getattr(server, "_lowlevel_server", None) is None or not can_serve():
        await server.run_stdio_async()
        return
    with claimed_wire() as wire:
        await _serve_pipes(server, wire, b"", None)


def run(build: Callable[[], Any]) -> None:
    """Serve the `MCPServer` that `build()` returns over stdio. On pipes, the wire is read while another thread
    builds it (importing the SDK), and the opening requests are answered from the SDK's kept answers
    (`ltmem.server.handshake`); otherwise as `serve`."""
    import anyio

    if not can_serve():
        anyio.run(serve, build())
        return
    with claimed_wire() as wire:
        answers = Answers.default()
        ready, built = build_in_background(build)
        received, answered = front(*wire, answers, ready)
        ready.wait()
        if len(built) != 1:
            raise built[1]
        anyio.run(_serve_pipes, built[0], wire, received, Replies(answers, answered))
