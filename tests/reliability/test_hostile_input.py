"""Property-based hostile input: mutations of valid session documents (values replaced by arbitrary JSON,
keys dropped or added, items duplicated, text truncated or corrupted) either ingest or fail with a clear
LtMemError; a failed `ltmem ingest` leaves the memory's export exactly as it was."""

from __future__ import annotations

import copy
import json
import shutil
import tempfile
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reliability._helpers import export_text

from ltmem.cli import main
from ltmem.errors import InputError, LtMemError
from ltmem.ingestion.session_files import load_session

CORPUS = Path(__file__).resolve().parent / "corpus" / "out-of-order-sessions"
BASE: dict[str, Any] = json.loads((CORPUS / "s3.json").read_text(encoding="utf-8"))

NASTY_STRINGS = [
    "",
    " ",
    "\u0000",
    "\ud800",
    "\udfff",
    "a\u202eb",
    "\u001b[31m",
    "x" * 300,
    "../../etc",
    "S1",
    "corpus",
]
NASTY_NUMBERS: list[Any] = [0, -1, 1, 2, 3, 1e6, -1e6 - 1, 1e-320, 1e308, 10**20, 10**400, 0.5, -0.0, True, False]

json_leaf = (
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12)
    | st.sampled_from(NASTY_STRINGS)
    | st.sampled_from(NASTY_NUMBERS)
)
json_value = st.recursive(
    json_leaf,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=8,
)


def paths(value: Any, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from paths(v, (*prefix, i))


def parent_of(doc: Any, path: tuple[Any, ...]) -> Any:
    for part in path[:-1]:
        doc = doc[part]
    return doc


@st.composite
def mutated_documents(draw: st.DrawFn) -> str:
    """The text of a mutated session file."""
    doc = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        all_paths = [p for p in paths(doc) if p]
        if not all_paths:
            break
        path = draw(st.sampled_from(all_paths))
        holder, key = parent_of(doc, path), path[-1]
        op = draw(st.sampled_from(["replace", "replace", "delete", "add", "duplicate"]))
        if op == "replace":
            holder[key] = draw(json_value)
        elif op == "delete":
            del holder[key]
        elif op == "add" and isinstance(holder, dict):
            holder[draw(st.text(max_size=8))] = draw(json_value)
        elif op == "duplicate" and isinstance(holder, list):
            holder.insert(int(key), copy.deepcopy(holder[key]))
    text = json.dumps(doc, allow_nan=True, ensure_ascii=draw(st.booleans()))
    corruption = draw(st.sampled_from(["none", "none", "none", "truncate", "insert"]))
    if corruption == "truncate":
        text = text[: draw(st.integers(0, len(text)))]
    elif corruption == "insert":
        at = draw(st.integers(0, len(text)))
        text = (
            text[:at] + draw(st.sampled_from(["{", "]", ",", '"', "\\", "NaN", "1e999", "\x00", "\ufeff"])) + text[at:]
        )
    return text


def validation_outcome(text: str) -> str:
    """Write a mutated session file and load it: `ok`, or which kind of refusal (the error must name the file)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s3.json"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        try:
            loaded = load_session(path)
        except InputError as exc:
            assert exc.file == str(path)
            if "invalid JSON" in str(exc):
                return "refused: not JSON"
            if str(exc.field or "").startswith("observations"):
                return "refused: an observation"
            return "refused: the document or session"
        assert loaded.session.environment == loaded.document["environment"]
        return "ok"


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(mutated_documents())
def test_any_mutated_document_validates_or_raises_input_error(text: str) -> None:
    validation_outcome(text)


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A memory holding sessions 1 and 2 of the corpus scene (SQLite and the embedded Chroma index)."""
    mem = tmp_path_factory.mktemp("template") / "mem"
    assert main(["ingest", "-q", "--memory", str(mem), str(CORPUS / "s1.json"), str(CORPUS / "s2.json")]) == 0
    return mem


@settings(max_examples=40, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=mutated_documents())
def test_ltmem_ingest_of_a_mutated_document_succeeds_or_fails_cleanly_leaving_the_memory_unchanged(
    template: Path, text: str
) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        mem = Path(tmp) / "mem"
        shutil.copytree(template, mem)
        path = Path(tmp) / "s3.json"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        before = export_text(mem)
        try:
            rc = main(["ingest", "-q", "--memory", str(mem), str(path)])
        except LtMemError as exc:  # main() turns these into exit code 1; reaching here would be a bug too
            pytest.fail(f"LtMemError escaped the CLI: {exc}")
        assert rc in (0, 1)
        after = export_text(mem)
        if rc == 1:
            assert after == before
        else:
            assert after is not None and json.loads(after)["schema"] == "ltmem.export/v1"


def test_the_mutations_yield_both_valid_and_refused_documents() -> None:
    """The properties above say something only if the mutated inputs reach both outcomes often: count them
    over the validation test's own examples (the same derandomized draws)."""
    outcomes: Counter[str] = Counter()

    @settings(max_examples=300, deadline=None, derandomize=True, database=None)
    @given(mutated_documents())
    def classify(text: str) -> None:
        outcomes[validation_outcome(text)] += 1

    classify()
    # measured: 26 accepted, 58 not JSON, 114 refused for the document or session, 102 for an observation
    assert sum(outcomes.values()) == 300
    assert outcomes["ok"] >= 15, outcomes
    for kind in ("refused: not JSON", "refused: the document or session", "refused: an observation"):
        assert outcomes[kind] >= 30, outcomes
