"""Ingest into a real store (SQLite with its Chroma collection, and PostgreSQL); bad input leaves the memory exactly
as it was."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from support.backends import Backend
from support.scenes import look, obs, session_doc

from ltmem.cli import main
from ltmem.commands.shipped import Ingestor
from ltmem.errors import ConflictError, InputError, NotFoundError
from ltmem.ingestion.ingestor import load_all
from ltmem.memory.engine import process_session
from ltmem.memory.state import EnvironmentState
from ltmem.models import SessionFile
from ltmem.store.schema import SCHEMA_VERSION
from ltmem.store.sqlite import SqliteStore
from ltmem.store.vectors import ChromaIndex

MUG, BAG, LAMP = look(1), look(2), look(3)


def scene() -> list[dict]:
    return [
        session_doc(1, [obs("1/a", "mug", (0, 0, 0), MUG), obs("1/b", "tote bag", (2, 0, 0), BAG)]),
        session_doc(2, [obs("2/a", "mug", (1.5, 0, 0), MUG), obs("2/b", "tote bag", (2.02, 0, 0), BAG)]),
        session_doc(3, [obs("3/b", "tote bag", (2.0, 0.02, 0), BAG), obs("3/c", "lamp", (4, 4, 1), LAMP)]),
    ]


def write(tmp: Path, docs: list[dict], name: str = "s") -> list[Path]:
    tmp.mkdir(parents=True, exist_ok=True)
    paths = []
    for d in docs:
        p = tmp / f"{name}{d['session']['index']:02d}.json"
        p.write_text(json.dumps(d))
        paths.append(p)
    return paths


def export(mem: Path) -> str:
    with SqliteStore(mem, read_only=True) as s:
        return s.export().model_dump_json()


def ingest(mem: Path, paths: list[Path], **kw) -> list:  # type: ignore[no-untyped-def]
    with SqliteStore(mem) as store:
        return Ingestor(store, index=ChromaIndex(mem)).ingest(load_all(paths), **kw)


def test_the_memory_remembers_which_sessions_no_integrity_check_could_verify(tmp_path: Path, backend: Backend) -> None:
    # Sessions 2 and 3 have too few anchors to be checked; the first session defines the frame and is not counted.
    summaries = backend.ingest(write(tmp_path / "in", scene()))
    assert [s.integrity["status"] for s in summaries] == ["unverifiable"] * 3
    with backend.open(read_only=True) as st:
        assert st.load_state("room").unverified_sessions == {2, 3}


def noisy_room(shift_at: int, shift_m: float, sessions: int = 5, seed: int = 0) -> list[dict]:
    """Five large objects whose places scatter ~25 cm per axis between sessions; one session is shifted."""
    rng = np.random.default_rng(seed)
    labels = ["fridge", "sofa", "printer", "shelf", "desk"]
    places = np.column_stack([rng.uniform(0.5, 7.5, 5), rng.uniform(0.5, 5.5, 5), rng.uniform(0.2, 1.0, 5)])
    docs = []
    for idx in range(1, sessions + 1):
        pts = places + rng.normal(0, 0.25, places.shape) + ([shift_m, 0.0, 0.0] if idx == shift_at else 0.0)
        docs.append(session_doc(idx, [obs(f"{idx}/{n}", n, tuple(p)) for n, p in zip(labels, pts, strict=True)]))
    return docs


def test_a_session_verified_on_a_shift_it_could_not_show_is_remembered_as_not_vouching(
    tmp_path: Path, backend: Backend
) -> None:
    # Session 4 is 0.5 m off, on five noisy anchors: verified, with an estimated shift above tau_align (0.3 m) that
    # is not significant. The store reads back what the engine decided: its places are no anchors until seen again.
    summaries = backend.ingest(write(tmp_path / "in", noisy_room(4, 0.5)))
    fourth = summaries[3].integrity
    assert fourth["status"] == "verified" and fourth["shift_m"] >= 0.3, fourth
    with backend.open(read_only=True) as st:
        unverified = st.load_state("room").unverified_sessions
    assert 4 in unverified
    state = EnvironmentState("room")
    for doc in noisy_room(4, 0.5):
        state = process_session(state, SessionFile.model_validate(doc)).state
    assert state.unverified_sessions == unverified


def test_ingest_writes_tri_memory_and_the_vector_index(tmp_path: Path, backend: Backend) -> None:
    summaries = backend.ingest(write(tmp_path / "in", scene()))
    assert [s.status for s in summaries] == ["ingested"] * 3
    with backend.open(read_only=True) as st:
        ex = st.export()
        tracks = {t.label: t for t in ex.tracks}
        assert tracks["mug"].observation_ids == ["1/a", "2/a"]
        assert tracks["mug"].move_count == 1 and tracks["mug"].state.status.value == "absent"
        types = [(e.session, e.type.value) for e in ex.events if e.track_id == tracks["mug"].track_id]
        assert types == [(1, "APPEAR"), (2, "MOVE"), (3, "DISAPPEAR")]
        assert st.label_counts("room")[3] == {"lamp": 1, "tote bag": 1}
        hist = st.volatility_history("room")[tracks["mug"].track_id]
        assert [s for s, _ in hist] == [1, 2, 3] and hist[1][1] > hist[0][1]
        assert st.conn.execute("SELECT MAX(version) FROM schema_migrations").fetchone()[0] == SCHEMA_VERSION
    if backend.name == "sqlite":
        assert ChromaIndex(backend.memory).count("room") == 3


def test_reingesting_identical_sessions_changes_nothing(tmp_path: Path, backend: Backend) -> None:
    paths = write(tmp_path / "in", scene())
    backend.ingest(paths)
    before = backend.export()
    assert [s.status for s in backend.ingest(paths)] == ["unchanged"] * 3
    assert backend.export() == before


def test_a_different_file_with_a_used_index_is_refused_then_replaced_on_request(
    tmp_path: Path, backend: Backend
) -> None:
    docs = scene()
    backend.ingest(write(tmp_path / "in", docs))
    before = backend.export()
    changed = json.loads(json.dumps(docs[1]))
    changed["observations"][0]["centroid"] = [0.02, 0, 0]  # the mug did not move after all
    path = write(tmp_path / "fix", [changed])
    with pytest.raises(ConflictError, match="--replace"):
        backend.ingest(path)
    assert backend.export() == before
    summaries = backend.ingest(path, replace=True)
    assert [s.status for s in summaries] == ["re-derived", "ingested", "re-derived"]
    with backend.open(read_only=True) as st:
        mug = next(t for t in st.export().tracks if t.label == "mug")
        assert mug.move_count == 0
    if backend.name == "sqlite":
        assert ChromaIndex(backend.memory).count("room") == 3


def test_an_earlier_session_is_inserted_only_with_replace(tmp_path: Path, backend: Backend) -> None:
    docs = scene()
    backend.ingest(write(tmp_path / "a", [docs[0], docs[2]]))
    with pytest.raises(ConflictError, match="comes before"):
        backend.ingest(write(tmp_path / "b", [docs[1]]))
    backend.ingest(write(tmp_path / "b", [docs[1]]), replace=True)
    fresh = tmp_path / "fresh"
    ingest(fresh, write(tmp_path / "all", docs))
    assert backend.export() == Backend("sqlite", fresh).export()


BAD = {
    "truncated.json": lambda d: json.dumps(d)[:-20],
    "nan.json": lambda d: json.dumps(d).replace("[4, 4, 1]", "[NaN, 4, 1]", 1),
    "infinity.json": lambda d: json.dumps(d).replace("[4, 4, 1]", "[1e999, 4, 1]", 1),
    "wrong-type.json": lambda d: json.dumps({**d, "observations": [{**d["observations"][0], "centroid": "here"}]}),
    "missing-label.json": lambda d: json.dumps({**d, "observations": [{"id": "x", "centroid": [0, 0, 0]}]}),
    "duplicate-id.json": lambda d: json.dumps({**d, "observations": [d["observations"][0], d["observations"][0]]}),
    "short-embedding.json": lambda d: json.dumps(
        {**d, "observations": [d["observations"][0], {**d["observations"][1], "embedding": [0.1, 0.2]}]}
    ),
    "bad-schema.json": lambda d: json.dumps({**d, "schema": "ltmem.session/v0"}),
    "index-zero.json": lambda d: json.dumps({**d, "session": {"index": 0}}),
    "escaping-image.json": lambda d: json.dumps(
        {**d, "observations": [{"id": "x", "label": "y", "centroid": [0, 0, 0], "image": "../../etc/passwd"}]}
    ),
    "control-char-label.json": lambda d: json.dumps(
        {**d, "observations": [{"id": "x", "label": "mu\u0007g", "centroid": [0, 0, 0]}]}
    ),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_input_is_a_clear_error_naming_the_file_and_leaves_memory_unchanged(
    tmp_path: Path, name: str, backend: Backend
) -> None:
    backend.ingest(write(tmp_path / "in", scene()[:2]))
    before = backend.export()
    bad = tmp_path / name
    doc = scene()[2]
    bad.write_text(BAD[name](doc))
    assert bad.read_text() != json.dumps(doc)
    good_next = write(tmp_path / "later", [scene()[2]])[0]
    with pytest.raises(InputError) as err:
        backend.ingest([good_next, bad])
    assert str(bad) in str(err.value)
    assert backend.export() == before


def test_an_embedding_dimension_change_against_memory_names_the_field(tmp_path: Path) -> None:
    mem = tmp_path / "mem"
    ingest(mem, write(tmp_path / "in", scene()[:2]))
    doc = session_doc(3, [obs("3/a", "mug", (0, 0, 0), look(1, dim=8))])
    with pytest.raises(InputError, match=r"observations\[0\]\.embedding.*8 dimensions.*16"):
        ingest(mem, write(tmp_path / "x", [doc]))


def test_cli_ingest_and_export_round_trip(tmp_path: Path, capsys: pytest.CaptureFixture[str], backend: Backend) -> None:
    paths = [str(p) for p in write(tmp_path / "in", scene())]
    assert main(["ingest", "--memory", backend.arg, *paths]) == 0
    out = capsys.readouterr().out
    assert "room S2 (index 2): 2 observations, 2 matches, 0 new tracks; events MOVE=1 NONE=1" in out
    assert main(["export", "--memory", backend.arg]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["schema"] == "ltmem.export/v1"
    assert {"environment", "index", "id", "recorded_at", "held", "integrity"} == set(doc["sessions"][0])
    assert doc["sessions"][0]["integrity"]["status"] == "unverifiable"  # the first session has nothing to compare
    assert {"track_id", "label", "observation_ids", "volatility", "move_count", "state"} <= set(doc["tracks"][0])
    assert {"track_id", "session", "type", "observation_id", "position", "previous_position", "displacement_m"} <= set(
        doc["events"][0]
    )


def test_cli_errors_are_one_line_and_exit_non_zero(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    assert main(["ingest", "--memory", str(tmp_path / "m"), str(bad)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "invalid JSON" in err[0]
    assert main(["export", "--memory", str(tmp_path / "nowhere")]) == 1
    assert "no LT-Mem memory" in capsys.readouterr().err


def test_unknown_environment_says_what_exists(tmp_path: Path) -> None:
    mem = tmp_path / "mem"
    ingest(mem, write(tmp_path / "in", scene()[:1]))
    with SqliteStore(mem, read_only=True) as st, pytest.raises(NotFoundError, match="room"):
        st.export("garage")


def test_the_vector_index_is_rebuilt_when_it_lags_behind_sqlite(tmp_path: Path) -> None:
    mem = tmp_path / "mem"
    ingest(mem, write(tmp_path / "in", scene()[:2]))
    ChromaIndex(mem).drop("room")  # as if a crash hit between the SQLite commit and the index update
    ingest(mem, write(tmp_path / "in", scene()[2:]))
    fresh = tmp_path / "fresh"
    ingest(fresh, write(tmp_path / "all", scene()))
    assert export(mem) == export(fresh)
    assert ChromaIndex(mem).count("room") == 3


def test_a_renamed_track_keeps_its_other_name_across_ingests(
    tmp_path: Path, backend: Backend, capsys: pytest.CaptureFixture[str]
) -> None:
    # A backpack seen as "rucksack" in place (the shipped text model calls the two unrelated) is re-identified by
    # place and calibrated look; the memory keeps the name, so a later ingest matches a rucksack carried off to it.
    def context(k: int) -> list[dict]:  # type: ignore[type-arg]
        return [
            obs(f"{k}/c{j}", "crate", (4.0 + 2 * j, 3.0, 0.5), look(100 + 17 * k + j, like=look(50 + j), cos=0.97))
            for j in range(5)
        ]

    docs = [session_doc(k, [obs(f"{k}/bp", "backpack", (1, 1, 0.2), look(20)), *context(k)]) for k in (1, 2, 3)]
    renamed = obs("4/rs", "rucksack", (1.05, 1, 0.2), look(21, like=look(20), cos=0.97))
    docs.append(session_doc(4, [renamed, *context(4)]))
    backend.ingest(write(tmp_path / "in", docs))
    with backend.open(read_only=True) as st:
        backpack = next(t for t in st.load_state("room").tracks.values() if t.label == "backpack")
        assert backpack.aliases == ("rucksack",)
    later = session_doc(5, [obs("5/rs", "rucksack", (3.5, 1, 0.2), look(20)), *context(5)])
    backend.ingest(write(tmp_path / "in", [later], name="t"))
    with backend.open(read_only=True) as st:
        ex = st.export()
        track = next(t for t in ex.tracks if t.track_id == backpack.track_id)
        assert track.observation_ids[-2:] == ["4/rs", "5/rs"] and "rucksack" in track.label_variants
        assert [e.type.value for e in ex.events if e.track_id == backpack.track_id and e.session == 5] == ["MOVE"]
    capsys.readouterr()
    args = json.dumps({"environment": "room", "object": "rucksack"})  # the query side knows the name too
    assert main(["tool", "get_live", "--memory", backend.arg, "--args", args]) == 0
    assert [o["track_id"] for o in json.loads(capsys.readouterr().out)["objects"]] == [backpack.track_id]
