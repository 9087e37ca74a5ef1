"""PostgreSQL with several writers at once: four `ltmem ingest` processes on four environments and a second one on
the first environment, while readers read (a held read-only store exporting in one snapshot, and `ltmem export`
processes). No writer or reader sees an error, every read holds whole sessions only (each environment's part of it
is exactly the serial ingest of as many sessions), and the result equals the environments ingested one by one."""

from __future__ import annotations

import json
import subprocess
import threading
from collections import Counter
from pathlib import Path

import pytest
from reliability._helpers import PYTHON, child_env, clear_chroma_cache, reference_exports

from ltmem.evals.simulate import simulate
from ltmem.models import Export
from ltmem.store.opening import open_store

SEED = 515
ENVIRONMENTS = 4
SESSIONS = 4
TIMEOUT_S = 240.0


def per_environment(text: str) -> dict[str, str]:
    """An export split into one export per environment (as `ltmem export --environment E` would print it)."""
    doc = Export.model_validate_json(text)
    envs = sorted({s.environment for s in doc.sessions})
    return {
        env: Export(
            sessions=[s for s in doc.sessions if s.environment == env],
            tracks=[t for t in doc.tracks if t.environment == env],
            events=[e for e in doc.events if e.environment == env],
            calibration=[c for c in doc.calibration if c["environment"] == env],
            configs=[c for c in doc.configs if c["environment"] == env],
        ).model_dump_json(by_alias=True, indent=1)
        for env in envs
    }


class Reads:
    def __init__(self, reference: dict[str, list[str]]) -> None:
        self.reference = reference
        self.lock = threading.Lock()
        self.count: Counter[str] = Counter()
        self.problems: list[str] = []
        self.seen: set[tuple[str, int]] = set()

    def check(self, who: str, text: str) -> None:
        with self.lock:
            self.count[who] += 1
            for env, part in per_environment(text).items():
                k = len(json.loads(part)["sessions"])
                self.seen.add((env, k))
                if part != self.reference[env][k]:
                    self.problems.append(f"{who}: {env} with {k} sessions differs from its serial ingest")

    def problem(self, who: str, detail: str) -> None:
        with self.lock:
            self.problems.append(f"{who}: {detail[:300]}")


def held_reader(url: str, reads: Reads, stop: threading.Event) -> None:
    with open_store(url, read_only=True) as store:
        while not stop.is_set():
            try:
                reads.check("held store", store.export().model_dump_json(by_alias=True, indent=1))
            except Exception as exc:  # every failure is reported
                reads.problem("held store", f"{type(exc).__name__}: {exc}")
            stop.wait(0.1)  # the writers have five processes on the test machine's two cores


def export_loop(url: str, reads: Reads, stop: threading.Event) -> None:
    while not stop.is_set():
        proc = subprocess.run(
            [PYTHON, "-m", "ltmem", "export", "--memory", url], capture_output=True, env=child_env(), timeout=TIMEOUT_S
        )
        if proc.returncode != 0 or proc.stderr.strip():
            reads.problem("ltmem export", proc.stderr.decode(errors="replace"))
        else:
            reads.check("ltmem export", proc.stdout.decode())
        stop.wait(0.2)


def scene_files(root: Path, i: int) -> list[Path]:
    """A simulated scene as the environment `room-<i>`."""
    result = simulate(SEED + i, sessions=SESSIONS)
    folder = root / f"room-{i}"
    folder.mkdir(parents=True)
    paths = []
    for doc in result.sessions:
        doc["environment"] = f"room-{i}"
        path = folder / f"s{doc['session']['index']:02d}.json"
        path.write_text(json.dumps(doc), encoding="utf-8")
        paths.append(path)
    return paths


@pytest.mark.slow
def test_parallel_writers_on_four_environments_and_two_on_one_equal_serial_ingests_with_readers(
    tmp_path: Path, pg_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    files = {f"room-{i}": scene_files(tmp_path / "scenes", i) for i in range(ENVIRONMENTS)}
    reference = {env: reference_exports(paths, tmp_path / f"ref-{env}") for env, paths in files.items()}
    clear_chroma_cache()
    # the readers need the tables: the first session of the first environment goes in before they start
    first = subprocess.run(
        [PYTHON, "-m", "ltmem", "ingest", "-q", "--memory", pg_url, str(files["room-0"][0])],
        capture_output=True,
        env=child_env(),
        timeout=TIMEOUT_S,
    )
    assert first.returncode == 0, first.stderr.decode()
    reads, stop = Reads(reference), threading.Event()
    readers = [
        threading.Thread(target=held_reader, args=(pg_url, reads, stop)),
        threading.Thread(target=export_loop, args=(pg_url, reads, stop)),
    ]
    for r in readers:
        r.start()
    jobs = [*files.values(), files["room-0"]]  # two writers on room-0, with the same files
    try:
        writers = [
            subprocess.Popen(
                [PYTHON, "-m", "ltmem", "ingest", "--memory", pg_url, *map(str, paths)],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                env=child_env(),
            )
            for paths in jobs
        ]
        outcomes: list[tuple[int, str, str]] = []
        for w in writers:
            out, err = w.communicate(timeout=TIMEOUT_S)
            outcomes.append((w.returncode, out.decode(), err.decode()))
    finally:
        stop.set()
        for r in readers:
            r.join(TIMEOUT_S)
    for code, _out, err in outcomes:
        assert code == 0 and "error" not in err, err
    statuses = Counter(line.rsplit(": ", 1)[-1].split(",")[0] for _, out, _ in outcomes for line in out.splitlines())
    # room-0's sessions after the first were ingested by one of its writers and found in memory by the other
    assert statuses["already in memory"] == 2 + (SESSIONS - 1), statuses
    assert not reads.problems, reads.problems
    with open_store(pg_url, read_only=True) as store:
        final = per_environment(store.export().model_dump_json(by_alias=True, indent=1))
    assert final == {env: ref[-1] for env, ref in reference.items()}
    overlapped = {k for _, k in reads.seen if 0 < k < SESSIONS}
    assert overlapped, f"the readers never read during the writes: {sorted(reads.seen)}"
    with capsys.disabled():
        print(
            f"\npostgresql concurrency: {len(jobs)} writers on {ENVIRONMENTS} environments, {dict(reads.count)} reads"
            f" during the writes, {len(reads.seen)} distinct (environment, sessions) states seen; 0 errors"
        )
