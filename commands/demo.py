"""`ltmem demo`: the main job on an embedded default, offline, in a minute or two.

Simulates a 10-session lab scene with known ground truth, ingests it into a fresh memory, and prints
what the memory holds and how it scores against the truth.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path
from typing import Any

HELP = "run the main job: simulate a 10-session scene, ingest it into a memory and summarise it"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("demo-out"),
        metavar="DIR",
        help="working folder for the scene and the memory (default demo-out; replaced)",
    )
    parser.add_argument("--seed", type=int, default=1, help="simulator seed (default 1)")


def _fmt(p: Any) -> str:
    return "-" if p is None else "(" + ", ".join(f"{v:.2f}" for v in p) + ")"


def run(args: argparse.Namespace) -> int:
    from ltmem.evals.metrics import event_score, identity_scores
    from ltmem.evals.simulate import simulate, write_simulation
    from ltmem.ingest import Ingestor, load_all
    from ltmem.store.sqlite import SqliteStore
    from ltmem.store.vectors import ChromaIndex

    out: Path = args.out
    if out.exists():
        shutil.rmtree(out)
    print(f"[1/4] simulating a 10-session scene (seed {args.seed}) into {out}/scene")
    result = simulate(args.seed)
    paths = [p for p in write_simulation(result, out / "scene") if p.parent.name == "sessions"]
    memory = out / "memory"
    print(f"[2/4] ingesting {len(paths)} sessions into {memory}")
    with SqliteStore(memory) as store:
        summaries = Ingestor(store, index=ChromaIndex(memory)).ingest(load_all(paths))
        for s in summaries:
            print("  " + s.line())
        export = store.export().model_dump(mode="json")
        env = store.resolve_environment(None)
        vol = store.volatility_history(env)

    print("[3/4] what the memory holds")
    print(f"  {'track':6} {'label':18} {'status':10} {'position (m)':24} {'V':>5} {'moves':>5}  volatility per session")
    for t in export["tracks"]:
        st = t["state"]
        spark = " ".join(f"{v:.2f}" for _, v in vol.get(t["track_id"], []))
        print(
            f"  {t['track_id']:6} {t['label'][:18]:18} {st['status']:10} {_fmt(st['position']):24} "
            f"{t['volatility']:5.2f} {t['move_count']:5d}  {spark}"
        )
    held = [s["index"] for s in export["sessions"] if s["held"]]
    score = event_score(export, result.ground_truth)
    ident = identity_scores(export, result.ground_truth)
    print(
        f"  sessions held by the integrity check: {held or 'none'}"
        f" (truth: {result.ground_truth['misaligned_sessions']})"
    )
    print(
        f"  against the simulator's truth: event F1 {score.f1:.3f} (precision {score.precision:.3f}, "
        f"recall {score.recall:.3f}), identity purity {ident['purity']:.3f}, "
        f"{ident['fragmentation']:.2f} tracks per object"
    )
    _questions(memory, result.ground_truth)
    print(f'\nNext: .venv/bin/ltmem ask --memory {memory} "Which object moved most frequently?"')
    print(f"      .venv/bin/ltmem export --memory {memory} | less")
    sys.stdout.flush()
    return 0


DEMO_TYPES = (
    "first_appearance",
    "event_at",
    "moved_at",
    "present_at",
    "trajectory",
    "move_count",
    "most_moved",
    "most_stable",
    "same_location",
    "current_location",
    "landmark",
    "last_move",
)


def _questions(memory: Path, truth: dict[str, Any]) -> None:
    """Ask one simulator question of each type through `ltmem ask` and compare with the truth."""
    from ltmem.evals.metrics import answer_correct
    from ltmem.store.sqlite import SqliteStore
    from ltmem.tools.ask import ask
    from ltmem.tools.memory import Memory

    picked: dict[str, dict[str, Any]] = {}
    for item in truth["qa"]:
        picked.setdefault(item["type"], item)
    print("[4/4] questions, answered deterministically from memory (tool calls in brackets)")
    with SqliteStore(memory, read_only=True) as store:
        mem = Memory(store)
        for qtype in DEMO_TYPES:
            item = picked.get(qtype)
            if item is None:
                continue
            res = ask(mem, item["question"])
            ok = answer_correct(res.answer, item)
            calls = ", ".join(c.name for c in res.tool_calls)
            print(f"  Q: {item['question']}")
            print(f"  A: {res.text}  [{calls}]  {'matches the truth' if ok else 'truth: ' + str(item['answer'])}")
