"""The registry of query tools: one place that the MCP server, `ltmem tool(s)`, `ltmem ask` and the LLM agent
loop all read. Each tool is read-only and idempotent."""

from __future__ import annotations

import inspect
import json
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError, create_model

from ..errors import InputError, NotFoundError
from . import answers, queries, question
from .memory import Memory

MAX_INT = 2**31 - 1
"""Largest integer any tool argument takes (session indices included), unless the tool documents less: beyond
SQLite's 64 bits a query overflows, and no memory holds 2^31 sessions."""


def strict_ints(hint: Any) -> Any:
    """`hint` with every integer in it strict (a boolean, a float such as NaN or 2.0, or a numeric string is
    refused, never coerced) and bounded by +-MAX_INT; a tool's own tighter bound comes later and wins."""
    origin = get_origin(hint)
    if hint is int:
        return Annotated[int, Strict(), Field(ge=-MAX_INT, le=MAX_INT)]
    if origin is Annotated:
        base, *meta = get_args(hint)
        new = strict_ints(base)
        return hint if new is base else Annotated[(new, *meta)]
    if origin in (Union, types.UnionType):
        args = get_args(hint)
        new_args = tuple(strict_ints(a) for a in args)
        return hint if new_args == args else Union[new_args]  # noqa: UP007 (built from a tuple)
    if origin is list:
        (item,) = get_args(hint)
        new_item = strict_ints(item)
        return hint if new_item is item else list[new_item]  # type: ignore[valid-type]
    return hint


@dataclass(frozen=True)
class ToolSpec:
    name: str
    fn: Callable[..., BaseModel]
    title: str

    @property
    def description(self) -> str:
        doc = inspect.getdoc(self.fn) or ""
        return " ".join(doc.split("\n\n")[0].split())

    @cached_property
    def hints(self) -> dict[str, Any]:
        return typing.get_type_hints(self.fn, include_extras=True)

    @cached_property
    def result_model(self) -> type[BaseModel]:
        """The function's result model plus the fields `bound` may add (the output schema forbids others)."""
        model = self.hints["return"]
        assert isinstance(model, type) and issubclass(model, BaseModel)
        return create_model(  # type: ignore[call-overload,no-any-return]
            model.__name__,
            __base__=model,
            __doc__=model.__doc__,
            truncated=(
                bool | None,
                Field(None, description=f"true when the result was cut to {MAX_RESULT_BYTES} bytes of JSON"),
            ),
            omitted=(int | None, Field(None, description="items left out of the longest list when truncated")),
        )

    @cached_property
    def output_schema(self) -> dict[str, Any]:
        """The result model's JSON schema as the MCP server publishes it (`fast_schema`)."""
        return fast_schema(self.result_model.model_json_schema())

    @property
    def parameters(self) -> list[inspect.Parameter]:
        """The tool's inputs: the function's parameters after the memory, with resolved annotations (integers
        strict and bounded)."""
        return [p.replace(annotation=strict_ints(self.hints[p.name])) for p in self._own_parameters]

    @cached_property  # read on every call; inspect.signature was 40% of a small call's own time
    def _own_parameters(self) -> list[inspect.Parameter]:
        return list(inspect.signature(self.fn).parameters.values())[1:]

    @cached_property
    def args_model(self) -> type[BaseModel]:
        fields: dict[str, Any] = {}
        for p in self.parameters:
            default = ... if p.default is inspect.Parameter.empty else p.default
            fields[p.name] = (p.annotation, default)
        return create_model(  # type: ignore[call-overload,no-any-return]
            f"{self.name}_args", __config__=ConfigDict(extra="forbid"), **fields
        )

    @cached_property
    def input_schema(self) -> dict[str, Any]:
        return _strip_titles(self.args_model.model_json_schema())

    def validate(self, args: Mapping[str, Any]) -> dict[str, Any]:
        """Arguments checked against the input schema; a violation is an InputError naming the field."""
        try:
            model = self.args_model.model_validate(dict(args))
        except ValidationError as exc:
            err = exc.errors()[0]
            loc = ".".join(str(p) for p in err["loc"]) or None
            raise InputError(f"{self.name}: {err['msg']}", field=loc) from None
        return {name: getattr(model, name) for name in type(model).model_fields}

    def __call__(self, memory: Memory, args: Mapping[str, Any]) -> BaseModel:
        """The tool's result model."""
        return self._fn(memory, self.validate(args))

    def _fn(self, memory: Memory, kwargs: Mapping[str, Any]) -> BaseModel:
        return self.fn(memory, **{p.name: kwargs[p.name] for p in self._own_parameters if p.name in kwargs})

    def run(self, memory: Memory, kwargs: Mapping[str, Any]) -> Json:
        """The tool on validated arguments as compact JSON, as MCP clients and agents get it, capped by `bound`."""
        return self.run_text(memory, kwargs)[0]

    def run_text(self, memory: Memory, kwargs: Mapping[str, Any]) -> tuple[Json, str]:
        """`run`'s result and its text (`compact_json`), the result encoded once when it fits."""
        data = compact(self._fn(memory, kwargs))
        text = _dumps(data)
        if len(text) <= MAX_RESULT_BYTES // 4 or len(text.encode("utf-8")) <= MAX_RESULT_BYTES:  # 4 bytes a char
            return data, text
        data = bound(self.name, kwargs, data)
        return data, _dumps(data)


TOOLS: tuple[ToolSpec, ...] = (
    ToolSpec("get_live", queries.get_live, "Current state of objects"),
    ToolSpec("list_events", queries.list_events, "Event log (Delta memory)"),
    ToolSpec("get_trajectory", queries.get_trajectory, "One object across all sessions"),
    ToolSpec("volatility_rank", queries.volatility_rank, "Objects by volatility (Meta memory)"),
    ToolSpec("compare_sessions", queries.compare_sessions, "One object in two sessions"),
    ToolSpec("find_objects", queries.find_objects, "Resolve a description to objects"),
    ToolSpec("session_stats", queries.session_stats, "Counts per session and label"),
    ToolSpec("list_sessions", queries.list_sessions, "Sessions of an environment"),
    ToolSpec("memory_summary", queries.memory_summary, "Overview of the memory"),
    ToolSpec("answer_query", answers.answer_query, "Typed answer to one query type"),
    ToolSpec("ask", question.ask_question, "Answer a question in words"),
)

_BY_NAME = {t.name: t for t in TOOLS}


def get(name: str) -> ToolSpec:
    try:
        return _BY_NAME[name]
    except KeyError:
        raise NotFoundError(f"unknown tool {name!r}; tools: {', '.join(_BY_NAME)}") from None


Json = dict[str, Any]
MAX_RESULT_BYTES = 256 * 1024
"""Largest tool result as compact JSON: MCP sends it twice (text and structured), and an agent pays per token."""


def _page(args: Mapping[str, Any], kept: list[Any]) -> str:
    return f"p:{_page_start(args.get('cursor')) + len(kept)}"


# How a paged tool resumes after the items that a cut result kept (its `next_cursor`).
_RESUME: dict[str, Callable[[Mapping[str, Any], list[Any]], str | None]] = {
    "get_live": lambda args, kept: None if args.get("object") else f"o:{_start(args.get('cursor')) + len(kept)}",
    "list_events": lambda args, kept: f"e:{kept[-1]['id']}",
    **{name: _page for name in ("get_trajectory", "session_stats", "list_sessions")},
}


_CURSOR_BYTES = 64
"""Room kept for the `next_cursor` that a cut page gains."""


def _start(cursor: str | None) -> int:
    return int(cursor[2:]) if cursor and cursor[2:].isdigit() else 0


def _page_start(cursor: str | None) -> int:
    if cursor is None:
        return 0
    if not cursor.startswith("p:") or not cursor[2:].isdigit():
        raise InputError(f"invalid cursor {cursor!r}: pass the next_cursor of the previous page", field="cursor")
    return int(cursor[2:])


def _dumps(data: Any) -> str:
    return json.dumps(data, separators=(",", ":"), ensure_ascii=False)


def _size(data: Any) -> int:
    return len(_dumps(data).encode("utf-8"))


def bound(name: str, args: Mapping[str, Any], data: Json, max_bytes: int = MAX_RESULT_BYTES) -> Json:
    """`data` within `max_bytes` of compact JSON. Otherwise the longest list keeps the items that fit, `truncated`
    and `omitted` say so, and a paged tool's `next_cursor` resumes right after the last item kept."""
    if _size(data) <= max_bytes:
        return data
    out = dict(data)
    for key in sorted((k for k, v in data.items() if isinstance(v, list)), key=lambda k: -_size(data[k])):
        items = data[key]
        room = max_bytes - _size(_cut(name, args, out, key, items, 0)) - _CURSOR_BYTES
        k = used = 0
        for item in items:  # each item measured once: a huge result is not serialised again per guess
            used += _size(item) + 1
            if used > room:
                break
            k += 1
        out = _cut(name, args, out, key, items, k)
        if _size(out) <= max_bytes:
            return out
    raise InputError(f"{name}: the result does not fit in {max_bytes} bytes; narrow the call")


def _cut(name: str, args: Mapping[str, Any], data: Json, key: str, items: list[Any], k: int) -> Json:
    out = {**data, key: items[:k], "truncated": True, "omitted": len(items) - k + int(data.get("omitted") or 0)}
    resume = _RESUME.get(name)
    if resume is not None:
        cursor = resume(args, items[:k]) if k else None
        out.pop("next_cursor", None)  # the tool's own cursor would skip what was cut
        if cursor is not None:
            out["next_cursor"] = cursor
    return out


def compact(result: BaseModel) -> dict[str, Any]:
    """The token-lean JSON form of a result: empty optional fields left out."""
    return result.model_dump(mode="json", exclude_none=True)


def compact_json(result: BaseModel | Mapping[str, Any]) -> str:
    return _dumps(compact(result) if isinstance(result, BaseModel) else dict(result))


def openai_tools(specs: tuple[ToolSpec, ...] = TOOLS, *, drop: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """The tools as OpenAI-style function definitions, with lean schemas (agents pay per token): optional
    fields as their plain type, references inlined, no null defaults or length limits (the server still
    validates every argument against the full input schema)."""
    return [
        {
            "type": "function",
            "function": {"name": s.name, "description": s.description, "parameters": _without(s, drop)},
        }
        for s in specs
    ]


def _without(spec: ToolSpec, drop: tuple[str, ...]) -> dict[str, Any]:
    schema = lean_schema(spec.input_schema)
    for name in drop:
        schema.get("properties", {}).pop(name, None)
        if name in schema.get("required", []):
            schema["required"] = [r for r in schema["required"] if r != name]
    return schema


def lean_schema(schema: dict[str, Any]) -> dict[str, Any]:
    defs = schema.get("$defs", {})

    def walk(node: Any) -> Any:
        if isinstance(node, list):
            return [walk(v) for v in node]
        if not isinstance(node, dict):
            return node
        if "$ref" in node:
            return walk(defs.get(str(node["$ref"]).rsplit("/", 1)[-1], {}))
        variants = node.get("anyOf")
        if isinstance(variants, list):
            kept = [v for v in variants if v != {"type": "null"}]
            if len(kept) == 1:
                merged = {**kept[0], **{k: v for k, v in node.items() if k != "anyOf"}}
                return walk(merged)
        out = {}
        for key, value in node.items():
            if key in ("$defs", "maxLength", "minLength", "additionalProperties"):
                continue
            if key == "default" and value is None:
                continue
            out[key] = walk(value)
        return out

    return walk(schema)  # type: ignore[no-any-return]


def fast_schema(schema: dict[str, Any]) -> dict[str, Any]:
    """`schema` with the same constraints in a form that is cheaper to check: an MCP client validates every
    result against the output schema, and the SDK client's jsonschema took longer than our own work on a call.
    References are inlined (but recursive ones), an optional field's `anyOf [X, null]` is one type list, a
    discriminated union dispatches on its discriminator with `if`/`then` (jsonschema checked every branch of
    its `oneOf` in full), and generated titles go. Descriptions stay."""
    defs: dict[str, Any] = schema.get("$defs", {})
    recursive: set[str] = set()

    def walk(node: Any, inside: frozenset[str]) -> Any:
        if isinstance(node, list):
            return [walk(v, inside) for v in node]
        if not isinstance(node, dict):
            return node
        ref = node.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/$defs/"):
            name = ref.rsplit("/", 1)[-1]
            rest = {k: v for k, v in node.items() if k != "$ref"}
            if name in inside or name not in defs:
                recursive.add(name)
                return {"$ref": ref, **walk(rest, inside)}
            return {**walk(defs[name], inside | {name}), **walk(rest, inside)}
        out: dict[str, Any] = {}
        for key, value in node.items():
            if key == "$defs" or (key == "title" and isinstance(value, str)):
                continue
            if key in ("properties", "patternProperties"):  # keys are names here, not keywords
                out[key] = {name: walk(v, inside) for name, v in value.items()}
            else:
                out[key] = walk(value, inside)
        return _dispatched(_nullable(out))

    out = walk(schema, frozenset())
    if recursive:
        out["$defs"] = {name: walk(defs[name], frozenset({name})) for name in recursive if name in defs}
    return out  # type: ignore[no-any-return]


_ANY_TYPE_KEYWORDS = {"enum", "const", "anyOf", "oneOf", "allOf", "not", "if", "$ref", "type"}
"""Keywords that constrain a null too (the others apply to their own type only)."""


def _nullable(node: dict[str, Any]) -> dict[str, Any]:
    """`{"anyOf": [X, {"type": "null"}]}` as X with "null" in its type (and None in its enum)."""
    variants = node.get("anyOf")
    if not (isinstance(variants, list) and len(variants) == 2 and {"type": "null"} in variants):
        return node
    other = variants[0] if variants[1] == {"type": "null"} else variants[1]
    if not isinstance(other, dict) or not isinstance(other.get("type"), str):
        return node
    if set(other) & (_ANY_TYPE_KEYWORDS - {"enum", "type"}):
        return node
    merged = {**other, "type": [other["type"], "null"]}
    if "enum" in other:
        merged["enum"] = [*other["enum"], None]
    rest = {k: v for k, v in node.items() if k != "anyOf"}
    if set(rest) & set(merged):
        return node
    return {**merged, **rest}


def _dispatched(node: dict[str, Any]) -> dict[str, Any]:
    """A pydantic discriminated union (`oneOf` + `discriminator`) as the discriminator (required, one of the
    constants) and a binary tree of `if`/`then`/`else` on it down to the one branch that applies, when each
    branch gives the property its own constant: the branches exclude each other, so this accepts what the
    `oneOf` did, of a result that names its type, with a few checks instead of every branch in full."""
    variants, disc = node.get("oneOf"), node.get("discriminator")
    if not (isinstance(variants, list) and isinstance(disc, dict) and isinstance(disc.get("propertyName"), str)):
        return node
    prop = disc["propertyName"]
    consts = []
    for v in variants:
        spec = v.get("properties", {}).get(prop) if isinstance(v, dict) else None
        if not isinstance(spec, dict) or "const" not in spec:
            return node
        consts.append(spec["const"])
    if len(set(map(str, consts))) != len(consts) or node.keys() - {"oneOf", "discriminator", "type"}:
        return node

    def tree(lo: int, hi: int) -> dict[str, Any]:
        if hi - lo == 1:
            return variants[lo]  # type: ignore[no-any-return]
        mid = (lo + hi) // 2
        test = {"properties": {prop: {"enum": consts[lo:mid]}}}
        return {"if": test, "then": tree(lo, mid), "else": tree(mid, hi)}

    return {"type": "object", "required": [prop], "properties": {prop: {"enum": consts}}, **tree(0, len(variants))}


def _strip_titles(schema: Any) -> Any:
    if isinstance(schema, dict):
        return {k: _strip_titles(v) for k, v in schema.items() if k != "title" or not isinstance(v, str)}
    if isinstance(schema, list):
        return [_strip_titles(v) for v in schema]
    return schema
