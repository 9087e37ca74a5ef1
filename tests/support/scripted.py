"""A real memory of the scripted scene (`LAB`, `PARKING_CARS`): the script is written as `ltmem.session/v1`
documents and ingested by the real store (`SqliteStore` + `ChromaIndex`), so the query-side tests can assert
its known events exactly.

Each object has a fixed, distinct appearance (rows of a seeded random orthonormal basis: every pair of
objects has cosine 0, so re-identification rests on appearance and never confuses two objects). Sessions
carry no coverage, so the whole room counts as observed: an object left out of a session after "gone" is
simply not observed there. Track ids come from the engine (T0001, ... in order of first appearance, by
observation order within a session), so tests resolve them by label (`track_ids`).
"""

from __future__ import annotations

import atexit
import json
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ltmem.commands.shipped import Ingestor
from ltmem.ingestion.ingestor import load_all
from ltmem.store.sqlite import SqliteStore
from ltmem.store.vectors import ChromaIndex

Script = dict[str, tuple[str, float, dict[int, Any]]]
"""`{name: (label, volatility, {session: position | "gone"})}`; the volatility is the script's guess, which
the engine does not read (it derives its own from the label prior and the events)."""

LAB: Script = {
    "robot dog": (
        "robot dog",
        0.45,
        {
            1: (0, 0, 0),
            2: (0, 0, 0),
            3: (0, 0, 0),
            4: (0, 0, 0),
            5: (0, 0, 0),
            6: (2, 1, 0),
            7: (2, 1, 0),
            8: (2, 1, 0),
            9: (3, 3, 0),
            10: (3, 3, 0),
        },
    ),
    "scissors": (
        "scissors",
        0.8,
        {3: (1, 1, 1), 4: (1, 1, 1), 5: (2, 2, 1), 6: (2, 2, 1), 7: "gone", 8: (1, 2, 1), 9: (1, 2, 1), 10: (1, 2, 1)},
    ),
    "brown basket": (
        "brown basket",
        0.9,
        {
            1: (5, 0, 0),
            2: (5, 0, 0),
            3: (6, 0, 0),
            4: (6, 0, 0),
            5: (5, 1, 0),
            6: (4, 1, 0),
            7: (4, 1, 0),
            8: (4, 3, 0),
            9: (4, 3, 0),
            10: (4, 3, 0),
        },
    ),
    "vacuum cleaner": (
        "vacuum cleaner",
        0.5,
        {1: (7, 7, 0), 2: (7, 7, 0), 3: (7, 7, 0), 4: (7, 7, 0), 5: (7, 7, 0), 6: (7, 7, 0), 7: (7, 7, 0), 8: "gone"},
    ),
    "green chair": (
        "green chair",
        0.55,
        {
            1: (2, 5, 0),
            2: (2, 5, 0),
            3: (2, 5, 0),
            4: (2, 5, 0),
            5: "gone",
            9: (2.95, 0.89, 0.25),
            10: (2.95, 0.89, 0.25),
        },
    ),
    "fridge": ("fridge", 0.02, {k: (9, 9, 0.9) for k in range(1, 11)}),
    "blue tote bag": (
        "blue tote bag",
        0.7,
        {
            2: (1, 7, 0),
            3: (1, 7, 0),
            4: (3, 7, 0),
            5: (3, 7, 0),
            6: "gone",
            7: (0, 6, 0),
            8: (0, 6, 0),
            9: (0, 6, 0),
            10: (0, 6, 0),
        },
    ),
    "white board": (
        "white board",
        0.3,
        {
            1: (8, 0, 1),
            2: (8, 0, 1),
            3: (8, 0, 1),
            4: (8, 2, 1),
            5: (8, 2, 1),
            6: (8, 2, 1),
            7: (8, 4, 1),
            8: (8, 4, 1),
            9: (8, 4, 1),
            10: (8, 4, 1),
        },
    ),
    "printer": ("printer", 0.03, {k: (-1.75, 0.28, 0.5) for k in range(1, 11)}),
    "white chair": ("white chair", 0.5, {k: (6, 6, 0) for k in range(1, 11)}),
}
"""A ten-object, ten-session lab with the taxonomy's facts: the scissors first appear in S3; the robot dog moves
in S6 and S9; the brown basket moves most (4 times); the vacuum is gone from S8; the green chair comes back in
S9; the fridge is the most stable and stays in place; the white board last moved in S7."""

LAB_SESSIONS = 10

OFFICE: Script = {
    "backpack by the sofa": ("backpack", 0.6, {k: (1.0, 0.0, 0.0) for k in range(1, 5)}),
    "backpack by the desk": ("backpack", 0.6, {1: (8, 4, 0), 2: (8, 4, 0), 3: (8, 7, 0), 4: (8, 7, 0)}),
    "stool that stays": ("stool", 0.5, {k: (4.0, 4.0, 0.0) for k in range(1, 5)}),
    "stool that goes": ("stool", 0.5, {1: (5, 1, 0), 2: (5, 1, 0), 3: "gone"}),
    "sofa": ("sofa", 0.05, {k: (0.0, 0.5, 0.0) for k in range(1, 5)}),
    "desk": ("desk", 0.05, {k: (9.0, 9.0, 0.0) for k in range(1, 5)}),
}
"""A four-session office with two objects per label: two backpacks (T0001 stays by the sofa, T0002 by the desk
moves in S3) and two stools (T0003 stays, T0004 is gone from S3), with a sofa (T0005) and a desk (T0006)."""

OFFICE_SESSIONS = 4

PARKING_CARS = {1: 12, 2: 30, 3: 25, 4: 8, 5: 40, 6: 22}
"""Cars per session in the parking lot: busiest S5, quietest S4. Each car is seen in one session only (at
(i, 0, 0), i = 0, 1, ...) and is gone in the next."""

PARKING_WEEKDAYS = {1: "Mon", 2: "Tue", 3: "Wed", 4: "Sun", 5: "Fri", 6: "Sat"}

EMBEDDING_DIM = 16
PARKING_EMBEDDING_DIM = 160
"""Enough dimensions for one orthogonal appearance per car (137 cars)."""


def parking_script() -> Script:
    script: Script = {}
    for k, cars in PARKING_CARS.items():
        for i in range(cars):
            seen: dict[int, Any] = {k: (float(i), 0.0, 0.0)}
            if k < len(PARKING_CARS):
                seen[k + 1] = "gone"
            script[f"car S{k} #{i}"] = ("car", 0.9, seen)
    return script


def appearances(names: Iterable[str], dim: int, seed: int) -> dict[str, list[float]]:
    """A fixed, distinct unit vector per name: rows of a seeded random orthonormal basis (pairwise cosine 0)."""
    names = list(names)
    if len(names) > dim:
        raise ValueError(f"{len(names)} objects need at least as many dimensions, not {dim}")
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((dim, dim)))
    return {name: [round(float(x), 6) for x in q[:, j]] for j, name in enumerate(names)}


def session_documents(
    environment: str,
    n_sessions: int,
    script: Script,
    *,
    dim: int = EMBEDDING_DIM,
    seed: int = 0,
    metadata: dict[int, dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    """One `ltmem.session/v1` document per session: an observation for every object the script places in it,
    in the script's order; objects "gone" or not listed are not observed. No coverage: the whole room counts
    as observed."""
    look = appearances(script, dim, seed)
    docs = []
    for k in range(1, n_sessions + 1):
        observations = []
        for n, (name, (label, _volatility, seen)) in enumerate(script.items()):
            where = seen.get(k)
            if where is None or where == "gone":
                continue
            observations.append(
                {
                    "id": f"{environment}-S{k}-o{n:04d}",
                    "label": label,
                    "centroid": [float(v) for v in where],
                    "embedding": look[name],
                    "confidence": 0.9,
                }
            )
        session: dict[str, Any] = {"index": k, "id": f"S{k}"}
        if metadata and k in metadata:
            session["metadata"] = metadata[k]
        docs.append(
            {"schema": "ltmem.session/v1", "environment": environment, "session": session, "observations": observations}
        )
    return docs


def write_documents(docs: Iterable[dict[str, Any]], folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for doc in docs:
        path = folder / f"{doc['environment']}-{doc['session']['index']:03d}.json"
        path.write_text(json.dumps(doc, indent=1), encoding="utf-8")
        paths.append(path)
    return paths


def ingest(paths: list[Path], mem: Path) -> Path:
    """Ingest session files with the real Ingestor into the memory folder `mem`."""
    with SqliteStore(mem) as store:
        Ingestor(store, index=ChromaIndex(mem)).ingest(load_all(paths))
    return mem


def scripted_memory(root: Path, with_parking: bool = False) -> Path:
    """Write the scripted lab (and, with `with_parking`, the parking lot) as session files under `root/sessions`
    and ingest them into the real memory folder `root/mem`, which is returned."""
    docs = session_documents("lab", LAB_SESSIONS, LAB, seed=1)
    if with_parking:
        weekdays = {k: {"weekday": d} for k, d in PARKING_WEEKDAYS.items()}
        docs += session_documents(
            "parking", len(PARKING_CARS), parking_script(), dim=PARKING_EMBEDDING_DIM, seed=2, metadata=weekdays
        )
    return ingest(write_documents(docs, root / "sessions"), root / "mem")


def office_memory(root: Path) -> Path:
    """The scripted office (`OFFICE`) as session files under `root/sessions`, ingested into `root/mem`."""
    docs = session_documents("office", OFFICE_SESSIONS, OFFICE, seed=3)
    return ingest(write_documents(docs, root / "sessions"), root / "mem")


_CACHE: dict[str, Path] = {}
_ROOT: Path | None = None


def _shared(name: str, build: Any) -> Path:
    global _ROOT
    if name not in _CACHE:
        if _ROOT is None:
            _ROOT = Path(tempfile.mkdtemp(prefix="ltmem-scripted-"))
            atexit.register(shutil.rmtree, _ROOT, True)
        _CACHE[name] = build(_ROOT / name)
    return _CACHE[name]


def shared_scripted_memory(with_parking: bool = True) -> Path:
    """The scripted memory, built once per test process (open it read-only; do not write to it)."""
    name = "lab-parking" if with_parking else "lab"
    return _shared(name, lambda root: scripted_memory(root, with_parking))


def shared_office_memory() -> Path:
    """The scripted office (two objects per label), built once per test process (open it read-only)."""
    return _shared("office", office_memory)


def track_ids(store: Any, environment: str = "lab") -> dict[str, str]:
    """Track id by label, as the real engine assigned them (labels of the lab are unique)."""
    out: dict[str, str] = {}
    for t in store.tracks(environment):
        if t.label in out:
            raise ValueError(f"label {t.label!r} names more than one track")
        out[t.label] = t.track_id
    return out
