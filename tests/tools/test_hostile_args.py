"""Any tool arguments give either a result or a clear LtMemError: never a traceback (property-based)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support.scripted import shared_scripted_memory

from ltmem.errors import LtMemError
from ltmem.store.sqlite import SqliteStore
from ltmem.tools import registry
from ltmem.tools.memory import Memory

values = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=300),
    st.sampled_from(["robot dog", "chair", "T0001", "lab", "parking", "e:3", "o:2", "MOVE", "most", "present"]),
    st.lists(st.one_of(st.integers(-5, 20), st.text(max_size=10), st.sampled_from(["MOVE", "APPEAR"])), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
)


@st.composite
def calls(draw: st.DrawFn) -> tuple[str, dict[str, Any]]:
    spec = draw(st.sampled_from(registry.TOOLS))
    names = list(spec.input_schema["properties"]) + ["bogus"]
    keys = draw(st.lists(st.sampled_from(names), unique=True, max_size=len(names)))
    args = {k: draw(values) for k in keys}
    if draw(st.booleans()):
        args["environment"] = draw(st.sampled_from(["lab", "parking"]))
    return spec.name, args


@pytest.fixture(scope="module")
def memory() -> Iterator[Memory]:
    """The scripted lab and parking lot, ingested into a real memory (built once per process)."""
    with SqliteStore(shared_scripted_memory(with_parking=True), read_only=True) as store:
        yield Memory(store)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(call=calls())
def test_any_arguments_yield_a_result_or_a_clear_error(memory: Memory, call: tuple[str, dict[str, Any]]) -> None:
    name, args = call
    try:
        result = registry.get(name)(memory, args)
    except LtMemError as exc:
        assert str(exc)
        return
    registry.compact_json(result)
