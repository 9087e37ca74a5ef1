"""Separability of visual descriptors on the authors' real frames (Lab-S, Lab-L); prints figures.

    .venv/bin/python -m ltmem.evals.bench_embedding [--data ../shared/data/ltmem-demo] [--onnx-model M.onnx]

Every present object of a published session has one 480x360 frame with the object in view and the room
behind it (`observations/<env>/<object>/sK.webp`). Per environment, every pair of frames is one of:

- same object, two sessions (positive); `moved` when its published positions in the two sessions are
  more than `MOVED_M` apart (seen against another background), else `stayed`;
- different objects in one session (the calibration's free negatives);
- different objects in two sessions.

For each descriptor variant the script prints the cosine distribution of each kind (mean and the 10th,
50th and 90th percentiles) and the ROC AUC of same object against different objects: against
cross-session negatives (the main figure: what re-identification across sessions faces), against
same-session negatives, and the cross-session AUC restricted to moved or to stayed positives. Absolute
cosines matter less than these AUCs, since the reasoning layer calibrates similarity per environment.
Two named pairs show the failure the centre weighting addresses (the objects moved between them).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

MOVED_M = 1.0
"""A same-object pair counts as `moved` when its two published positions are further apart (metres); the
published positions of objects kept in place wander by up to about 0.4-0.8 m (SLAM/segmentation noise)."""

NAMED_PAIRS = (("lab-s", "robot dog", 5, 6), ("lab-l", "scissor", 6, 7))
"""(environment, object, session, session): same-object pairs whose cosine the README quoted."""


@dataclass(frozen=True)
class Frame:
    env: str
    label: str
    session: int  # 1-based
    path: Path
    position: tuple[float, float, float]


def frames(root: Path, envs: Sequence[str]) -> list[Frame]:
    """The observation frames of the published memories, in environment, session, object order."""
    out = []
    for env in envs:
        memory = json.loads((root / f"{env}-memory.json").read_text(encoding="utf-8"))
        for k, name in enumerate(memory["sessions"], start=1):
            for label, obj in memory["objects"].items():
                entry = obj["sessions"].get(name) or {}
                image = entry.get("observationImage")
                if entry.get("present") and entry.get("position") and image and (root / image).is_file():
                    pos = tuple(float(v) for v in entry["position"])
                    out.append(Frame(env, label, k, root / image, (pos[0], pos[1], pos[2])))
    return out


def roc_auc(pos: Sequence[float], neg: Sequence[float]) -> float:
    """P(a positive scores above a negative), ties counted half (Mann-Whitney U / (n_pos n_neg))."""
    p, n = np.asarray(pos, dtype=np.float64), np.asarray(neg, dtype=np.float64)
    if p.size == 0 or n.size == 0:
        return float("nan")
    values = np.concatenate([p, n])
    order = np.argsort(values, kind="mergesort")
    ranks = np.empty(values.size, dtype=np.float64)
    ranks[order] = np.arange(1, values.size + 1, dtype=np.float64)
    # Average the ranks of tied values.
    uniq, inverse, counts = np.unique(values, return_inverse=True, return_counts=True)
    if uniq.size < values.size:
        sums = np.bincount(inverse, weights=ranks)
        ranks = (sums / counts)[inverse]
    u = float(ranks[: p.size].sum()) - p.size * (p.size + 1) / 2.0
    return u / (p.size * n.size)


def pair_cosines(items: Sequence[Frame], vecs: np.ndarray) -> dict[str, list[float]]:
    """Cosines of every same-environment pair, by kind: same_moved, same_stayed, diff_same, diff_cross."""
    kinds: dict[str, list[float]] = {"same_moved": [], "same_stayed": [], "diff_same": [], "diff_cross": []}
    for i, j in itertools.combinations(range(len(items)), 2):
        a, b = items[i], items[j]
        if a.env != b.env:
            continue
        c = float(vecs[i] @ vecs[j])
        if a.label == b.label:
            moved = float(np.linalg.norm(np.subtract(a.position, b.position))) > MOVED_M
            kinds["same_moved" if moved else "same_stayed"].append(c)
        else:
            kinds["diff_same" if a.session == b.session else "diff_cross"].append(c)
    return kinds


def summary(kinds: dict[str, list[float]]) -> dict[str, Any]:
    same = kinds["same_moved"] + kinds["same_stayed"]

    def dist(values: Sequence[float]) -> dict[str, float]:
        v = np.asarray(values, dtype=np.float64)
        if v.size == 0:
            return {"n": 0, "mean": float("nan"), "p10": float("nan"), "p50": float("nan"), "p90": float("nan")}
        p10, p50, p90 = np.percentile(v, [10, 50, 90])
        return {"n": int(v.size), "mean": float(v.mean()), "p10": float(p10), "p50": float(p50), "p90": float(p90)}

    return {
        "same": dist(same),
        "diff_same_session": dist(kinds["diff_same"]),
        "diff_cross_session": dist(kinds["diff_cross"]),
        "auc": roc_auc(same, kinds["diff_cross"]),
        "auc_vs_same_session": roc_auc(same, kinds["diff_same"]),
        "auc_moved": roc_auc(kinds["same_moved"], kinds["diff_cross"]),
        "auc_stayed": roc_auc(kinds["same_stayed"], kinds["diff_cross"]),
        "moved_pairs": len(kinds["same_moved"]),
        "stayed_pairs": len(kinds["same_stayed"]),
    }


def variants(onnx_model: Path | None = None) -> dict[str, Callable[[], Any]]:
    """Descriptor variants by name (factories; the default first)."""
    from ..perception.embedding import ClassicalEmbedder, OnnxEmbedder

    out: dict[str, Callable[[], Any]] = {
        f"centre sigma {ClassicalEmbedder.CENTRE_SIGMA:g} (default)": ClassicalEmbedder,
        "uniform (before)": lambda: ClassicalEmbedder(centre_sigma=None),
        "centre sigma 0.1": lambda: ClassicalEmbedder(centre_sigma=0.1),
        "centre sigma 0.25": lambda: ClassicalEmbedder(centre_sigma=0.25),
    }
    if onnx_model is not None:
        out[f"onnx {onnx_model.name}"] = lambda: OnnxEmbedder(onnx_model)
    return out


def evaluate(root: Path, names: Sequence[str] | None = None, onnx_model: Path | None = None) -> dict[str, Any]:
    """Per variant and environment (and both pooled): the summary figures and the named pairs' cosines."""
    from ..perception.embedding import read_image
    from .ltmem_demo import ENVIRONMENTS

    items = frames(root, ENVIRONMENTS)
    images = [read_image(f.path) for f in items]
    index = {(f.env, f.label, f.session): i for i, f in enumerate(items)}
    results: dict[str, Any] = {}
    for name, make in variants(onnx_model).items():
        if names and name not in names:
            continue
        embedder = make()
        vecs = np.array([embedder.embed(img) for img in images], dtype=np.float64)
        per_env: dict[str, Any] = {}
        pooled: dict[str, list[float]] = {}
        for env in ENVIRONMENTS:
            sel = [i for i, f in enumerate(items) if f.env == env]
            kinds = pair_cosines([items[i] for i in sel], vecs[sel])
            per_env[env] = summary(kinds)
            for k, v in kinds.items():
                pooled.setdefault(k, []).extend(v)
        per_env["both"] = summary(pooled)
        named = {}
        for env, label, s1, s2 in NAMED_PAIRS:
            i, j = index.get((env, label, s1)), index.get((env, label, s2))
            if i is not None and j is not None:
                named[f"{env} {label} S{s1}->S{s2}"] = float(vecs[i] @ vecs[j])
        results[name] = {"environments": per_env, "named_pairs": named, "frames": len(items)}
    return results


def _fmt_dist(d: dict[str, float]) -> str:
    return f"{d['mean']:.2f} ({d['p10']:.2f}/{d['p50']:.2f}/{d['p90']:.2f})"


def report(results: dict[str, Any]) -> str:
    lines = []
    first = next(iter(results.values()))
    both = first["environments"]["both"]
    lines.append(
        f"{first['frames']} frames; same-object pairs across sessions: {both['moved_pairs']} moved "
        f"(> {MOVED_M:g} m), {both['stayed_pairs']} stayed; cosine as mean (p10/p50/p90)"
    )
    header = (
        "| variant | env | AUC same vs diff (cross-session) | AUC moved | AUC stayed | AUC vs same-session diff "
        "| same object | diff, same session | diff, cross-session |"
    )
    lines += ["", header, "|" + "---|" * 9]
    for name, r in results.items():
        for env, s in r["environments"].items():
            lines.append(
                f"| {name} | {env} | {s['auc']:.3f} | {s['auc_moved']:.3f} | {s['auc_stayed']:.3f} "
                f"| {s['auc_vs_same_session']:.3f} | {_fmt_dist(s['same'])} | {_fmt_dist(s['diff_same_session'])} "
                f"| {_fmt_dist(s['diff_cross_session'])} |"
            )
    lines += ["", "named same-object pairs (cosine):"]
    for name, r in results.items():
        lines.append(f"- {name}: " + ", ".join(f"{k} {v:.2f}" for k, v in r["named_pairs"].items()))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    from .ltmem_demo import demo_root

    ap = argparse.ArgumentParser(
        prog="python -m ltmem.evals.bench_embedding", description="Separability of visual descriptors on real frames."
    )
    ap.add_argument(
        "--data",
        type=Path,
        default=None,
        help="the ltmem-demo folder (default: $LTMEM_DEMO_DATA, else ../shared/data/ltmem-demo beside the checkout)",
    )
    ap.add_argument("--onnx-model", type=Path, default=None, help="also measure an ONNX image encoder")
    ap.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    args = ap.parse_args(argv)
    root = args.data or demo_root()
    if not (root / "lab-s-memory.json").is_file() or not (root / "lab-l-memory.json").is_file():
        print(f"bench_embedding: no LT-Mem demo data at {root} (lab-s-memory.json, lab-l-memory.json)", file=sys.stderr)
        return 2
    results = evaluate(root, onnx_model=args.onnx_model)
    print(report(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
