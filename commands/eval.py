"""`ltmem eval DIR...`: score methods side by side on scenario folders; `--ltmem-demo` replays the authors' data."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ._outputs import add_force, claim_folder

HELP = "evaluate methods (full, baselines, ablations) on scenario folders, or replay the authors' demo data"


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            lo, hi = part.split("-", 1)
            out += list(range(int(lo), int(hi) + 1))
        elif part:
            out.append(int(part))
    if not out:
        raise argparse.ArgumentTypeError("no seeds given")
    return out


def _stress_seeds(text: str) -> list[int]:
    """`--stress --seeds`: a count N (seeds 1..N) or a list of seeds as `--simulate` takes them."""
    try:
        return list(range(1, int(text) + 1)) if text.strip().isdigit() else _seeds(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"not a seed count or list: {text!r}") from e


def configure(parser: argparse.ArgumentParser) -> None:
    from ..evals.harness import METHODS

    parser.add_argument(
        "dirs", nargs="*", type=Path, metavar="DIR", help="scenario folders (sessions/*.json + ground_truth.json)"
    )
    parser.add_argument(
        "--method",
        action="append",
        choices=METHODS,
        metavar="M",
        help=f"method to run (repeatable; default all): {', '.join(METHODS)}",
    )
    parser.add_argument(
        "--simulate",
        type=_seeds,
        metavar="SEEDS",
        help="also generate lab scenarios at the simulator's default difficulty for these seeds (e.g. 1-10)",
    )
    parser.add_argument(
        "--stress",
        action="store_true",
        help="run the robustness suite instead: simulator stress families x full / no-appearance / naive",
    )
    parser.add_argument(
        "--seeds",
        type=_stress_seeds,
        default=None,
        metavar="N|LIST",
        help="--stress: seeds 1..N per level (default 5), or a list of seeds (e.g. 6-25: scenes the suite's "
        "figures were not made on)",
    )
    parser.add_argument("--quick", action="store_true", help="--stress: one seed and one level per family")
    parser.add_argument(
        "--family",
        action="append",
        metavar="F",
        help="--stress: run only this family (repeatable; families: docs/evaluation.md, Robustness suite)",
    )
    parser.add_argument(
        "--no-tune",
        action="store_true",
        help="run geometric and no-volatility at their default 0.5 m instead of the best of a threshold sweep on"
        " tuning scenes (seeds 901-903, never the reported ones)",
    )
    parser.add_argument("--json", type=Path, metavar="OUT", help="write the summary JSON here")
    parser.add_argument("--plots", type=Path, metavar="DIR", help="write PNG plots into this folder")
    parser.add_argument(
        "--ltmem-demo",
        type=Path,
        metavar="PATH",
        help="replay the authors' Lab-S / Lab-L memories in this folder and report agreement with their output",
    )
    parser.add_argument(
        "--look-alikes",
        action="store_true",
        help="--ltmem-demo: also replay each lab once per pair of its objects observed under one label, with "
        "images and without (180 replays, about 2 minutes)",
    )
    parser.add_argument(
        "--workdir",
        type=Path,
        metavar="DIR",
        help="keep the memories built here, in a new or empty folder (default: temporary)",
    )
    add_force(parser, "--workdir and --plots")
    parser.add_argument(
        "--llm-base-url",
        metavar="URL",
        help="OpenAI-compatible endpoint for full+llm (default: a scripted endpoint started on 127.0.0.1)",
    )


def _claim_outputs(args: argparse.Namespace) -> None:
    """Refuse (or, with --force, replace) output folders before any work: a user's folder is never written."""
    for option, folder in (("--workdir", args.workdir), ("--plots", args.plots)):
        if folder is not None:
            claim_folder(folder, command="eval", option=option, force=args.force)


def run(args: argparse.Namespace) -> int:
    _claim_outputs(args)
    import tempfile

    from tqdm import tqdm

    from ..errors import InputError
    from ..evals import harness
    from ..evals.report import format_tables

    dirs: list[Path] = list(args.dirs)
    if args.stress:
        if dirs or args.simulate or args.ltmem_demo:
            raise InputError("--stress simulates its own scenes: give no folders, --simulate or --ltmem-demo")
        return _stress(args)
    if args.seeds is not None or args.quick or args.family:
        raise InputError("--seeds, --quick and --family go with --stress")
    if not dirs and not args.simulate and not args.ltmem_demo:
        raise InputError("give scenario folders, --simulate SEEDS, --ltmem-demo PATH or --stress")
    if args.look_alikes and not args.ltmem_demo:
        raise InputError("--look-alikes goes with --ltmem-demo PATH", field="--look-alikes")
    out_doc: dict[str, object] = {}
    with tempfile.TemporaryDirectory(prefix="ltmem-eval-scenarios-") as tmp:
        if args.simulate:
            from ..evals.simulate import simulate, write_simulation

            for seed in tqdm(args.simulate, desc="simulate", unit="scene", file=sys.stderr, leave=False):
                path = Path(tmp) / f"lab-seed{seed:03d}"
                write_simulation(simulate(seed), path)
                dirs.append(path)
        if dirs:
            methods = args.method or list(harness.METHODS)

            def progress(jobs: list[tuple[harness.Scenario, str]]) -> object:
                bar = tqdm(jobs, desc="eval", unit="run", file=sys.stderr)
                for job in bar:
                    bar.set_postfix_str(f"{job[0].name} {job[1]}")
                    yield job

            from ..evals.sweep import TUNING_SEEDS

            taken = set(args.simulate or ())
            tuning = [s for s in range(TUNING_SEEDS[0], TUNING_SEEDS[0] + 100) if s not in taken][: len(TUNING_SEEDS)]
            evaluation = harness.evaluate(
                dirs,
                methods,
                args.workdir,
                progress=progress,  # type: ignore[arg-type]
                llm_base_url=args.llm_base_url,
                tune=not args.no_tune,
                tuning_seeds=tuning,
            )
            print(format_tables(evaluation))
            out_doc.update(evaluation.to_json())
            if args.plots:
                from ..evals.plots import write_plots

                written = write_plots(evaluation, args.plots)
                print(f"\nplots: {', '.join(str(p) for p in written)}")
        if args.ltmem_demo:
            from ..evals import replay

            report = replay.replay_demo(args.ltmem_demo, progress=lambda xs: tqdm(xs, desc="replay", file=sys.stderr))
            if dirs:
                print()
            print(replay.format_report(report))
            out_doc["ltmem_demo"] = report
            if args.look_alikes:
                from ..evals import lookalikes

                alike = lookalikes.replay_look_alikes(
                    args.ltmem_demo, progress=lambda xs: tqdm(list(xs), desc="look-alikes", file=sys.stderr)
                )
                print()
                print(lookalikes.format_look_alikes(alike))
                report["look_alikes"] = alike
            if args.plots:
                from ..evals.plots import plot_look_alikes, write_replay_plots

                written = write_replay_plots(report, args.plots)
                if args.look_alikes:
                    written.append(plot_look_alikes(report["look_alikes"], args.plots / "replay-look-alikes.png"))
                print(f"\nplots: {', '.join(str(p) for p in written)}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out_doc, indent=1) + "\n", encoding="utf-8")
    return 0


def _stress(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..errors import InputError
    from ..evals import stress

    seeds = list(range(1, stress.DEFAULT_SEEDS + 1)) if args.seeds is None else args.seeds
    if not seeds or min(seeds) < 0:
        raise InputError("--seeds needs at least one seed, none negative", field="--seeds")

    def progress(jobs: list[tuple[stress.Family, stress.Level, int]]) -> object:
        bar = tqdm(jobs, desc="stress", unit="scene", file=sys.stderr)
        for job in bar:
            bar.set_postfix_str(f"{job[0].name} {job[1].name} seed {job[2]}")
            yield job

    report = stress.run_stress(
        seeds,
        quick=args.quick,
        families=args.family,
        workdir=args.workdir,
        progress=progress,  # type: ignore[arg-type]
    )
    print(stress.format_table(report))
    if args.plots:
        from ..evals.plots import plot_stress

        print(f"\nplots: {plot_stress(report, args.plots / 'stress.png')}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report.to_json(), indent=1) + "\n", encoding="utf-8")
    return 0
