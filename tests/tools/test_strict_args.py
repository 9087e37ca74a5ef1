"""Integer tool arguments are strict and bounded, and a label filter that names nothing is an error, alike in
`ltmem tool`, the registry and over MCP (the SDK's in-memory client)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import anyio
import pytest

from ltmem.cli import main
from ltmem.errors import InputError, NotFoundError
from ltmem.server.app import build_server, call_local
from ltmem.store.sqlite import SqliteStore
from ltmem.tools import registry
from ltmem.tools.memory import Memory

HUGE = 9223372036854775808  # 2^63: overflowed SQLite's integers
VALID = {"object": "T0001", "session_a": 1, "session_b": 1, "query": "chair", "type": "trajectory"}


@pytest.fixture(scope="module")
def mem() -> Path:
    from support.memories import shared_memory

    return shared_memory(seed=7)[0]


def _integer_arguments() -> list[tuple[str, str]]:
    out = []
    for spec in registry.TOOLS:
        for name, prop in spec.input_schema["properties"].items():
            variants = prop.get("anyOf", [prop])
            if any(v.get("type") == "integer" or v.get("items", {}).get("type") == "integer" for v in variants):
                out.append((spec.name, name))
    return out


@pytest.mark.parametrize(("tool", "arg"), _integer_arguments())
def test_every_integer_argument_has_a_maximum_in_its_schema(tool: str, arg: str) -> None:
    prop = registry.get(tool).input_schema["properties"][arg]
    ints = [v.get("items", v) for v in prop.get("anyOf", [prop]) if v.get("type") != "null"]
    assert all(0 < v["maximum"] <= registry.MAX_INT for v in ints), prop


@pytest.mark.parametrize(("tool", "arg"), _integer_arguments())
@pytest.mark.parametrize("value", [HUGE, True, 2.0, "3"], ids=["2^63", "true", "2.0", "string"])
def test_an_out_of_range_or_non_integer_value_is_refused_naming_the_field(
    mem: Path, tool: str, arg: str, value: Any
) -> None:
    spec = registry.get(tool)
    props = spec.input_schema["properties"]
    args = {k: v for k, v in VALID.items() if k in spec.input_schema.get("required", [])}
    args[arg] = [value] if "items" in str(props[arg]) else value
    with SqliteStore(mem, read_only=True) as store, pytest.raises(InputError) as exc:
        spec(Memory(store), args)
    assert exc.value.field is not None and exc.value.field.startswith(arg)


@pytest.mark.parametrize(
    "args",
    [
        '{"session_from": 9223372036854775808}',
        '{"session_from": true}',
        '{"session_from": NaN}',
        '{"session_to": Infinity}',
        '{"session_to": -Infinity}',
    ],
)
def test_ltmem_tool_refuses_overflow_booleans_nan_and_infinity_in_one_line(
    mem: Path, args: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["tool", "list_events", "--memory", str(mem), "--args", args]) == 1
    out = capsys.readouterr()
    assert out.out == "" and len(out.err.strip().splitlines()) == 1 and "Traceback" not in out.err
    assert "session_" in out.err or "--args" in out.err


def test_over_mcp_a_boolean_session_or_a_huge_one_is_an_error_not_the_current_state(mem: Path) -> None:
    async def go() -> list[Any]:
        server = build_server(mem)
        return [
            await call_local(server, "get_live", {"as_of_session": True}),
            await call_local(server, "list_events", {"session_from": HUGE}),
            await call_local(server, "get_live", {"as_of_session": 2}),
        ]

    flag, huge, fine = anyio.run(go)
    assert flag.is_error and "as_of_session" in flag.message
    assert huge.is_error and "2147483647" in huge.message
    assert not fine.is_error and fine.data is not None and fine.data["as_of_session"] == 2


@pytest.mark.parametrize("tool", ["session_stats", "volatility_rank"])
def test_an_unknown_label_is_not_found_with_close_matches(mem: Path, tool: str) -> None:
    with SqliteStore(mem, read_only=True) as store:
        memory = Memory(store)
        label = memory.snapshot(None).labels[0]
        typo = label[:-1] + ("x" if label[-1] != "x" else "y")
        with pytest.raises(NotFoundError) as exc:
            registry.get(tool)(memory, {"label": typo})
        assert f"no object matches '{typo}'" in str(exc.value) and f"close matches: {label}" in str(exc.value)
        assert registry.get(tool)(memory, {"label": label})  # a known label still answers
