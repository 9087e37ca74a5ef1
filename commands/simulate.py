"""`ltmem simulate`: generate a multi-session scene with known ground truth (see ltmem.evals.simulate)."""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from ._outputs import add_force, claim_folder

HELP = "generate a simulated multi-session scene: sessions/*.json plus ground_truth.json"

EPILOG = """\
Writes DIR/sessions/<environment>-sNN.json (ltmem.session/v1) and DIR/ground_truth.json
(ltmem.groundtruth/v1: objects, observation -> object map, every state-change event, misaligned
sessions, QA pairs with exact answers). The same seed and options give byte-identical files.

examples:
  ltmem simulate --seed 1 --out runs/lab1
  ltmem simulate --seed 7 --out runs/hard --noise 1.5 --occlusion 2 --misaligned 2 --twins 2
  ltmem simulate --seed 3 --out runs/parking --scene parking
  ltmem simulate --seed 1 --out runs/stress --embedder clip-like --label-variants 0.1 --misalign-yaw 6
"""


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _unit_interval(text: str) -> float:
    value = _non_negative_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1, got {text}")
    return value


EMBEDDERS = ("default", "clip-like")
UP_AXES = ("x", "y", "z")
"""ltmem.evals.variations.EMBEDDERS and UP_AXES, spelled out here so that `ltmem --help` need not import numpy."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EPILOG
    parser.add_argument("--seed", type=int, required=True, help="random seed; everything follows from it")
    parser.add_argument(
        "--out", type=Path, required=True, metavar="DIR", help="output folder (created if missing; new or empty)"
    )
    add_force(parser, "--out")
    parser.add_argument(
        "--scene",
        choices=("lab", "parking"),
        default="lab",
        help="lab: an 8 x 6 m room, objects from static to volatile (environment lab-sim); "
        "parking: a lot of similar cars for occupancy statistics (environment parking). Default: lab",
    )
    parser.add_argument(
        "--objects",
        type=_non_negative_int,
        default=None,
        metavar="N",
        help="objects in the lab, twins included (default 12), or bays in the parking lot (default 36)",
    )
    parser.add_argument("--sessions", type=_non_negative_int, default=10, metavar="T", help="sessions (default 10)")
    parser.add_argument(
        "--noise",
        type=_non_negative_float,
        default=1.0,
        metavar="X",
        help="scales position, size and appearance noise (0 = exact observations; default 1)",
    )
    parser.add_argument(
        "--occlusion",
        type=_non_negative_float,
        default=1.0,
        metavar="X",
        help="scales the chance that a session leaves part of the room unobserved (0 = never; default 1, lab only)",
    )
    parser.add_argument(
        "--misaligned",
        type=_non_negative_int,
        default=1,
        metavar="N",
        help="sessions observed through a rigid offset of 0.5-0.8 m with no real change (default 1, lab only)",
    )
    parser.add_argument(
        "--twins",
        type=_non_negative_int,
        default=1,
        metavar="N",
        help="pairs of identical objects (same label, same look, >= 2 m apart; default 1, lab only)",
    )
    parser.add_argument(
        "--embedding-dim", type=int, default=32, metavar="D", help="dimension of the appearance embeddings (default 32)"
    )
    stress = parser.add_argument_group("stress options (lab only; defaults: the simulator's usual scene)")
    stress.add_argument(
        "--appearance-cos",
        type=_unit_interval,
        default=None,
        metavar="C",
        help="target cosine between two observations of one object in different sessions (default: from --noise)",
    )
    stress.add_argument(
        "--embedder",
        choices=EMBEDDERS,
        default="default",
        help="clip-like: every embedding in a narrow cone (different objects at 0.7-0.85, the same object "
        "0.6-0.95): appearance nearly uninformative",
    )
    stress.add_argument(
        "--label-variants",
        type=_unit_interval,
        default=0.0,
        metavar="RATE",
        help="chance that an observation's label is a variant: synonym, plural, case, spacing (e.g. 0.1)",
    )
    stress.add_argument(
        "--misalign-shift",
        type=_non_negative_float,
        default=None,
        metavar="M",
        help="misaligned sessions shifted by M metres in a random horizontal direction",
    )
    stress.add_argument(
        "--misalign-yaw",
        type=_non_negative_float,
        default=None,
        metavar="DEG",
        help="misaligned sessions rotated by DEG degrees about the room's centre (with --misalign-shift or alone)",
    )
    stress.add_argument(
        "--move-range",
        type=_non_negative_float,
        nargs=2,
        default=None,
        metavar=("LO", "HI"),
        help="draw move distances of semi-static and volatile objects from [LO, HI] metres",
    )
    stress.add_argument(
        "--unobserved-changes",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="move and remove objects inside a session's unobserved region, dated when next observed (default on)",
    )
    stress.add_argument(
        "--change-in-misaligned",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="move one object inside each misaligned session, dated to the next regular session (default on)",
    )
    stress.add_argument("--twins-mixed", action="store_true", help="one twin of each pair static, the other volatile")
    stress.add_argument(
        "--up-axis",
        choices=UP_AXES,
        default="z",
        help="the vertical axis of the written frame (default z; y writes the same scene y-up, as vision tools and "
        "the authors' Lab-S / Lab-L do)",
    )
    parser.add_argument(
        "--render",
        action="store_true",
        help="also render RGB-D recordings of the scene into DIR/recordings (needs ltmem.evals.render)",
    )


def run(args: argparse.Namespace) -> int:
    from ..errors import LtMemError
    from ..evals.simulate import simulate
    from ..evals.writer import summary, write_simulation

    render = None
    if args.render:  # checked before anything is written
        try:
            module = importlib.import_module("ltmem.evals.render")
        except ImportError as exc:
            raise LtMemError(f"--render needs ltmem.evals.render, which cannot be imported: {exc}") from None
        render = getattr(module, "render_scene", None)
        if render is None:
            raise LtMemError("--render needs ltmem.evals.render.render_scene, which does not exist")

    result = simulate(
        args.seed,
        scene=args.scene,
        objects=args.objects,
        sessions=args.sessions,
        noise=args.noise,
        occlusion=args.occlusion,
        misaligned=args.misaligned,
        twins=args.twins,
        embedding_dim=args.embedding_dim,
        appearance_cos=args.appearance_cos,
        embedder=args.embedder,
        label_variants=args.label_variants,
        misalign_shift_m=args.misalign_shift,
        misalign_yaw_deg=args.misalign_yaw,
        move_range_m=tuple(args.move_range) if args.move_range else None,
        unobserved_changes=args.unobserved_changes,
        change_in_misaligned=args.change_in_misaligned,
        twins_mixed=args.twins_mixed,
        up_axis=args.up_axis,
    )
    out: Path = args.out
    claim_folder(out, command="simulate", option="--out", force=args.force)
    written = write_simulation(result, out)
    info = summary(result)
    events = ", ".join(f"{k} {v}" for k, v in info["events"].items()) or "none"
    print(
        f"{info['environment']}: {info['sessions']} sessions, {info['objects']} objects, "
        f"{info['observations']} observations"
    )
    print(f"events: {events}")
    if info["misaligned_sessions"]:
        print(f"misaligned sessions: {', '.join(map(str, info['misaligned_sessions']))}")
    if info["partial_coverage_sessions"]:
        print(f"sessions with part of the space unobserved: {', '.join(map(str, info['partial_coverage_sessions']))}")
    print(f"QA: {info['qa']} questions over {len(info['qa_by_type'])} types")
    print(f"wrote {len(written) - 1} session files to {out / 'sessions'} and {out / 'ground_truth.json'}")
    if render is not None:
        render(result.scene, out / "recordings", seed=args.seed)
        print(f"rendered recordings to {out / 'recordings'}")
    return 0
