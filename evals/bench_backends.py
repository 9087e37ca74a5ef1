"""SQLite beside PostgreSQL (`ltmem bench --memory URL`): prints figures, asserts nothing.

- Ingest: the scaling benchmark's synthetic sessions, one at a time, into a fresh memory on each backend, both with
  the same embedded Chroma index, so that only the store differs: seconds per session.
- Tools: the tool benchmark's synthetic memory (`bench_tools.build_memory`), built in SQLite and copied to
  PostgreSQL with `ltmem migrate`'s copy: p50 per tool, in-process.
- Parallel environments: four environments ingested by one process one after another, then by four processes at
  once (each loads the text model before a common start; one compute thread per process), exact search: wall
  time serial / parallel, and how often a PostgreSQL writer was seen waiting for a lock.

Everything written to PostgreSQL goes into schemas of this run (`ltmem_bench_<pid>_*`, via search_path), dropped at
the end: the database's own data is never touched.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from queue import Empty
from typing import Any

from ..store.location import PgLocation
from .bench import synthetic_sessions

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
                    location,
                    url=make_conninfo(location.url, options=f"-c search_path={name}"),
                    shown=f"{location} (schema {name})",
                )
                for part, name in names.items()
            }
        finally:
            for name in names.values():
                conn.execute(f"DROP SCHEMA IF EXISTS {name} CASCADE")


def say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _warm_text_model() -> None:
    from ..tools.embedding import label_similarity

    label_similarity(["chair"], ["stool"])


def ingest_seconds(memory: Path | PgLocation, docs: list[dict[str, Any]], chroma_dir: Path) -> list[float]:
    """Seconds per session, ingested one at a time (with the embedded index in `chroma_dir`)."""
    from ..commands.shipped import Ingestor
    from ..ingestion.session_files import session_from_document
    from ..store.opening import open_store
    from ..store.vectors import ChromaIndex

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


Jobs = list[list[dict[str, Any]]]
"""Each environment's session documents, in the order one process ingests them."""


def _worker(memory: Path | PgLocation, jobs: Jobs, start: Any, queue: Any) -> None:
    """Ingest each environment's sessions in turn (exact search); report (start, end) wall-clock times."""
    import torch

    from ..commands.shipped import Ingestor
    from ..ingestion.session_files import session_from_document
    from ..store.opening import open_store

    torch.set_num_threads(1)
    _warm_text_model()
    with open_store(memory) as store:
        ingestor = Ingestor(store)
        start.wait()
        t0, cpu0 = time.time(), time.process_time()
        for docs in jobs:
            ingestor.ingest([session_from_document(d) for d in docs])
        queue.put((t0, time.time(), time.process_time() - cpu0))


SINGLE_THREADED = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""Each writer process computes on one thread, so that serial work uses one core and parallel work may use more."""


def wall_seconds(memory: Path | PgLocation, jobs_per_process: list[Jobs]) -> tuple[float, float, int, int]:
    """Wall time from the first process's start to the last one's end, the processes' CPU seconds in that time, and,
    on PostgreSQL, how many samples of the writers' connections (every 50 ms) found one waiting for a lock, of how
    many samples of a writer mid-transaction."""
    ctx = mp.get_context("spawn")
    queue, start = ctx.Queue(), ctx.Barrier(len(jobs_per_process))
    saved = {k: os.environ.get(k) for k in SINGLE_THREADED}
    os.environ.update(SINGLE_THREADED)  # inherited by the spawned processes
    try:
        procs = [ctx.Process(target=_worker, args=(memory, jobs, start, queue)) for jobs in jobs_per_process]
        for p in procs:
            p.start()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    waits = busy = 0
    spans: list[tuple[float, float, float]] = []
    sampler = None
    if isinstance(memory, PgLocation):
        import psycopg

        sampler = psycopg.connect(memory.url, autocommit=True)
    try:
        while len(spans) < len(procs):
            try:
                spans.append(queue.get(timeout=0.05))
            except Empty:
                pass
            if sampler is not None:
                for event_type, state in sampler.execute(
                    "SELECT wait_event_type, state FROM pg_stat_activity WHERE application_name = 'ltmem'"
                    " AND pid <> pg_backend_pid()"
                ):
                    if state in ("active", "idle in transaction"):
                        busy += 1
                        waits += event_type == "Lock"
    finally:
        if sampler is not None:
            sampler.close()
    for p in procs:
        p.join(timeout=60)
    wall = max(e for _, e, _ in spans) - min(s for s, _, _ in spans)
    return wall, sum(c for _, _, c in spans), waits, busy


def main(location: PgLocation, n: int, sessions: int, tracks: int, repeat: int, out_json: Path | None) -> dict:
    from ..store.copy import copy_memory
    from ..store.opening import open_store
    from .bench_tools import bench_in_process, build_memory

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
    for name, ((serial, serial_cpu, _, _), (par, par_cpu, waits, busy)) in parallel.items():
        locks = f"; writers waiting on a lock in {waits} of {busy} samples" if busy else ""
        print(
            f"{name:>12}: serial {serial:.1f}, {ENVIRONMENTS} processes in parallel {par:.1f}: {serial / par:.2f}x"
            f" (CPU seconds {serial_cpu:.1f} and {par_cpu:.1f}){locks}"
        )
    report.update(
        ingest_seconds=ingest,
        tool_p50_ms={k: {c: v[0] for c, v in t.items()} for k, t in tools.items()},
        parallel={
            k: {
                "serial_s": s[0],
                "parallel_s": p[0],
                "serial_cpu_s": s[1],
                "parallel_cpu_s": p[1],
                "lock_wait_samples": p[2],
                "busy_samples": p[3],
            }
            for k, (s, p) in parallel.items()
        },
    )
    if out_json:
        out_json.write_text(json.dumps(report, indent=1))
    return report
