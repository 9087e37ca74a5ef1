"""Every file of the bad-session corpus is refused with one clear line naming the file and field, and leaves
the memory exactly as it was; hostile-looking but valid data (prompt injection in labels) ingests verbatim."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from reliability._helpers import export_text

from ltmem import errors
from ltmem.cli import main
from ltmem.commands.shipped import Ingestor
from ltmem.ingestion.ingestor import load_all
from ltmem.ingestion.session_files import MAX_FILE_BYTES, load_session
from ltmem.models import Export
from ltmem.store.sqlite import SqliteStore
from ltmem.store.vectors import ChromaIndex

CORPUS = Path(__file__).resolve().parent / "corpus"
CASES: dict[str, Any] = json.loads((CORPUS / "cases.json").read_text(encoding="utf-8"))


EMPTY = Export(sessions=[], tracks=[], events=[]).model_dump_json(by_alias=True, indent=1)  # an empty memory's export


def same_memory(a: str | None, b: str | None) -> bool:
    """Exports are equal; no memory at all counts as an empty one (the library opens the store first)."""
    return (a or EMPTY) == (b or EMPTY)


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("name", sorted(CASES))
def test_corpus_case_gives_the_documented_outcome_and_errors_change_nothing(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / name
    shutil.copytree(CORPUS / name, folder)
    mem = tmp_path / "mem"
    for step in CASES[name]["steps"]:
        files = [str(folder / f) for f in step["files"]]
        before = export_text(mem)
        if step["expect"] != "ok":
            # the library raises exactly the documented class ...
            with pytest.raises(getattr(errors, step["expect"])) as info:
                loaded = load_all(files)
                with SqliteStore(mem) as store:
                    Ingestor(store, index=ChromaIndex(mem)).ingest(loaded, replace="--replace" in step.get("args", []))
            if step.get("field") is not None:
                assert getattr(info.value, "field", None) == step["field"], str(info.value)
            assert same_memory(export_text(mem), before)
        rc, out, err = run_cli(["ingest", "--memory", str(mem), *step.get("args", []), *files], capsys)
        after = export_text(mem)
        if step["expect"] == "ok":
            assert rc == 0, err
            if step.get("message"):
                assert step["message"] in out
        else:
            # ... and the CLI prints one line naming the file (and field), exit code 1
            assert rc == 1
            lines = err.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("ltmem ingest: error: "), err
            assert step["message"] in lines[0]
            if step.get("field") is not None:
                assert f"field '{step['field']}'" in lines[0] and str(folder) in lines[0]
            assert same_memory(after, before), "a refused ingest changed the memory"


def test_hostile_labels_are_stored_and_exported_verbatim(tmp_path: Path) -> None:
    labels = {}
    for name in [n for n in CASES if n.startswith("label-") and CASES[n]["steps"][0]["expect"] == "ok"]:
        doc = json.loads((CORPUS / name / "s1.json").read_text(encoding="utf-8"))
        labels[name] = doc["observations"][0]["label"]
        mem = tmp_path / name
        assert main(["ingest", "-q", "--memory", str(mem), str(CORPUS / name / "s1.json")]) == 0
        text = export_text(mem)
        assert text is not None
        exported = {t["label"] for t in json.loads(text)["tracks"]}
        assert labels[name] in exported
    assert len(labels) >= 5


def write(tmp: Path, doc: Any, name: str = "s1.json") -> Path:
    p = tmp / name
    p.write_text(json.dumps(doc), encoding="utf-8")
    return p


TINY = {"id": "o", "label": "m", "centroid": [0, 0, 0]}


def base_doc() -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((CORPUS / "label-sql" / "s1.json").read_text(encoding="utf-8"))
    return doc


@pytest.mark.parametrize(
    ("what", "mutate", "field"),
    [
        ("200001 observations", lambda d: d.__setitem__("observations", [TINY] * 200001), "observations"),
        (
            "a 5000-dimensional embedding",
            lambda d: d["observations"][0].__setitem__("embedding", [0.1] * 5000),
            "observations[0].embedding",
        ),
        (
            "10001 coverage boxes",
            lambda d: d.__setitem__("coverage", {"boxes": [[0, 0, 0, 1, 1, 1]] * 10001}),
            "coverage.boxes",
        ),
        (
            "65 metadata keys",
            lambda d: d["session"].__setitem__("metadata", {f"k{i}": i for i in range(65)}),
            "session.metadata",
        ),
        (
            "a 20 MB metadata string",
            lambda d: d["session"].__setitem__("metadata", {"note": "x" * 20_000_000}),
            "session.metadata",
        ),
    ],
)
def test_huge_arrays_are_refused_by_the_schema(tmp_path: Path, what: str, mutate: Any, field: str) -> None:
    doc = base_doc()
    mutate(doc)
    with pytest.raises(errors.InputError) as info:
        load_session(write(tmp_path, doc))
    assert info.value.field == field, what


def test_deep_nesting_is_refused_without_a_recursion_traceback(tmp_path: Path) -> None:
    p = tmp_path / "deep.json"
    text = json.dumps(base_doc())
    p.write_text(text.replace('"session": {', '"session": {"metadata": {"a": ' + "[" * 100000 + "]" * 100000 + "},", 1))
    with pytest.raises(errors.InputError, match="nested too deeply"):
        load_session(p)


def test_an_oversized_file_is_refused_before_it_is_read(tmp_path: Path) -> None:
    p = tmp_path / "big.json"
    with p.open("wb") as f:
        f.truncate(MAX_FILE_BYTES + 1)  # sparse: nothing is written to disk
    with pytest.raises(errors.InputError, match="larger than"):
        load_session(p)


def test_a_folder_or_missing_file_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(errors.InputError, match="folder"):
        load_session(tmp_path)
    with pytest.raises(errors.InputError, match="no such file"):
        load_session(tmp_path / "absent.json")


def test_an_image_linked_outside_the_folder_is_refused_before_it_is_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text("not for the embedder", encoding="utf-8")
    folder = tmp_path / "run"
    (folder / "frames").mkdir(parents=True)
    (folder / "frames" / "o1.png").symlink_to(secret)
    doc = base_doc()
    doc["observations"][0].pop("embedding")
    doc["observations"][0]["image"] = "frames/o1.png"
    session = write(folder, doc)
    mem = tmp_path / "mem"
    rc, _, err = run_cli(["ingest", "--memory", str(mem), str(session)], capsys)
    assert rc == 1 and "field 'observations[0].image'" in err and "symbolic link" in err, err
    assert same_memory(export_text(mem), None)  # nothing ingested
