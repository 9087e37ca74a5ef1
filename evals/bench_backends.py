"""SQLite beside PostgreSQL (`ltmem bench --memory URL`): prints figures, asserts nothing.

- Ingest: the scaling benchmark's synthetic sessions, one at a time, into a fresh memory on each backend, both with
  the same embedded Chroma index, so that only the store differs: seconds per session.
- Tools: the tool benchmark's synthetic memory (`bench_tools.build_memory`), built in SQLite and copied to
  PostgreSQL with `ltmem migrate`'s copy: p50 per tool, in-process.
- Parallel environments: four environments ingested by one process one after another, then by four processes at
  once (each loads the text model before a common start), exact search: wall time serial / parallel.

Everything written to PostgreSQL goes into schemas of this run (`ltmem_bench_<pid>_*`, via search_path), dropped at
the end: the database's own data is never touched.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import statistics
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

from ltmem.evals.bench import synthetic_sessions
from ltmem.store.location import PgLocation

ENVIRONMENTS = 4


@contextmanager
def scratch(location: PgLocation, parts: list[str]) -> Iterator[dict[str, PgLocation]]:
    """One schema per part (created empty, dropped afterwards), each as a location of its own."""
    import psycopg
    from psycopg.conninfo import make_conninfo

    names = {part: f"ltmem_bench_{mp.current_process().pid}_{part}" for part in parts}
    with psycopg.connect(location.url, autocommit=True) as conn:
        for name in names.values():
            conn.execute(f"DROP SCHEMA IF EXISTS {name} CASCADE")
            conn.execute(f"CREATE SCHEMA {name}")
        try:
            yield {
                part: replace(
                    location, url=make_conninfo(location.url, options=f"-c search_path={name}"), shown=f"{location} "
                    f"(schema {name})"
                )
                for part, name in names.items()
            }
        finally:
            for name in names.values():
                conn.execute(f"DROP SCHEMA IF EXISTS {name} CASCADE")


def say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _warm_text_model() -> None:
    from ltmem.tools.embedding import label_similarity

    label_similarity(["chair"], ["stool"])


def ingest_seconds(memory: Path | PgLocation, docs: list[dict[str, Any]], chroma_dir: Path) -> list[float]:
    """Seconds per session, ingested one at a time (with the embedded index in `chroma_dir`)."""
    from ltmem.ingest import Ingestor
    from ltmem.sessionio import session_from_document
    from ltmem.store.location import open_store
    from ltmem.store.vectors import ChromaIndex

    out = []
    with open_store(memory) as store:
        ingestor = Ingestor(store, index=ChromaIndex(chroma_dir))
        for doc in docs:
            loaded = session_from_document(doc)
            t0 = time.perf_counter()
            ingestor.ingest([loaded])
            out.append(time.perf_counter() - t0)
    return out


def environment_docs(n: int, sessions: int) -> list[list[dict[str, Any]]]:
    out = []
    for e in range(ENVIRONMENTS):
        docs = synthetic_sessions(n, sessions=sessions, seed=100 + e)
        for d in docs:
            d["environment"] = f"bench-{e}"
        out.append(docs)
    return out


def _worker(memory: Path | PgLocation, jobs: list[list[dict[str, Any]]], start: Any, queue: Any) -> None:
    """Ingest each environment's sessions in turn (exact search); report (start, end) wall-clock times."""
    from ltmem.ingest import Ingestor
    from ltmem.sessionio import session_from_document
    from ltmem.store.location import open_store

    _warm_text_model()
    with open_store(memory) as store:
        ingestor = Ingestor(store)
        start.wait()
        t0 = time.time()
        for docs in jobs:
            ingestor.ingest([session_from_document(d) for d in docs])
        queue.put((t0, time.time()))


def wall_seconds(memory: Path | PgLocation, jobs_per_process: list[list[list[dict[str, Any]]]]) -> float:
    ctx = mp.get_context("spawn")
    queue, start = ctx.Queue(), ctx.Barrier(len(jobs_per_process))
    procs = [ctx.Process(target=_worker, args=(memory, jobs, start, queue)) for jobs in jobs_per_process]
    for p in procs:
        p.start()
    spans = [queue.get(timeout=3600) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    return max(e for _, e in spans) - min(s for s, _ in spans)


def main(location: PgLocation, n: int, sessions: int, tracks: int, repeat: int, out_json: Path | None) -> dict:
    from ltmem.evals.bench_tools import bench_in_process, build_memory
    from ltmem.store.copy import copy_memory
    from ltmem.store.location import open_store

    report: dict[str, Any] = {"observations_per_session": n, "sessions": sessions, "tracks": tracks}
    with tempfile.TemporaryDirectory() as tmp, scratch(location, ["ingest", "tools", "serial", "parallel"]) as pg:
        root = Path(tmp)
        docs = synthetic_sessions(n, sessions=sessions)
        say(f"ingest: {sessions} sessions of {n} observations into each backend ...")
        _warm_text_model()
        ingest = {
            "sqlite": ingest_seconds(root / "ingest", docs, root / "ingest"),
            "postgresql": ingest_seconds(pg["ingest"], docs, root / "ingest-pg"),
        }
        say(f"tools: building {tracks} tracks x 10 sessions, copying it to PostgreSQL ...")
        build_memory(root / "tools", tracks, 10)
        with open_store(root / "tools", read_only=True) as src, open_store(pg["tools"]) as dst:
            copy_memory(src, dst)
        tools = {"sqlite": bench_in_process(root / "tools", repeat)}
        tools["postgresql"] = bench_in_process(pg["tools"], repeat)
        say(f"parallel: {ENVIRONMENTS} environments x {sessions} sessions, serial then parallel ...")
        envs = environment_docs(n, sessions)
        parallel = {
            "postgresql": (wall_seconds(pg["serial"], [envs]), wall_seconds(pg["parallel"], [[d] for d in envs])),
            "sqlite": (wall_seconds(root / "serial", [envs]), wall_seconds(root / "parallel", [[d] for d in envs])),
        }
    print(f"\nper-session ingest ({n} observations, {sessions} sessions, embedded Chroma on both), seconds:")
    print(f"{'':>12}{'median':>10}{'max':>10}")
    for name, secs in ingest.items():
        print(f"{name:>12}{statistics.median(secs):>10.3f}{max(secs):>10.3f}")
    print(f"\ntool p50 in-process, ms ({tracks} tracks x 10 sessions; {repeat} calls each):")
    print(f"{'tool':<22}{'sqlite':>10}{'postgresql':>12}")
    for case in tools["sqlite"]:
        print(f"{case:<22}{tools['sqlite'][case][0]:>10.2f}{tools['postgresql'][case][0]:>12.2f}")
    print(f"\n{ENVIRONMENTS} environments x {sessions} sessions of {n} observations, wall seconds:")
    for name, (serial, par) in parallel.items():
        print(f"{name:>12}: serial {serial:.1f}, {ENVIRONMENTS} processes in parallel {par:.1f}: {serial / par:.2f}x")
    report.update(
        ingest_seconds=ingest,
        tool_p50_ms={k: {c: v[0] for c, v in t.items()} for k, t in tools.items()},
        parallel_wall_seconds={k: {"serial": s, "parallel": p} for k, (s, p) in parallel.items()},
    )
    if out_json:
        out_json.write_text(json.dumps(report, indent=1))
    return report
