"""`ltmem demo`: the main job on an embedded default, offline, in a couple of minutes on 2 cores.

simulate a 10-session lab -> render it as RGB-D recordings -> perceive (lift, align) -> ingest ->
summarise the memory and score it against the simulator's truth -> answer one question of each query
type -> plots. `--no-render` skips rendering and perception and ingests the simulator's observations.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

from ._outputs import add_force, claim_folder

HELP = "run the main job: simulate and render a scene, perceive, ingest, answer questions, write plots"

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


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("demo-out"),
        metavar="DIR",
        help="working folder: scene, recordings, session files, memory, plots (default demo-out);"
        " new, empty, or an earlier demo's folder with --force",
    )
    add_force(parser, "the working folder")
    parser.add_argument("--seed", type=int, default=1, help="simulator seed (default 1)")
    parser.add_argument(
        "--no-render",
        action="store_true",
        help="skip rendering and perception: ingest the simulator's observations directly",
    )
    parser.add_argument("--frames", type=int, default=24, metavar="N", help="keyframes rendered per session (24)")


def _fmt(p: Any) -> str:
    return "-" if p is None else "(" + ", ".join(f"{v:.2f}" for v in p) + ")"


def run(args: argparse.Namespace) -> int:
    out: Path = args.out
    claim_folder(out, command="demo", option="--out", force=args.force)  # a failed run's output is kept to look at
    return _run(args, out)


def _run(args: argparse.Namespace, out: Path) -> int:
    from ..evals.harness import load_scenario
    from ..evals.simulate import simulate, write_simulation
    from ..ingestion.ingestor import load_all
    from ..store.sqlite import SqliteStore
    from ..store.vectors import ChromaIndex
    from .shipped import Ingestor

    steps = 4 if args.no_render else 6
    step = 0

    def say(text: str) -> None:
        nonlocal step
        step += 1
        print(f"[{step}/{steps}] {text}", flush=True)

    say(f"simulating a 10-session lab (seed {args.seed}) into {out}/scene")
    result = simulate(args.seed)
    write_simulation(result, out / "scene")
    scenario_dir = out / "scene"
    if not args.no_render:
        scenario_dir = _render_and_perceive(result, out, args.seed, args.frames, say)
    scenario = load_scenario(scenario_dir)
    paths = sorted((scenario_dir / "sessions").glob("*.json"))

    memory = out / "memory"
    say(f"ingesting {len(paths)} sessions into {memory}")
    with SqliteStore(memory) as store:
        for s in Ingestor(store, index=ChromaIndex(memory)).ingest(load_all(paths)):
            print("  " + s.line())
    _summary(memory, scenario)
    _questions(memory, result.ground_truth)
    _plots(memory, scenario, out / "plots")
    print(f'\nNext: .venv/bin/ltmem ask --memory {memory} "Which object moved most frequently?"')
    print(f"      .venv/bin/ltmem serve --memory {memory}    (MCP over stdio; see README)")
    sys.stdout.flush()
    return 0


def _render_and_perceive(result: Any, out: Path, seed: int, frames: int, say: Any) -> Path:
    """Render the scene, perceive the recordings, and make a scenario of the perceived sessions whose
    ground truth maps each perceived observation to the object that produced it."""
    from ..evals.bench_perception import map_observations
    from ..evals.render import render_scene
    from ..perception.pipeline import perceive

    say(f"rendering RGB-D recordings (10 sessions x {frames} keyframes, 640x480) into {out}/recordings")
    recordings = render_scene(result.scene, out / "recordings", seed=seed, frames_per_session=frames)
    say("perceiving: lifting masks to 3-D, merging fragments, aligning the sessions in Sim(3)")
    perceived = perceive(recordings, out / "perceived", progress=sys.stderr.isatty())
    for env, res in perceived.alignments.items():
        for k, s in sorted(res.sessions.items()):
            flag = "  FLAGGED" if s.flagged else ""
            print(f"  {env} session {k}: {s.status}{flag}")
    anchors = json.loads((out / "recordings" / "anchors.json").read_text(encoding="utf-8"))
    truth = dict(result.ground_truth)
    truth["observations"] = map_observations(perceived.documents, anchors)
    # The renderer turns the scripted misalignment into that session's own local frame, which alignment
    # recovers: the perceived sessions reach the reasoning layer aligned.
    truth["misaligned_sessions"] = []
    scenario = out / "scenario"
    (scenario / "sessions").mkdir(parents=True)
    for f in perceived.files:
        shutil.copy(f, scenario / "sessions" / f.name)
    (scenario / "ground_truth.json").write_text(json.dumps(truth), encoding="utf-8")
    return scenario


def _summary(memory: Path, scenario: Any) -> None:
    from ..evals.metrics import event_score, identity_scores
    from ..store.sqlite import SqliteStore

    with SqliteStore(memory, read_only=True) as store:
        export = store.export().model_dump(mode="json")
        vol = store.volatility_history(store.resolve_environment(None))
    truth = scenario.ground_truth
    print("  what the memory holds:")
    print(f"  {'track':6} {'label':18} {'status':10} {'position (m)':24} {'V':>5} {'moves':>5}  V per session")
    for t in export["tracks"]:
        st = t["state"]
        spark = " ".join(f"{v:.2f}" for _, v in vol.get(t["track_id"], []))
        print(
            f"  {t['track_id']:6} {t['label'][:18]:18} {st['status']:10} {_fmt(st['position']):24} "
            f"{t['volatility']:5.2f} {t['move_count']:5d}  {spark}"
        )
    held = [s["index"] for s in export["sessions"] if s["held"]]
    score = event_score(export, truth)
    ident = identity_scores(export, truth)
    print(f"  sessions held by the integrity check: {held or 'none'}")
    print(
        f"  against the simulator's truth: event F1 {score.f1:.3f} (precision {score.precision:.3f}, "
        f"recall {score.recall:.3f}), identity purity {ident['purity']:.3f}, "
        f"{ident['fragmentation']:.2f} tracks per object"
    )


def _questions(memory: Path, truth: dict[str, Any]) -> None:
    """Ask one simulator question of each type through `ltmem ask` and compare with the truth."""
    from ..evals.metrics import answer_correct
    from ..store.sqlite import SqliteStore
    from ..tools.ask import ask
    from ..tools.memory import Memory

    picked: dict[str, dict[str, Any]] = {}
    for item in truth["qa"]:
        picked.setdefault(item["type"], item)
    print("  questions, answered deterministically from memory (tool calls in brackets):")
    right = asked = 0
    with SqliteStore(memory, read_only=True) as store:
        mem = Memory(store)
        for qtype in DEMO_TYPES:
            item = picked.get(qtype)
            if item is None:
                continue
            res = ask(mem, item["question"])
            ok = answer_correct(res.answer, item)
            right, asked = right + ok, asked + 1
            calls = ", ".join(c.name for c in res.tool_calls)
            print(f"  Q: {item['question']}")
            verdict = "matches the truth" if ok else "truth: " + json.dumps(item["answer"])
            print(f"  A: {res.text}  [{calls}]  {verdict}")
    print(f"  {right} of {asked} answers match the simulator's truth")


def _plots(memory: Path, scenario: Any, out_dir: Path) -> None:
    from ..evals.harness import MethodRun
    from ..evals.metrics import event_score, identity_scores
    from ..evals.plots import plot_timeline, plot_volatility
    from ..store.sqlite import SqliteStore

    with SqliteStore(memory, read_only=True) as store:
        env = store.resolve_environment(None)
        export = store.export().model_dump(mode="json")
        run = MethodRun(
            scenario=scenario.name,
            method="full",
            events=event_score(export, scenario.ground_truth),
            identity=identity_scores(export, scenario.ground_truth),
            qa=None,
            tokens=0,
            seconds=0.0,
            export=export,
            volatility=store.volatility_history(env),
            label_counts=store.label_counts(env),
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [
        plot_volatility(run, scenario, out_dir / "volatility.png"),
        plot_timeline(run, scenario, out_dir / "timeline.png"),
    ]
    print(f"  plots: {', '.join(str(p) for p in written)}")
