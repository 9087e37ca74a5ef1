"""The ingestion layer is handed its models: it imports neither perception nor the query side (nor what composes
it), directly or through the modules it imports, and `ltmem ingest` loads a model only when a session needs one.

Every import statement counts (function-level and TYPE_CHECKING ones too), as in tests/evals/test_layering.py."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from support.imports import ROOT, module_imports
from support.scenes import look, obs, session_doc
from support.scripted import write_documents

from ltmem.commands.shipped import Ingestor
from ltmem.errors import InputError
from ltmem.ingestion import ingestor
from ltmem.ingestion.ingestor import load_all
from ltmem.perception.embedding import embed_image_file
from ltmem.store.sqlite import SqliteStore

FORBIDDEN = ("ltmem.perception", "ltmem.tools", "ltmem.server", "ltmem.evals", "ltmem.commands")


def _reachable(start: list[str]) -> dict[str, list[str]]:
    """Every ltmem module reachable from `start`, with the chain of imports that reaches it."""
    chains = {m: [m] for m in start}
    todo = list(start)
    while todo:
        module = todo.pop()
        for dep in sorted(module_imports(module)):
            if dep not in chains:
                chains[dep] = [*chains[module], dep]
                todo.append(dep)
    return chains


def test_the_ingestion_package_imports_no_perception_no_query_side_and_no_caller() -> None:
    package = sorted(f"ltmem.ingestion.{p.stem}" for p in (ROOT / "ingestion").glob("*.py") if p.stem != "__init__")
    assert {"ltmem.ingestion.ingestor", "ltmem.ingestion.session_files"} <= set(package)
    chains = _reachable(["ltmem.ingestion", *package])
    assert "ltmem.memory.engine" in chains and "ltmem.store.base" in chains  # the walk does follow imports
    offenders = {m: " -> ".join(c) for m, c in chains.items() if m.startswith(FORBIDDEN)}
    assert offenders == {}


def test_the_walk_finds_what_a_composition_root_imports() -> None:
    chains = _reachable(["ltmem.commands.shipped"])
    assert {"ltmem.perception.embedding", "ltmem.tools.embedding"} <= set(chains)


def _frame(path: Path, colour: tuple[int, int, int]) -> None:
    image = np.zeros((48, 64, 3), dtype=np.uint8)
    image[12:36, 16:48] = colour
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), image)


def test_an_image_is_embedded_by_the_shipped_embedder_and_refused_by_a_layer_given_none(tmp_path: Path) -> None:
    _frame(tmp_path / "in" / "frames" / "mug.png", (30, 60, 200))
    doc = session_doc(1, [{**obs("1/a", "mug", (0, 0, 0)), "image": "frames/mug.png"}])
    loaded = load_all(write_documents([doc], tmp_path / "in"))
    with SqliteStore(tmp_path / "bare") as store, pytest.raises(InputError) as err:
        ingestor.Ingestor(store, image_embedder=None, label_similarity=None).ingest(loaded)
    assert "no image embedder" in str(err.value) and "observations[0].image" in str(err.value)
    assert "\n" not in str(err.value)
    with SqliteStore(tmp_path / "shipped") as store:
        Ingestor(store).ingest(loaded)
        (track,) = store.export("room").tracks
        stored = store.appearances("room")
    expected = embed_image_file(tmp_path / "in" / "frames" / "mug.png")
    assert track.observation_ids == ["1/a"]
    np.testing.assert_allclose(stored[0][2], expected / np.linalg.norm(expected), atol=1e-5)


def test_an_injected_label_model_decides_whether_synonyms_are_one_object(tmp_path: Path) -> None:
    sofa = look(5)
    docs = [
        session_doc(1, [obs("1/a", "sofa", (0, 0, 0), sofa)]),
        session_doc(2, [obs("2/a", "couch", (0, 0, 0), sofa)]),
    ]
    loaded = load_all(write_documents(docs, tmp_path / "in"))

    def synonyms(left: list[str], right: list[str]) -> np.ndarray:
        return np.ones((len(left), len(right)), dtype=np.float32)

    labels = {}
    for name, similarity in (("none", None), ("synonyms", synonyms)):
        with SqliteStore(tmp_path / name) as store:
            ingestor.Ingestor(store, image_embedder=None, label_similarity=similarity).ingest(loaded)
            labels[name] = sorted(t.label for t in store.export("room").tracks)
    assert len(labels["none"]) == 2 and len(labels["synonyms"]) == 1, labels


PROBE = """
import sys
from ltmem.cli import main
code = main(["ingest", "--memory", sys.argv[1], "-q", *sys.argv[2:]])
loaded = [m for m in ("torch", "sentence_transformers", "cv2", "ltmem.perception", "ltmem.tools.embedding")
          if m in sys.modules]
print("LOADED=" + ",".join(loaded) + f" CODE={code}")
"""


def _ingest_probe(mem: Path, paths: list[Path]) -> str:
    run = subprocess.run(
        [sys.executable, "-c", PROBE, str(mem), *map(str, paths)], capture_output=True, text=True, timeout=300
    )
    lines = [line for line in run.stdout.splitlines() if line.startswith("LOADED=")]
    assert run.returncode == 0 and lines, run.stderr
    return lines[-1]


def test_ltmem_ingest_loads_the_image_embedder_and_the_label_model_only_for_a_session_that_needs_them(
    tmp_path: Path,
) -> None:
    first = [session_doc(1, [obs("1/a", "mug", (0, 0, 0))]), session_doc(2, [obs("2/a", "mug", (0.01, 0, 0))])]
    assert _ingest_probe(tmp_path / "mem", write_documents(first, tmp_path / "in")) == "LOADED= CODE=0"
    _frame(tmp_path / "later" / "frames" / "cup.png", (30, 60, 200))
    needs_both = session_doc(3, [{**obs("3/a", "cup", (0.02, 0, 0)), "image": "frames/cup.png"}])
    loaded = _ingest_probe(tmp_path / "mem", write_documents([needs_both], tmp_path / "later"))
    assert loaded == "LOADED=cv2,ltmem.perception,ltmem.tools.embedding CODE=0", loaded
