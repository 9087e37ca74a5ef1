"""`ltmem perceive`: RGB-D / pointmap recordings with instance masks to aligned ltmem.session/v1 files."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._outputs import add_force, output_folder

HELP = "lift, align and write recordings (RGB-D or pointmaps + poses + masks) as ltmem.session/v1 files"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "recordings",
        nargs="+",
        type=Path,
        metavar="RECORDING",
        help="recording folders (with session.json), or folders holding several of them",
    )
    parser.add_argument(
        "--out", required=True, type=Path, metavar="DIR", help="folder for the session files (new or empty)"
    )
    add_force(parser, "--out")
    parser.add_argument(
        "--onnx-model",
        type=Path,
        metavar="FILE",
        help="image encoder (.onnx, e.g. an exported DINOv2 / CLIP vision tower) for the embeddings; "
        "default: the classical colour-and-shape descriptor",
    )
    parser.add_argument("--gauge", type=int, metavar="INDEX", help="session index that fixes the world frame")
    parser.add_argument(
        "--images", action="store_true", help="also save a crop of each observation (the files' `image` field)"
    )
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress bars or per-session lines")


def run(args: argparse.Namespace) -> int:
    from ..perception.embedding import ClassicalEmbedder, Embedder, OnnxEmbedder
    from ..perception.pipeline import perceive

    embedder: Embedder = OnnxEmbedder(args.onnx_model) if args.onnx_model else ClassicalEmbedder()
    with output_folder(args.out, command="perceive", option="--out", force=args.force):  # removed again on failure
        result = perceive(
            args.recordings,
            args.out,
            embedder=embedder,
            gauge=args.gauge,
            progress=not args.quiet and sys.stderr.isatty(),
            images=args.images,
        )
    if not args.quiet:
        for path, doc in zip(result.files, result.documents, strict=True):
            align = doc["session"]["metadata"]["perception"]["alignment"]
            flag = "  FLAGGED" if align["flagged"] else ""
            print(
                f"{doc['environment']} session {doc['session']['index']}: {len(doc['observations'])} observations, "
                f"alignment {align['status']} (residual {100 * align['residual_m']:.1f} cm, "
                f"{align['residual_deg']:.2f} deg){flag} -> {path}"
            )
        print(f"alignment report: {result.report_path}")
    return 0
