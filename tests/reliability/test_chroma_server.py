"""The vector index on a real Chroma server (`chroma run` on 127.0.0.1): ingest, retrieval and reindex through
it give the same memory as the embedded index, for a memory folder and for PostgreSQL; one collection per
environment; a server that is down is a clear one-line error that leaves the memory unchanged."""

from __future__ import annotations

import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from reliability._helpers import PYTHON, child_env, clear_chroma_cache, export_text

from ltmem.cli import main
from ltmem.commands.shipped import Ingestor
from ltmem.errors import StoreError
from ltmem.evals.simulate import simulate, write_simulation
from ltmem.ingestion.ingestor import load_all
from ltmem.store.opening import open_store
from ltmem.store.sqlite import SqliteStore
from ltmem.store.vectors import ChromaIndex, collection_name

CHROMA = Path(PYTHON).with_name("chroma")
READY_TIMEOUT_S = 60.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_chroma(path: Path) -> tuple[subprocess.Popen[bytes], str]:
    if not CHROMA.exists() and shutil.which("chroma") is None:
        pytest.skip("the `chroma` command (chromadb's server) is not installed next to this Python")
    exe = str(CHROMA) if CHROMA.exists() else str(shutil.which("chroma"))
    port = free_port()
    proc = subprocess.Popen(
        [exe, "run", "--path", str(path), "--host", "127.0.0.1", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=child_env(),
    )
    url = f"http://127.0.0.1:{port}"
    end = time.monotonic() + READY_TIMEOUT_S
    while time.monotonic() < end:
        if proc.poll() is not None:
            err = proc.stderr.read().decode(errors="replace")[-500:] if proc.stderr else ""
            pytest.skip(f"the Chroma server could not start here: {err.strip() or 'exit ' + str(proc.returncode)}")
        try:
            if httpx.get(f"{url}/api/v2/heartbeat", timeout=1.0).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    proc.kill()
    proc.wait(30)
    pytest.skip(f"the Chroma server did not answer within {READY_TIMEOUT_S:.0f} s")


def stop(proc: subprocess.Popen[bytes]) -> None:
    proc.terminate()
    try:
        proc.wait(30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(30)


@pytest.fixture(scope="module")
def chroma_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    proc, url = start_chroma(tmp_path_factory.mktemp("chroma-server"))
    try:
        yield url
    finally:
        stop(proc)


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = tmp_path_factory.mktemp("scene")
    write_simulation(simulate(31), out)
    return sorted((out / "sessions").glob("*.json"))


def test_ingest_through_a_chroma_server_gives_the_embedded_export_and_one_collection_per_environment(
    tmp_path: Path, chroma_url: str, scene: list[Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    embedded, served = tmp_path / "embedded", tmp_path / "served"
    assert main(["ingest", "-q", "--memory", str(embedded), *map(str, scene)]) == 0
    monkeypatch.setenv("LTMEM_CHROMA_URL", chroma_url)  # selected by the environment variable
    assert main(["ingest", "-q", "--memory", str(served), *map(str, scene)]) == 0
    assert export_text(served) == export_text(embedded)
    assert not (served / "chroma").exists(), "the served memory must not open an embedded index"

    # a second environment (another robot's place) gets its own collection on the same server
    other = tmp_path / "other"
    for f in scene[:3]:
        (other / f.name).parent.mkdir(parents=True, exist_ok=True)
        (other / f.name).write_text(f.read_text().replace('"lab-sim"', '"lab-2"'), encoding="utf-8")
    monkeypatch.delenv("LTMEM_CHROMA_URL")
    rc = main(["ingest", "-q", "--memory", str(served), "--chroma-url", chroma_url, *map(str, sorted(other.iterdir()))])
    assert rc == 0
    index = ChromaIndex(url=chroma_url)
    names = {c.name for c in index.client.list_collections()}
    assert {collection_name("lab-sim"), collection_name("lab-2")} <= names
    with SqliteStore(served, read_only=True) as store:
        for env in ("lab-sim", "lab-2"):
            assert index.count(env) == len(store.appearances(env))


def test_retrieval_through_the_server_finds_each_track_by_its_own_appearance(
    tmp_path: Path, chroma_url: str, scene: list[Path]
) -> None:
    mem = tmp_path / "mem"
    assert main(["ingest", "-q", "--memory", str(mem), "--chroma-url", chroma_url, *map(str, scene)]) == 0
    with SqliteStore(mem, read_only=True) as store:
        indexed = store.indexed_vectors("lab-sim")  # what the index holds (re-written only once drifted)
        current = {tid: v for tid, _, v in store.appearances("lab-sim")}
    assert set(indexed) == set(current)
    retriever = ChromaIndex(url=chroma_url).retriever("lab-sim")
    ids = sorted(indexed)
    exact = retriever.query(np.vstack([indexed[t] for t in ids]), k=3)
    by_current = retriever.query(np.vstack([current[t] for t in ids]), k=1)
    for tid, found, now in zip(ids, exact, by_current, strict=True):
        assert found[0][0] == tid and found[0][1] == pytest.approx(1.0, abs=1e-4)
        assert len(found) == 3 and found[0][1] >= found[1][1] >= found[2][1]
        assert now[0][0] == tid  # the current appearance still finds its own track first


def test_reindex_and_repair_through_the_server_restore_a_lost_collection(
    tmp_path: Path, chroma_url: str, scene: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    mem = tmp_path / "mem"
    assert main(["ingest", "-q", "--memory", str(mem), "--chroma-url", chroma_url, *map(str, scene[:6])]) == 0
    with SqliteStore(mem, read_only=True) as store:
        n = len(store.appearances("lab-sim"))
    index = ChromaIndex(url=chroma_url)
    index.drop("lab-sim")  # the server lost the collection
    assert index.count("lab-sim") == 0
    capsys.readouterr()
    assert main(["reindex", "--memory", str(mem), "--chroma-url", chroma_url]) == 0
    assert capsys.readouterr().out.strip() == f"lab-sim: {n} track vectors indexed"
    assert ChromaIndex(url=chroma_url).count("lab-sim") == n

    index.drop("lab-sim")  # lost again: the next ingest rebuilds it before matching anything
    before = export_text(mem)
    with SqliteStore(mem) as store:
        Ingestor(store, index=ChromaIndex(url=chroma_url)).ensure_index("lab-sim")
    assert ChromaIndex(url=chroma_url).count("lab-sim") == n
    assert export_text(mem) == before
    assert main(["ingest", "-q", "--memory", str(mem), "--chroma-url", chroma_url, *map(str, scene)]) == 0
    reference = tmp_path / "reference"
    assert main(["ingest", "-q", "--memory", str(reference), *map(str, scene)]) == 0
    clear_chroma_cache()
    assert export_text(mem) == export_text(reference)


def test_a_chroma_server_that_is_down_is_one_clear_error_and_changes_nothing(tmp_path: Path, scene: list[Path]) -> None:
    proc, url = start_chroma(tmp_path / "short-lived")
    mem = tmp_path / "mem"
    try:
        assert main(["ingest", "-q", "--memory", str(mem), "--chroma-url", url, *map(str, scene[:3])]) == 0
        live = ChromaIndex(url=url)  # connected while the server is up
        assert live.count("lab-sim") > 0
    finally:
        stop(proc)
    before = export_text(mem)
    run = subprocess.run(
        [PYTHON, "-m", "ltmem", "ingest", "--memory", str(mem), "--chroma-url", url, *map(str, scene)],
        capture_output=True,
        env=child_env(),
        timeout=120,
    )
    lines = run.stderr.decode().strip().splitlines()
    assert run.returncode == 1 and len(lines) == 1 and lines[0].startswith("ltmem ingest: error:"), lines
    assert "vector index" in lines[0]
    assert export_text(mem) == before
    with pytest.raises(StoreError, match="vector index at http"):
        live.count("lab-sim")
    with SqliteStore(mem) as store, pytest.raises(StoreError, match="vector index"):
        Ingestor(store, index=live).ingest(load_all(scene))
    assert export_text(mem) == before


def test_a_postgresql_memory_indexes_through_the_server_and_reindex_rebuilds_it_from_postgresql(
    tmp_path: Path, chroma_url: str, scene: list[Path], pg_url: str
) -> None:
    files = []
    for f in scene[:5]:  # an environment of its own: no other test's memory shares its collection
        files.append(tmp_path / "in" / f.name)
        files[-1].parent.mkdir(exist_ok=True)
        files[-1].write_text(f.read_text().replace('"lab-sim"', '"pg-lab"'), encoding="utf-8")
    embedded = tmp_path / "embedded"
    assert main(["ingest", "-q", "--memory", str(embedded), *map(str, files)]) == 0
    assert main(["ingest", "-q", "--memory", pg_url, "--chroma-url", chroma_url, *map(str, files)]) == 0
    assert export_text(pg_url) == export_text(embedded)
    index = ChromaIndex(url=chroma_url)
    with open_store(pg_url, read_only=True) as store:
        tracks = len(store.appearances("pg-lab"))
        assert store.index_status("pg-lab") == (5, 5)
    assert tracks > 0 and index.count("pg-lab") == tracks
    index.drop("pg-lab")  # the server lost the collection
    assert main(["reindex", "--memory", pg_url, "--chroma-url", chroma_url]) == 0
    assert ChromaIndex(url=chroma_url).count("pg-lab") == tracks
