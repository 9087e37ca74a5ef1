"""Scaling benchmark of ingest (`ltmem bench`): prints figures, asserts nothing.

For each size N (observations per session) a synthetic environment of N objects is observed over 10
sessions (labels from 40 classes, 32-dimensional appearance, ~10% of objects moving per session, 2%
leaving, 2% arriving). Each configuration runs in a fresh subprocess into a fresh memory folder, so peak
memory (max RSS) is its own:
  - `top-k`: candidates from the Chroma index (top-k = 5), the default;
  - `exhaustive`: every track of the observation's label is a candidate (no retrieval).
A third figure checks that the LLM judge's prompt per session does not depend on how many frames the
perception saw: the same sessions with `frames` scaled by 10 give the same judge prompts.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import resource
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

LABELS = (
    "chair table mug laptop monitor keyboard printer sofa fridge microwave backpack bottle book lamp plant"
    " whiteboard cabinet shelf box phone clock umbrella suitcase bicycle helmet kettle toaster vase pillow"
    " blanket scissors stapler projector speaker guitar drone tripod fan heater bucket"
).split()
"""40 object classes, no two of them compatible under the shipped label model (names such as class-01 and
class-02 would read as variants of one label, and every track would be every observation's candidate)."""


def synthetic_sessions(n: int, sessions: int = 10, seed: int = 0, dim: int = 32) -> list[dict[str, Any]]:
    rng = np.random.default_rng(seed)
    side = max(10.0, float(np.sqrt(n)) * 2.0)  # ~4 m^2 per object
    labels = rng.integers(0, len(LABELS), size=n)
    looks = rng.normal(size=(n, dim))
    looks /= np.linalg.norm(looks, axis=1, keepdims=True)
    pos = np.column_stack([rng.uniform(0, side, n), rng.uniform(0, side, n), rng.uniform(0, 1.5, n)])
    present = rng.random(n) > 0.05
    docs = []
    for s in range(1, sessions + 1):
        if s > 1:
            moving = rng.random(n) < 0.10
            pos[moving, :2] += rng.normal(scale=3.0, size=(int(moving.sum()), 2))
            flip = rng.random(n) < 0.02
            present = np.where(flip, ~present, present)
        obs = []
        for i in np.flatnonzero(present):
            noisy = looks[i] + rng.normal(scale=0.04, size=dim)
            noisy /= np.linalg.norm(noisy)
            c = pos[i] + rng.normal(scale=0.03, size=3)
            obs.append(
                {
                    "id": f"S{s}/o{i}",
                    "label": LABELS[labels[i]],
                    "centroid": [round(float(v), 4) for v in c],
                    "embedding": [round(float(v), 4) for v in noisy],
                    "frames": int(rng.integers(3, 30)),
                }
            )
        docs.append(
            {"schema": "ltmem.session/v1", "environment": "bench", "session": {"index": s}, "observations": obs}
        )
    return docs


@dataclass
class RunResult:
    n: int
    mode: str
    session_seconds: list[float] = field(default_factory=list)
    peak_rss_mb: float = 0.0
    judge_calls: int = 0
    tracks: int = 0


def _run(n: int, mode: str, queue: Any) -> None:
    from ..commands.shipped import Ingestor
    from ..config import Config, ReidConfig
    from ..ingestion.session_files import session_from_document
    from ..store.sqlite import SqliteStore
    from ..store.vectors import ChromaIndex

    docs = synthetic_sessions(n)
    loaded = [session_from_document(d) for d in docs]
    config = Config(reid=ReidConfig(use_retrieval=mode == "top-k"))
    out = RunResult(n, mode)
    with tempfile.TemporaryDirectory() as tmp, SqliteStore(tmp) as store:
        ing = Ingestor(store, index=ChromaIndex(tmp), config=config)
        for ls in loaded:
            t0 = time.perf_counter()
            ing.ingest([ls])
            out.session_seconds.append(time.perf_counter() - t0)
        out.judge_calls = sum(s.judge_calls for s in store.sessions("bench"))
        out.tracks = len(store.tracks("bench"))
    out.peak_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    queue.put(asdict(out))


def run_isolated(n: int, mode: str) -> RunResult:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_run, args=(n, mode, queue))
    proc.start()
    result = queue.get(timeout=3600)
    proc.join(timeout=60)
    return RunResult(**result)


def judge_prompt_sizes(n: int = 300, frame_factor: int = 10) -> tuple[list[int], list[int]]:
    """Judge prompt characters per session, for the sessions as generated and with frames x factor."""
    from ..ingestion.session_files import session_from_document
    from ..llm.judge import case_document
    from ..memory.engine import process_session
    from ..memory.judge import DeterministicJudge, JudgeCase, JudgeVerdict
    from ..memory.state import EnvironmentState

    class Recording(DeterministicJudge):
        def __init__(self) -> None:
            super().__init__()
            self.chars = 0

        def decide(self, case: JudgeCase) -> JudgeVerdict:
            self.chars += len(case_document(case))
            return super().decide(case)

    def sizes(docs: list[dict[str, Any]]) -> list[int]:
        state, out = EnvironmentState("bench"), []
        for d in docs:
            judge = Recording()
            state = process_session(state, session_from_document(d).session, judge=judge).state
            out.append(judge.chars)
        return out

    docs = synthetic_sessions(n, seed=3)
    scaled = json.loads(json.dumps(docs))
    for d in scaled:
        for o in d["observations"]:
            o["frames"] *= frame_factor
    return sizes(docs), sizes(scaled)


def main(sizes: list[int], out_json: Path | None = None) -> dict[str, Any]:
    rows = []
    for n in sizes:
        for mode in ("top-k", "exhaustive"):
            print(f"running N={n} {mode} ...", file=sys.stderr, flush=True)
            rows.append(run_isolated(n, mode))
    print(
        f"\n{'N obs/session':>13} {'mode':>10} {'median s/session':>17} {'max s/session':>14} "
        f"{'peak RSS MB':>12} {'tracks':>7} {'judge calls':>11}"
    )
    for r in rows:
        print(
            f"{r.n:>13} {r.mode:>10} {float(np.median(r.session_seconds)):>17.3f} {max(r.session_seconds):>14.3f} "
            f"{r.peak_rss_mb:>12.0f} {r.tracks:>7} {r.judge_calls:>11}"
        )
    by = {(r.n, r.mode): r for r in rows}
    print("\nexhaustive / top-k time per session (same run):")
    for n in sizes:
        a, b = by[(n, "top-k")], by[(n, "exhaustive")]
        ratio = float(np.median(b.session_seconds)) / float(np.median(a.session_seconds))
        print(f"  N={n}: {ratio:.1f}x")
    if 1000 in sizes and 10000 in sizes:
        g = float(np.median(by[(10000, "top-k")].session_seconds)) / float(
            np.median(by[(1000, "top-k")].session_seconds)
        )
        print(f"growth of top-k time per session from 1,000 to 10,000 observations: {g:.1f}x (goal <= 15x)")
    plain, scaled = judge_prompt_sizes()
    print(f"judge prompt characters per session, frames as seen: {plain}")
    print(f"judge prompt characters per session, frames x10:     {scaled}  (identical: {plain == scaled})")
    report = {"runs": [asdict(r) for r in rows], "judge_prompt_chars": {"frames": plain, "frames_x10": scaled}}
    if out_json:
        out_json.write_text(json.dumps(report, indent=1))
    return report
