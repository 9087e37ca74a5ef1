"""Perception benchmark: prints figures against the goals of issue 5 (not a timed test).

    .venv/bin/python -m ltmem.evals.bench_perception [--quick] [--scene synthetic|lab] [--seed N]

1. Accuracy: a 10-session scene rendered at 640x480 (24 keyframes per session), perceived and aligned;
   median centroid error against the truth for unoccluded objects (visible in at least a quarter of the
   session's frames, never clipped by a coverage limit) and for all matched objects; per-session
   alignment error (translation at the session's own cloud in cm, rotation in degrees, scale).
2. Lifting speed: one session of a 20-object scene at 640x480 with every mask split in two (about 20 mask
   instances per frame), frames/s including reading the files and merging.
3. Alignment speed: 10 sessions x 100 keyframes (rendered at 320x240 to keep the benchmark short;
   alignment works on voxelised clouds, so its cost barely depends on the resolution).
4. End to end (`--scene lab` only): the simulator's lab scene (10 sessions, a misaligned one included),
   rendered, perceived, ingested by the full method; event F1 against the simulator's ground truth, whose
   observation map is rebuilt for the perceived observations (same label, nearest true position).
5. Peak memory (max RSS of this process).
Goals: centroid <= 5 cm, alignment <= 3 cm and <= 1 deg, lifting >= 15 frames/s, alignment <= 60 s,
event F1 >= 0.9. Wall times depend on what else runs: the load average is printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np


def _scene(kind: str, seed: int, objects: int, sessions: int) -> Any:
    if kind == "lab":
        from .simulate import simulate

        return simulate(seed, sessions=sessions, objects=objects, misaligned=0).scene
    from .synthetic import make_scene

    return make_scene(objects=objects, sessions=sessions, seed=seed)


def _match_errors(docs: list[dict[str, Any]], truth: dict[str, Any], frames: int) -> tuple[list[float], list[float]]:
    """Centroid errors (m) of observations against same-label truth objects of their session (nearest)."""
    by_index = {s["index"]: s for s in truth["sessions"]}
    all_err: list[float] = []
    clean_err: list[float] = []
    for doc in docs:
        tr = by_index[doc["session"]["index"]]
        used: set[str] = set()
        for obs in sorted(doc["observations"], key=lambda o: -o.get("frames", 0)):
            cands = [o for o in tr["objects"] if o["label"] == obs["label"] and o["object_id"] not in used]
            if not cands:
                continue
            best = min(cands, key=lambda o: float(np.linalg.norm(np.subtract(o["position"], obs["centroid"]))))
            used.add(best["object_id"])
            err = float(np.linalg.norm(np.subtract(best["position"], obs["centroid"])))
            all_err.append(err)
            if best["frames_visible"] >= max(2, frames // 4) and not best.get("clipped", False):
                clean_err.append(err)
    return all_err, clean_err


def bench_accuracy(kind: str, seed: int, frames: int, sessions: int, work: Path) -> dict[str, Any]:
    from ..perception.geometry import sim3_error
    from ..perception.pipeline import perceive
    from .render import render_scene

    scene = _scene(kind, seed, 12, sessions)
    t0 = time.perf_counter()
    paths = render_scene(scene, work / "acc", seed=seed, frames_per_session=frames)
    render_s = time.perf_counter() - t0
    result = perceive(paths, work / "acc-out", progress=False)
    truth = json.loads((work / "acc" / "anchors.json").read_text())
    all_err, clean_err = _match_errors(result.documents, truth, frames)
    env = next(iter(result.alignments.values()))
    lifted = {ls.recording.index: ls for ls in result.lifted}
    per_session = []
    for tr in truth["sessions"]:
        sa = env.sessions[tr["index"]]
        pts = lifted[tr["index"]].scene_points[::20]
        e = sim3_error(sa.world_from_local, np.array(tr["world_from_local"]), pts)
        per_session.append(
            {
                "index": tr["index"],
                "status": sa.status,
                "cm": round(100 * e["points_mean"], 2),
                "deg": round(e["rotation_deg"], 3),
                "scale_rel": round(e["scale_rel"], 4),
                "true_scale": round(1 / tr["scale_local_per_world"], 3),
            }
        )
    return {
        "scene": kind,
        "render_s": round(render_s, 1),
        "perceive_s": {k: round(v, 1) for k, v in result.seconds.items()},
        "observations": sum(len(d["observations"]) for d in result.documents),
        "centroid_median_cm_unoccluded": round(100 * statistics.median(clean_err), 2) if clean_err else None,
        "centroid_median_cm_all": round(100 * statistics.median(all_err), 2) if all_err else None,
        "centroid_p90_cm_all": round(100 * float(np.percentile(all_err, 90)), 2) if all_err else None,
        "n_unoccluded": len(clean_err),
        "n_matched": len(all_err),
        "alignment": per_session,
        "alignment_max_cm": max(s["cm"] for s in per_session),
        "alignment_max_deg": max(s["deg"] for s in per_session),
    }


def bench_lift_speed(seed: int, frames: int, work: Path) -> dict[str, Any]:
    from ..perception.lift import lift_recording
    from ..perception.recording import Recording
    from .render import RenderConfig, render_scene
    from .synthetic import make_scene

    scene = make_scene(objects=20, sessions=1, seed=seed, room_m=(8.0, 7.0, 2.8))
    # every visible object's mask split in two: about 20 mask instances per frame
    cfg = RenderConfig(fragment_rate=1.0, miss_rate=0.0)
    paths = render_scene(scene, work / "speed", seed=seed, frames_per_session=frames, config=cfg)
    rec = Recording(paths[0])
    # one-time imports are not lifting time
    import cv2  # noqa: F401
    import open3d  # noqa: F401
    import scipy.spatial  # noqa: F401

    instances = [len(rec.read_mask(i)[1]) for i in range(len(rec))]
    t0 = time.perf_counter()
    c0 = time.process_time()
    lifted = lift_recording(rec)
    sec = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return {
        "frames": frames,
        "resolution": "640x480",
        "objects_in_scene": 20,
        "mean_instances_per_frame": round(float(np.mean(instances)), 1),
        "seconds": round(sec, 2),
        "frames_per_s": round(frames / sec, 1),
        "cpu_seconds": round(cpu, 2),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "objects_found": len(lifted.objects),
    }


def bench_align_speed(seed: int, sessions: int, frames: int, work: Path) -> dict[str, Any]:
    from ..perception.align import align_sessions
    from ..perception.lift import lift_recording
    from ..perception.recording import Recording
    from .render import render_scene
    from .synthetic import make_scene

    scene = make_scene(objects=12, sessions=sessions, seed=seed)
    t0 = time.perf_counter()
    paths = render_scene(scene, work / "align", seed=seed, width=320, height=240, frames_per_session=frames)
    render_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    lifted = [lift_recording(Recording(p)) for p in paths]
    lift_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = align_sessions(lifted)
    align_s = time.perf_counter() - t0
    return {
        "sessions": sessions,
        "keyframes_per_session": frames,
        "render_s": round(render_s, 1),
        "lift_s": round(lift_s, 1),
        "align_s": round(align_s, 1),
        "pairs": len(res.pairs),
        "flagged": [k for k, v in res.sessions.items() if v.flagged],
    }


def map_observations(docs: list[dict[str, Any]], truth: dict[str, Any]) -> dict[str, str]:
    mapping: dict[str, str] = {}
    by_index = {s["index"]: s for s in truth["sessions"]}
    for doc in docs:
        tr = by_index[doc["session"]["index"]]
        used: set[str] = set()
        for obs in sorted(doc["observations"], key=lambda o: -o.get("frames", 0)):
            cands = [o for o in tr["objects"] if o["label"] == obs["label"] and o["object_id"] not in used]
            if cands:
                best = min(cands, key=lambda o: float(np.linalg.norm(np.subtract(o["position"], obs["centroid"]))))
                used.add(best["object_id"])
                mapping[obs["id"]] = best["object_id"]
    return mapping


def bench_end_to_end(seed: int, frames: int, work: Path) -> dict[str, Any]:
    import shutil

    from ..perception.pipeline import perceive
    from .harness import load_scenario, run_method
    from .render import render_scene
    from .simulate import simulate, write_simulation

    sim = simulate(seed)
    write_simulation(sim, work / "e2e-sim")
    paths = render_scene(sim.scene, work / "e2e-rec", seed=seed, frames_per_session=frames)
    result = perceive(paths, work / "e2e-out", progress=False)
    truth = json.loads((work / "e2e-rec" / "anchors.json").read_text())
    gt = json.loads((work / "e2e-sim" / "ground_truth.json").read_text())
    gt["observations"] = map_observations(result.documents, truth)
    scen = work / "e2e-scenario"
    (scen / "sessions").mkdir(parents=True)
    for f in result.files:
        shutil.copy(f, scen / "sessions" / f.name)
    (scen / "ground_truth.json").write_text(json.dumps(gt))
    (work / "e2e-mem").mkdir()
    direct = run_method(load_scenario(work / "e2e-sim"), "full", work / "e2e-mem", questions=False)
    run = run_method(load_scenario(scen), "full", work / "e2e-mem", questions=False)
    flagged = [k for res in result.alignments.values() for k, v in res.sessions.items() if v.flagged]
    return {
        "event_f1_from_rendered_frames": round(run.events.f1, 3),
        "precision": round(run.events.precision, 3),
        "recall": round(run.events.recall, 3),
        "missed": [list(m) for m in run.events.missed],
        "spurious": [list(s) for s in run.events.spurious],
        "event_f1_from_simulated_observations": round(direct.events.f1, 3),
        "misaligned_sessions_in_truth": gt.get("misaligned_sessions", []),
        "flagged_sessions": flagged,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", choices=("synthetic", "lab"), default="lab")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="fewer frames and sessions (a smoke run)")
    args = ap.parse_args(argv)
    acc_frames, acc_sessions, speed_frames, al_sessions, al_frames = (24, 10, 60, 10, 100)
    if args.quick:
        acc_frames, acc_sessions, speed_frames, al_sessions, al_frames = (12, 3, 10, 3, 20)
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="ltmem-bench-") as tmp:
        work = Path(tmp)
        out["accuracy"] = bench_accuracy(args.scene, args.seed, acc_frames, acc_sessions, work)
        print(json.dumps({"accuracy": out["accuracy"]}, indent=1), flush=True)
        out["lift_speed"] = bench_lift_speed(args.seed, speed_frames, work)
        print(json.dumps({"lift_speed": out["lift_speed"]}, indent=1), flush=True)
        out["align_speed"] = bench_align_speed(args.seed, al_sessions, al_frames, work)
        print(json.dumps({"align_speed": out["align_speed"]}, indent=1), flush=True)
        if args.scene == "lab" and not args.quick:
            out["end_to_end"] = bench_end_to_end(args.seed, acc_frames, work)
            print(json.dumps({"end_to_end": out["end_to_end"]}, indent=1), flush=True)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    acc = out["accuracy"]
    print("\nsummary (goal in brackets)")
    print(f"  centroid error, unoccluded, median: {acc['centroid_median_cm_unoccluded']} cm (<= 5)")
    print(f"  centroid error, all matched, median: {acc['centroid_median_cm_all']} cm")
    print(
        f"  alignment error, worst session: {acc['alignment_max_cm']} cm, {acc['alignment_max_deg']} deg (<= 3, <= 1)"
    )
    ls = out["lift_speed"]
    print(
        f"  lifting: {ls['frames_per_s']} frames/s at 640x480, 20 objects (>= 15);"
        f" {ls['frames'] / max(ls['cpu_seconds'], 1e-9):.1f} frames per CPU-second,"
        f" load average {ls['load_average_1min']}"
    )
    al = out["align_speed"]
    print(
        f"  alignment: {al['align_s']} s for {al['sessions']} sessions x {al['keyframes_per_session']} keyframes"
        " (<= 60)"
    )
    if "end_to_end" in out:
        e2e = out["end_to_end"]
        print(
            f"  event F1 from rendered frames: {e2e['event_f1_from_rendered_frames']} (>= 0.9);"
            f" from the simulator's own observations: {e2e['event_f1_from_simulated_observations']}"
        )
    print(f"  peak memory: {peak_mb:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
