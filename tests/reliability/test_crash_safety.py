"""`ltmem ingest` killed with SIGKILL at random points, into SQLite and into PostgreSQL: after every kill the memory
opens, holds whole sessions only (its export is exactly the uninterrupted run's export after that many sessions),
the vector index agrees with SQLite or is repaired, and re-running the ingest ends with the uninterrupted run's
export (the reference is always ingested into SQLite: PostgreSQL must give the very same memory)."""

from __future__ import annotations

import json
import os
import random
import selectors
import shutil
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from reliability._helpers import PYTHON, check_consistent, child_env, clear_chroma_cache, reference_exports
from support.postgres import PostgresServer

from ltmem.cli import main
from ltmem.commands.shipped import Ingestor
from ltmem.evals.simulate import simulate, write_simulation
from ltmem.store.sqlite import DB_NAME, SqliteStore
from ltmem.store.vectors import ChromaIndex

SEED = 20261212
SESSIONS = 14
MIN_KILLS = {"sqlite": 22, "postgresql": 10}
"""Fewer on PostgreSQL: its transactions are PostgreSQL's own; the kills check that ours are whole sessions."""
REPLACE_KILLS = 3
RUN_TIMEOUT_S = 60.0


def start_ingest(mem: Path | str, files: list[Path]) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [PYTHON, "-m", "ltmem", "ingest", "--memory", str(mem), *map(str, files)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=child_env(),
    )


def run_until_killed(proc: subprocess.Popen[bytes], lines: int, delay_s: float) -> bool:
    """Wait for `lines` newly ingested sessions (bounded), then `delay_s`, then SIGKILL; False if it finished
    first. Lines of sessions already in memory ("unchanged") do not count."""
    assert proc.stdout is not None
    deadline = time.monotonic() + RUN_TIMEOUT_S
    seen = 0
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        buf = b""
        while seen < lines:
            if time.monotonic() > deadline:
                proc.kill()
                pytest.fail("ingest produced no output within the time limit")
            if not sel.select(timeout=0.5):
                continue
            chunk = os.read(proc.stdout.fileno(), 65536)
            if not chunk:
                break  # finished
            buf += chunk
            seen = sum(1 for line in buf.split(b"\n")[:-1] if b"unchanged" not in line)
    if proc.poll() is None:
        time.sleep(delay_s)
    if proc.poll() is not None:
        proc.wait(RUN_TIMEOUT_S)
        return False
    proc.send_signal(signal.SIGKILL)
    proc.wait(RUN_TIMEOUT_S)
    return proc.returncode == -signal.SIGKILL


def check_index(mem: Path, env: str) -> str:
    """On a copy of the memory: the index holds exactly what SQLite records it holds (one vector per track with
    an appearance; the store's mirror of the indexed vectors), or it lags and is repaired; returns which."""
    if not mem.exists():
        return "empty"
    probe = mem.parent / "probe"
    shutil.rmtree(probe, ignore_errors=True)
    shutil.copytree(mem, probe)
    clear_chroma_cache()
    try:
        with SqliteStore(probe) as store:
            if env not in store.environments():
                return "empty"
            last, indexed = store.index_status(env)
            index = ChromaIndex(probe)
            state = "agrees"
            if indexed != last:
                Ingestor(store, index=index).ensure_index(env)
                state = "repaired"
            assert store.index_status(env) == (last, last)
            tracks = {tid for tid, _, _ in store.appearances(env)}
            mirror = store.indexed_vectors(env)
            got = index._collection(env).get(include=["embeddings"])
            vectors = dict(zip(got["ids"], got["embeddings"], strict=True))
            assert set(vectors) == tracks == set(mirror), f"index ids differ from SQLite ({state})"
            for tid, vec in mirror.items():
                np.testing.assert_allclose(np.asarray(vectors[tid]), vec, rtol=1e-5, atol=1e-6)
            return state
    finally:
        clear_chroma_cache()
        shutil.rmtree(probe, ignore_errors=True)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_sigkilled_ingest_leaves_whole_sessions_and_resumes_to_the_uninterrupted_export(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], request: pytest.FixtureRequest, backend: str
) -> None:
    server: PostgresServer | None = request.getfixturevalue("postgres_server") if backend == "postgresql" else None
    result = simulate(SEED, sessions=SESSIONS)
    write_simulation(result, tmp_path / "scene")
    files = sorted((tmp_path / "scene" / "sessions").glob("*.json"))
    env = result.scene.environment
    assert len(files) == SESSIONS
    reference = reference_exports(files, tmp_path / "reference")
    clear_chroma_cache()

    rng = random.Random(SEED)
    kills = episodes = 0
    held_at: list[int] = []
    index_states: dict[str, int] = {}
    while kills < MIN_KILLS[backend]:
        episodes += 1
        (tmp_path / f"episode{episodes}").mkdir()
        mem: Path | str = tmp_path / f"episode{episodes}" / "mem" if server is None else server.new_database()
        shown = tmp_path / f"episode{episodes}"  # where exports are written
        for _attempt in range(4 * SESSIONS):
            # mostly: after 1-2 newly ingested sessions, within the next ones' work and commits; sometimes
            # at any time from the start (start-up, opening and migrating the store, repairing the index)
            if rng.random() < 0.75:
                lines, delay = rng.choice([1, 1, 2]), rng.uniform(0.0, 0.05)
            else:
                lines, delay = 0, rng.uniform(0.0, 1.5)
            proc = start_ingest(mem, files)
            if not run_until_killed(proc, lines, delay):
                assert proc.returncode == 0, proc.stderr.read().decode() if proc.stderr else ""
                break
            kills += 1
            k = check_consistent(mem)
            held_at.append(k)
            if k:
                assert main(["export", "--memory", str(mem), "--out", str(shown / "export.json")]) == 0
                exported = (shown / "export.json").read_text(encoding="utf-8").rstrip("\n")
                assert exported == reference[k], f"after kill {kills} the memory is not the first {k} sessions"
            state = check_index(mem, env) if isinstance(mem, Path) else "none (exact search)"
            index_states[state] = index_states.get(state, 0) + 1
        else:
            pytest.fail("ingest never finished")
        if kills >= MIN_KILLS[backend]:  # the last episode's export through a real `ltmem export` process
            final = subprocess.run(
                [PYTHON, "-m", "ltmem", "export", "--memory", str(mem)],
                capture_output=True,
                env=child_env(),
                timeout=RUN_TIMEOUT_S,
                check=True,
            )
            text = final.stdout.decode()
        else:
            assert main(["export", "--memory", str(mem), "--out", str(shown / "export.json")]) == 0
            text = (shown / "export.json").read_text(encoding="utf-8")
        assert text.rstrip("\n") == reference[-1], f"episode {episodes} ended elsewhere"
    replace_kills, replace_seen = replace_phase(tmp_path, mem, env, files, reference[-1], rng)
    with capsys.disabled():
        print(
            f"\ncrash safety ({backend}): {kills} SIGKILLs over {episodes} resumed ingests of {SESSIONS} sessions;"
            f" sessions held at kill: {sorted(held_at)}; index after kill: {index_states};"
            f" {replace_kills} SIGKILLs of `ingest --replace` (memory after each: {replace_seen})"
        )


def write_locked(mem: Path | str, env: str) -> bool:
    """Does a writer hold the memory's write lock: SQLite's (probed with BEGIN IMMEDIATE, no wait) or the
    environment's advisory lock on PostgreSQL (probed with pg_try_advisory_lock)?"""
    if isinstance(mem, str):
        import psycopg

        from ltmem.store.postgres import environment_lock_key

        with psycopg.connect(mem, autocommit=True) as probe:
            free = probe.execute("SELECT pg_try_advisory_lock(%s)", (environment_lock_key(env),)).fetchone()[0]
            return not free  # the session ends with the connection, and the probe's lock with it
    probe = sqlite3.connect(mem / DB_NAME, timeout=0, isolation_level=None)
    try:
        probe.execute("BEGIN IMMEDIATE")
        probe.execute("ROLLBACK")
        return False
    except sqlite3.OperationalError:  # locked: the re-derivation's transaction is running
        return True
    finally:
        probe.close()


def kill_inside_write(proc: subprocess.Popen[bytes], mem: Path | str, env: str, delay_s: float) -> bool:
    """SIGKILL `proc` `delay_s` after it holds the write lock; False if it finished first."""
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while proc.poll() is None and time.monotonic() < deadline:
        if write_locked(mem, env):
            time.sleep(delay_s)
            break
        time.sleep(0.005)
    if proc.poll() is not None:
        proc.wait(RUN_TIMEOUT_S)
        return False
    proc.send_signal(signal.SIGKILL)
    proc.wait(RUN_TIMEOUT_S)
    return True


def replace_phase(
    tmp_path: Path, mem: Path | str, env: str, files: list[Path], before: str, rng: random.Random
) -> tuple[int, list[str]]:
    """`ingest --replace` re-derives every session in one transaction: killed, the memory is all old or all new.

    Session 3 is replaced back and forth between the original file and a changed one, so that every run has
    something to re-derive."""
    doc = json.loads(files[2].read_text(encoding="utf-8"))
    doc["observations"][0]["centroid"][0] += 1.5
    doc["session"]["id"] = "S3-replaced"
    changed = tmp_path / "replace" / files[2].name
    changed.parent.mkdir()
    changed.write_text(json.dumps(doc), encoding="utf-8")
    variants = [(files[2], before), (changed, reference_exports([*files[:2], changed, *files[3:]], tmp_path / "r")[-1])]
    clear_chroma_cache()
    assert variants[0][1] != variants[1][1]
    current, kills, seen = 0, 0, []
    out = tmp_path / "replaced.json"
    for _attempt in range(4 * REPLACE_KILLS):
        target = 1 - current
        proc = subprocess.Popen(
            [PYTHON, "-m", "ltmem", "ingest", "-q", "--replace", "--memory", str(mem), str(variants[target][0])],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            env=child_env(),
        )
        killed = kill_inside_write(proc, mem, env, rng.uniform(0.0, 0.06))
        assert killed or proc.returncode == 0
        assert check_consistent(mem) == SESSIONS
        assert main(["export", "--memory", str(mem), "--out", str(out)]) == 0
        text = out.read_text(encoding="utf-8").rstrip("\n")
        if killed:
            kills += 1
            assert text in (variants[current][1], variants[target][1]), "a killed --replace left old and new mixed"
            seen.append("new" if text == variants[target][1] else "old")
        else:
            assert text == variants[target][1]
        if text == variants[target][1]:
            current = target
        if kills >= REPLACE_KILLS:
            return kills, seen
    pytest.fail("could not kill ingest --replace often enough")
