"""The sentence model without torch: the numpy encoder equals sentence-transformers, its disk cache is made
once and reused, it falls back when it cannot run the shipped model, and the question path imports no torch."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ltmem.errors import LtMemError
from ltmem.tools import embedding, minilm
from ltmem.tools.embedding import SentenceTransformersEncoder, build_embedder, load_encoder, model_dir
from ltmem.tools.minilm import MiniLM
from ltmem.tools.router import PROTOTYPES

SENTENCES = [
    *(protos[0] for protos in PROTOTYPES.values()),
    "robot dog",
    "the vacuum",
    "fridge",
    "refrigerator",
    "trash bin",
    "Where is the brown basket now?",
    "Was T0012 in the same place in S1 and S10?",
    "",
    "?",
    "冰箱在哪里？",
    "Déjà vu: the café's naïve résumé",
    "chair " * 400,  # longer than the model's 256 tokens: both truncate
]


@pytest.fixture(scope="module")
def reference() -> np.ndarray:
    return SentenceTransformersEncoder(model_dir()).encode(SENTENCES)


def test_the_numpy_encoder_equals_sentence_transformers_on_fixed_sentences(reference: np.ndarray) -> None:
    ours = MiniLM(model_dir()).encode(SENTENCES)
    assert ours.shape == reference.shape == (len(SENTENCES), 384) and ours.dtype == np.float32
    cosines = np.sum(ours * reference, axis=1)
    assert cosines.min() >= 0.999, [(s[:30], round(float(c), 5)) for s, c in zip(SENTENCES, cosines, strict=True)]
    assert np.allclose(np.linalg.norm(ours, axis=1), 1.0, atol=1e-5)


def test_a_batch_gives_each_text_the_vector_it_gets_alone() -> None:
    model = MiniLM(model_dir())
    texts = ["a red chair", "the sofa near the window in the living room", "x"]
    alone = np.stack([model.encode([t])[0] for t in texts])
    batch = model.encode(texts)
    assert np.allclose(batch, alone, atol=1e-5)


def test_the_disk_cache_is_created_once_and_reused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    texts = ["the green chair", "Where is the mug now?"]
    first = build_embedder(cache=tmp_path)
    vectors = first.encode(texts)
    files = sorted(tmp_path.glob("text-*.sqlite"))
    assert len(files) == 1
    made = files[0].stat().st_mtime_ns

    def no_forward(self: MiniLM, batch: list[str]) -> np.ndarray:
        raise AssertionError(f"encoded again: {batch}")

    monkeypatch.setattr(MiniLM, "_forward", no_forward)
    second = build_embedder(cache=tmp_path)  # a new process would build the same way
    assert np.array_equal(second.encode(texts), vectors)
    assert sorted(tmp_path.glob("text-*.sqlite")) == files and files[0].stat().st_mtime_ns == made
    with pytest.raises(AssertionError, match="encoded again"):
        second.encode(["a text never cached"])


def test_an_unusable_cache_is_skipped_not_an_error(tmp_path: Path) -> None:
    blocked = tmp_path / "not-a-folder"
    blocked.write_text("a file where the cache folder should be")
    assert build_embedder(cache=blocked).one("a chair").shape == (384,)
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    good = build_embedder(cache=damaged)
    name = next(damaged.glob("text-*.sqlite")).name
    (damaged / name).write_bytes(b"not a database" * 100)
    vec = build_embedder(cache=damaged).one("a chair")
    assert np.allclose(vec, good.one("a chair"), atol=1e-6)


def test_the_cache_key_changes_with_the_model(tmp_path: Path) -> None:
    copy = tmp_path / "model"
    shutil.copytree(model_dir(), copy)
    key = embedding.model_key(copy, "numpy")
    assert key == embedding.model_key(model_dir(), "numpy") != embedding.model_key(copy, "sentence-transformers")
    config = json.loads((copy / "config.json").read_text())
    (copy / "config.json").write_text(json.dumps({**config, "layer_norm_eps": 1e-6}))
    assert embedding.model_key(copy, "numpy") != key


def test_a_model_the_numpy_encoder_cannot_run_falls_back_to_sentence_transformers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, reference: np.ndarray, caplog: pytest.LogCaptureFixture
) -> None:
    def unsupported(self: MiniLM, folder: Path) -> None:
        raise minilm.ModelFormatError("only mean pooling over absolute-position BERT is implemented")

    monkeypatch.setattr(MiniLM, "__init__", unsupported)
    emb = build_embedder(cache=tmp_path)
    assert emb.name == "sentence-transformers"
    assert "using sentence-transformers" in caplog.text
    assert np.allclose(emb.encode(SENTENCES[:3]), reference[:3], atol=1e-5)


def test_the_numpy_encoder_refuses_a_model_it_does_not_implement(tmp_path: Path) -> None:
    copy = tmp_path / "model"
    shutil.copytree(model_dir(), copy)
    config = json.loads((copy / "config.json").read_text())
    (copy / "config.json").write_text(json.dumps({**config, "hidden_act": "relu"}))
    with pytest.raises(minilm.ModelFormatError, match="relu"):
        MiniLM(copy)
    (copy / "model.safetensors").unlink()
    with pytest.raises(minilm.ModelFormatError, match="cannot read"):
        MiniLM(copy)


def test_a_folder_no_encoder_can_run_is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(LtMemError, match="cannot load the sentence model in"):
        load_encoder(tmp_path)
    with pytest.raises(LtMemError, match="LTMEM_TEXT_ENCODER must be numpy or sentence-transformers"):
        load_encoder(model_dir(), "onnx")


HEAVY = ("torch", "sentence_transformers", "transformers", "scipy", "onnxruntime", "chromadb")

_PROBE = """
import json, sys
from ltmem.cli import main
{body}
heavy = sorted({{m.split(".")[0] for m in sys.modules}} & set({heavy!r}))
print("HEAVY=" + json.dumps(heavy), file=sys.stderr)
"""


def _probe(body: str, cache: Path) -> tuple[subprocess.CompletedProcess[str], list[str]]:
    import os

    code = _PROBE.format(body=body, heavy=HEAVY)
    env = {**os.environ, "LTMEM_CACHE_DIR": str(cache)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=180, env=env)
    lines = [line for line in out.stderr.splitlines() if line.startswith("HEAVY=")]
    assert lines, out.stderr
    return out, json.loads(lines[-1][len("HEAVY=") :])


@pytest.fixture(scope="module")
def memory() -> tuple[Path, str]:
    """A real memory and a description of one of its objects."""
    from support.memories import shared_memory

    mem, truth = shared_memory(seed=7)
    return mem, f"the {truth['objects'][0]['label']} please"


@pytest.mark.parametrize("cold", [True, False], ids=["cold cache", "warm cache"])
def test_ask_and_tool_import_no_torch(
    memory: tuple[Path, str], tmp_path_factory: pytest.TempPathFactory, cold: bool
) -> None:
    mem, description = memory
    cache = tmp_path_factory.mktemp("cache") if cold else tmp_path_factory.getbasetemp() / "warm"
    cache.mkdir(exist_ok=True)
    for _ in range(1 if cold else 2):  # the warm case reads the cache the first run wrote
        asked, heavy = _probe(f"main(['ask', '--memory', {str(mem)!r}, 'Which object moved most often?'])", cache)
        assert heavy == [] and "moves" in asked.stdout, asked.stderr
    args = json.dumps({"query": description})
    tool, heavy = _probe(f"main(['tool', 'find_objects', '--memory', {str(mem)!r}, '--args', {args!r}])", cache)
    assert heavy == [] and json.loads(tool.stdout)["candidates"], tool.stderr


def test_the_mcp_server_starts_and_finds_objects_without_torch(memory: tuple[Path, str], tmp_path: Path) -> None:
    mem, description = memory
    body = f"""
import anyio
from mcp import Client
from ltmem.server.app import build_server

async def go():
    async with Client(build_server({str(mem)!r}, preload_embedder=True)) as client:
        result = await client.call_tool("find_objects", {{"query": {description!r}}})
        assert not result.is_error and result.structured_content["candidates"], result
anyio.run(go)
"""
    out, heavy = _probe(body, tmp_path)
    assert heavy == [], out.stderr
