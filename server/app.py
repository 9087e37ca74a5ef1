"""The MCP server: the query tools of `ltmem.tools.registry` wired into the official SDK's `MCPServer`.

`build_server(memory_dir)` returns a fresh server (no module global). The store is opened read-only once, in
the lifespan, and reaches the tools through the typed lifespan context. Each tool is read-only and idempotent,
its output schema is its result model, and its result is compact JSON (structured content plus the same JSON
as text). A resource per environment carries the memory summary; the agent's system prompt is an MCP prompt.
"""

from __future__ import annotations

import inspect
import logging
import sqlite3
import threading
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from dataclasses import dataclass
from typing import Annotated, Any, cast
from urllib.parse import quote, unquote

from mcp.server.mcpserver import Context, MCPServer
from mcp.server.mcpserver.exceptions import ResourceError, ToolError
from mcp.server.mcpserver.prompts import Prompt
from mcp.server.mcpserver.resources import FunctionResource
from mcp.server.mcpserver.tools import Tool
from mcp_types import CallToolResult, TextContent, ToolAnnotations

from .. import __version__, prompts
from ..config import Config
from ..errors import LtMemError
from ..store.location import Location, parse_location
from ..tools import registry
from ..tools.calls import LocalResult, failure_message
from ..tools.embedding import TextEmbedder, get_embedder
from ..tools.memory import Memory, StoreReader
from ..tools.registry import ToolSpec

log = logging.getLogger(__name__)

SERVER_NAME = "ltmem"
SUMMARY_URI = "ltmem://{environment}/summary"

INSTRUCTIONS = (
    "LT-Mem: a robot's long-term, object-level memory of places it revisits. Tools answer from Live (current "
    "state), Delta (event log) and Meta (volatility, counts) memory; `object` takes a track id or a description. "
    "Read the prompt 'ltmem_agent' for the question types."
)


@dataclass
class AppState:
    """What the lifespan opens once and every tool call reads."""

    memory: Memory
    store: Any


def _open_store(memory: Location) -> Any:
    from ..store.opening import open_store

    return open_store(memory, read_only=True)


def build_server(
    memory_dir: str | Location,
    *,
    store_factory: Callable[[Any], StoreReader] | None = None,
    config: Config | None = None,
    embedder: Callable[[], TextEmbedder] = get_embedder,
    tools: tuple[ToolSpec, ...] = registry.TOOLS,
    preload_embedder: bool = False,
) -> MCPServer[AppState]:
    """A new MCP server over the memory in `memory_dir` (opened read-only when the server starts).
    `preload_embedder` loads the sentence model in a background thread at start, so that the first semantic
    lookup does not wait for it."""
    path = parse_location(memory_dir)  # a folder, or a PostgreSQL URL
    factory = store_factory or _open_store

    @asynccontextmanager
    async def lifespan(app: MCPServer[AppState]) -> AsyncIterator[AppState]:
        store = factory(path)
        try:
            memory = Memory(store, config=config, embedder=embedder)
            _add_environment_resources(app, memory)
            if preload_embedder:
                threading.Thread(target=_preload, args=(embedder,), name="ltmem-embedder", daemon=True).start()
            yield AppState(memory=memory, store=store)
        finally:
            close = getattr(store, "close", None)
            if callable(close):
                close()

    server: MCPServer[AppState] = MCPServer(
        SERVER_NAME,
        title="LT-Mem",
        instructions=INSTRUCTIONS,
        version=__version__,
        lifespan=lifespan,
        log_level="WARNING",
        warn_on_duplicate_resources=False,
        tools=[_tool(spec) for spec in tools],
    )

    @server.resource(
        SUMMARY_URI,
        name="environment_summary",
        description="Memory summary of one environment (JSON)",
        mime_type="application/json",
    )
    def environment_summary(environment: str, ctx: Context) -> str:
        return _summary_text(_app_state(ctx).memory, unquote(environment))

    server.add_prompt(
        Prompt.from_function(
            _agent_prompt,
            name="ltmem_agent",
            title="LT-Mem agent",
            description="System prompt for an agent answering questions from LT-Mem's tools",
        )
    )
    return server


def _preload(embedder: Callable[[], TextEmbedder]) -> None:
    try:
        embedder().one("warm up")
    except Exception:  # the first semantic lookup will report it
        log.exception("could not preload the sentence model")


def _app_state(ctx: Context[Any, Any]) -> AppState:
    return cast(AppState, ctx.request_context.lifespan_context)


def _agent_prompt() -> str:
    return prompts.load("agent")


def _summary_text(memory: Memory, environment: str) -> str:
    try:
        return registry.compact_json(registry.get("memory_summary")(memory, {"environment": environment}))
    except LtMemError as exc:
        raise ResourceError(str(exc)) from exc


def _add_environment_resources(app: MCPServer[AppState], memory: Memory) -> None:
    try:
        environments = memory.store.environments()
    except LtMemError as exc:  # an empty or unreadable store still serves (tools report the error)
        log.warning("cannot list environments: %s", exc)
        return
    for env in environments:

        def read(env: str = env) -> str:
            return _summary_text(memory, env)

        app.add_resource(
            FunctionResource.from_function(
                read,
                uri=SUMMARY_URI.format(environment=quote(env, safe="")),
                name=f"summary_{env}",
                title=f"Memory summary: {env}",
                description=f"Memory summary of environment '{env}' (JSON)",
                mime_type="application/json",
            )
        )


_ANNOTATIONS = {"read_only_hint": True, "destructive_hint": False, "idempotent_hint": True}


def _tool(spec: ToolSpec) -> Tool:
    """The SDK's tool for `spec`: inputs validated by its parameters, results by its result model, and the
    output schema published in `fast_schema`'s form (the same constraints, cheaper for a client to check on
    every result)."""
    tool = Tool.from_function(
        _mcp_tool(spec),
        name=spec.name,
        title=spec.title,
        description=spec.description,
        annotations=ToolAnnotations(title=spec.title, **_ANNOTATIONS),
    )
    tool.fn_metadata.output_schema = spec.output_schema
    return tool


def _mcp_tool(spec: ToolSpec) -> Callable[..., Any]:
    """An async MCP handler with the tool's inputs, reading the memory from the lifespan context."""
    params = spec.parameters
    returns = Annotated[CallToolResult, spec.result_model]

    async def handler(ctx: Context, **kwargs: Any) -> CallToolResult:
        state = _app_state(ctx)
        try:
            data, text = spec.run_text(state.memory, kwargs)
        except (LtMemError, sqlite3.DatabaseError) as exc:
            message = failure_message(exc, state.store)
            if message is None:
                raise
            raise ToolError(message) from exc
        return CallToolResult(content=[TextContent(type="text", text=text)], structured_content=data)

    ctx_param = inspect.Parameter("ctx", inspect.Parameter.KEYWORD_ONLY, annotation=Context)
    handler.__signature__ = inspect.Signature([*params, ctx_param], return_annotation=returns)  # type: ignore[attr-defined]
    handler.__annotations__ = {**{p.name: p.annotation for p in params}, "ctx": Context, "return": returns}
    handler.__name__ = spec.name
    handler.__qualname__ = spec.name
    handler.__doc__ = spec.description
    return handler


async def call_local(server: MCPServer[AppState], name: str, arguments: dict[str, Any]) -> LocalResult:
    """Call one tool through the SDK's in-memory client: the same validation, result and errors as over MCP."""
    from mcp import Client

    async with Client(server) as client:
        result = await client.call_tool(name, arguments)
    text = "".join(c.text for c in result.content if isinstance(c, TextContent))
    if result.is_error:
        return LocalResult(True, None, text)
    return LocalResult(False, dict(result.structured_content or {}), text)
