"""Scene simulator: a multi-session environment with known ground truth (`ltmem simulate`).

`simulate(seed, ...)` builds a `Scene` (ltmem.evals.scene), observes it once per session as
`ltmem.session/v1` documents and derives the ground truth (`ltmem.groundtruth/v1`, documented in
ltmem.evals.groundtruth) with its QA pairs (ltmem.evals.qa). Everything comes from one
`numpy.random.default_rng(seed)`: the same arguments give byte-identical files.

The lab scene (environment "lab-sim", room 8 x 6 x 3 m, larger for many objects):
- static objects never move; semi-static ones move 1-2 times by 1.0-2.5 m; volatile ones move often
  (0.6-3 m), disappear and reappear (in place or elsewhere); some objects appear late.
- Position noise grows with size (`catalog.position_sigma_m`: 0.04 m + 0.08 x the largest horizontal extent,
  0.02-0.04 m for objects under 0.5 m), with rare 0.3-0.5 m offsets of large static objects.
- Embeddings have cosine ~0.95 to the truth, ~0.7 between different objects of one label and 0.995 between
  twins, which stay >= 2 m apart.
- Some sessions leave a region of the room unobserved (`coverage` lists what was observed); nothing inside it is
  observed, and (unless `unobserved_changes`) no change is ever scripted where it could not be seen.
- Misaligned sessions (never session 1 or 2) repeat the previous placements, observed through a rigid offset
  (0.5-0.8 m translation plus a small yaw about the origin).
The stress options (ltmem.evals.variations.Variations) change these rules one by one: appearance noise, a
clip-like embedder, label variants, the misalignment's shift and yaw, move distances, changes where the robot
could not see them or inside a misaligned session, twins of differing volatility.
The lab scene is built in ltmem.evals.lab and the parking scene (described there) in ltmem.evals.parking;
ltmem.evals.writer writes the result to disk.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import InputError
from ..memory.frame import in_frame
from ..models import SESSION_SCHEMA, Vec3
from . import catalog, lab
from .groundtruth import build_ground_truth, derive_events, observed
from .parking import ENVIRONMENT as PARKING_ENVIRONMENT
from .parking import build_parking_scene
from .qa import lab_questions, parking_questions
from .scene import Misalignment, Placement, Scene, SceneObject, SimulationResult
from .sessions import aabb
from .variations import Embed, Embedder, Variations, default_embed
from .writer import readable_json, session_filename, summary, write_simulation

__all__ = [
    "LAB_ENVIRONMENT",
    "PARKING_ENVIRONMENT",
    "SCENES",
    "SimulationResult",
    "apply_misalignment",
    "observe_scene",
    "readable_json",
    "session_filename",
    "simulate",
    "summary",
    "write_simulation",
]
"""`write_simulation`, `summary`, `readable_json` and `session_filename` live in ltmem.evals.writer and
`SimulationResult` in ltmem.evals.scene; they stay importable from here, the simulator's entry point."""

LAB_ENVIRONMENT = lab.ENVIRONMENT
SCENES = ("lab", "parking")

P_LARGE_OFFSET = 0.05
"""Chance that the observed centroid of a large static object (footprint >= 1 m) is off by LARGE_OFFSET_M in a
session (noise = 1): a partial view of a sofa or a shelf."""
LARGE_OFFSET_M = (0.2, 1.2)
"""Range of such an offset: it straddles the motion tolerances, so a fixed threshold is sometimes tripped by it."""


# ---------------------------------------------------------------------------------------------
# Observing a scene
# ---------------------------------------------------------------------------------------------


def apply_misalignment(m: Misalignment, p: Vec3) -> Vec3:
    c, s = math.cos(m.yaw_rad), math.sin(m.yaw_rad)
    t = m.translation_m
    return (c * p[0] - s * p[1] + t[0], s * p[0] + c * p[1] + t[1], p[2] + t[2])


_SHAPE_FILL = {"box": 1.0, "cylinder": math.pi / 4, "sphere": math.pi / 6}


def observe_scene(
    rng: np.random.Generator,
    scene: Scene,
    noise: float,
    *,
    embed: Embed | None = None,
    relabel: Callable[[str], str] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """Session documents for every session of `scene`, and the observation -> object map. `embed` draws the
    observed embeddings (default: perturbed to catalog.observation_cos(noise)); `relabel` names each
    observation's object (default: its label)."""
    docs: list[dict[str, Any]] = []
    truth: dict[str, str] = {}
    objects = {o.id: o for o in scene.objects}
    embed = embed or default_embed(noise)
    for session in scene.sessions:
        rows: list[tuple[str, dict[str, Any]]] = []
        for placement in session.placements:
            if not observed(session, placement.position):
                continue
            obj = objects[placement.object_id]
            row = _observation(rng, obj, placement, session.misalignment, noise, embed)
            if relabel is not None:
                row["label"] = relabel(obj.label)
            rows.append((obj.id, row))
        observations = []
        for k, i in enumerate(rng.permutation(len(rows))):
            oid, row = rows[int(i)]
            obs_id = f"{session.id}/o{k}"
            truth[obs_id] = oid
            observations.append({"id": obs_id, **row})
        docs.append(
            {
                "schema": SESSION_SCHEMA,
                "environment": scene.environment,
                "session": {
                    "index": session.index,
                    "id": session.id,
                    "recorded_at": session.recorded_at,
                    "metadata": dict(session.metadata),
                },
                "coverage": {"boxes": [[round(v, 4) for v in box] for box in session.coverage]},
                "observations": observations,
            }
        )
    return docs, truth


def _observation(
    rng: np.random.Generator,
    obj: SceneObject,
    placement: Placement,
    misalignment: Misalignment | None,
    noise: float,
    embed: Embed,
) -> dict[str, Any]:
    sigma, sigma_z = catalog.position_sigma_m(obj.size_m, noise), catalog.vertical_sigma_m(obj.size_m, noise)
    dx, dy = rng.normal(0.0, sigma, size=2) if sigma > 0 else (0.0, 0.0)
    dz = float(rng.normal(0.0, sigma_z)) if sigma_z > 0 else 0.0
    large = max(obj.size_m[0], obj.size_m[1]) >= 1.0
    if obj.volatility_class == "static" and large and rng.random() < P_LARGE_OFFSET * min(noise, 1):
        angle, d = rng.uniform(-math.pi, math.pi), noise * rng.uniform(*LARGE_OFFSET_M)
        dx, dy = dx + d * math.cos(angle), dy + d * math.sin(angle)
    p = placement.position
    centroid: Vec3 = (p[0] + float(dx), p[1] + float(dy), p[2] + dz)
    if misalignment is not None:
        centroid = apply_misalignment(misalignment, centroid)
    box = aabb(obj.size_m, placement.yaw_rad)
    shrink = 1.0 - noise * rng.uniform(0.0, 0.2, size=3)
    extent = [max(0.005, b * max(0.5, float(f))) for b, f in zip(box, shrink, strict=True)]
    volume = _SHAPE_FILL[obj.shape] * extent[0] * extent[1] * extent[2]
    embedding = embed(rng, np.asarray(obj.appearance))
    largest = max(obj.size_m)
    confidence = float(np.clip(rng.normal(0.93 if largest >= 0.3 else 0.85, 0.04), 0.3, 0.999))
    frames = int(round(6 + 25 * min(largest, 1.5))) + int(rng.integers(0, 10))
    return {
        "label": obj.label,
        "centroid": [round(v, 4) for v in centroid],
        "volume": round(volume, 5),
        "extent": [round(v, 4) for v in extent],
        "embedding": [round(float(v), 4) for v in embedding],
        "confidence": round(confidence, 3),
        "frames": frames,
    }


# ---------------------------------------------------------------------------------------------
# Entry point
# ---------------------------------------------------------------------------------------------


def simulate(
    seed: int,
    *,
    scene: str = "lab",
    objects: int | None = None,
    sessions: int = 10,
    noise: float = 1.0,
    occlusion: float = 1.0,
    misaligned: int = 1,
    twins: int = 1,
    embedding_dim: int = 32,
    appearance_cos: float | None = None,
    embedder: Embedder = "default",
    label_variants: float = 0.0,
    misalign_shift_m: float | None = None,
    misalign_yaw_deg: float | None = None,
    move_range_m: tuple[float, float] | None = None,
    unobserved_changes: bool = True,
    change_in_misaligned: bool = True,
    twins_mixed: bool = False,
    up_axis: str = "z",
) -> SimulationResult:
    """Simulate `sessions` visits to an environment; reproducible from `seed`.

    `objects` is the number of objects in the lab (default 12, twins included) or of parking slots (default 36).
    `noise` scales position, size and appearance noise; `occlusion` the chance that a session leaves part of the
    room unobserved; `misaligned` is the number of misaligned sessions and `twins` of identical pairs (lab only:
    the parking scene is fully observed and aligned). The remaining options stress the lab scene (lab only; see
    `Variations`); at their defaults the output is the simulator's usual one.
    """
    variations = Variations(
        appearance_cos=appearance_cos,
        embedder=embedder,
        label_variants=label_variants,
        misalign_shift_m=misalign_shift_m,
        misalign_yaw_deg=misalign_yaw_deg,
        move_range_m=move_range_m,
        unobserved_changes=unobserved_changes,
        change_in_misaligned=change_in_misaligned,
        twins_mixed=twins_mixed,
        up_axis=up_axis,
    )
    variations.validate()
    if scene not in SCENES:
        raise InputError(f"unknown scene {scene!r}; choose one of {', '.join(SCENES)}", field="scene")
    if not 1 <= sessions <= 999:
        raise InputError("sessions must be between 1 and 999", field="sessions")
    if noise < 0 or not math.isfinite(noise):
        raise InputError("noise must be a finite number >= 0", field="noise")
    if occlusion < 0 or not math.isfinite(occlusion):
        raise InputError("occlusion must be a finite number >= 0", field="occlusion")
    if misaligned < 0 or twins < 0:
        raise InputError("misaligned and twins must be >= 0", field="misaligned" if misaligned < 0 else "twins")
    if not 4 <= embedding_dim <= 4096:
        raise InputError("embedding dimension must be between 4 and 4096", field="embedding_dim")
    rng = np.random.default_rng(seed)
    if scene == "parking":
        if variations != Variations():
            raise InputError("the stress options apply to the lab scene only", field="scene")
        built = build_parking_scene(rng, slots=objects or 36, sessions=sessions, dim=embedding_dim)
        docs, obs_truth = observe_scene(rng, built, noise)
        events = derive_events(built)
        qa = parking_questions(rng, built)
    else:
        n_objects = 12 if objects is None else objects
        if not 4 <= n_objects <= 500:
            raise InputError("a lab scene holds between 4 and 500 objects", field="objects")
        clip = variations.clip_basis(seed, embedding_dim)
        basis = clip[0] if clip else None
        builder = lab.LabBuilder(rng, n_objects, sessions, noise, occlusion, embedding_dim, variations, basis)
        builder.compose(n_objects, twins)
        built = builder.build(misaligned)
        docs, obs_truth = observe_scene(
            rng,
            built,
            noise,
            embed=variations.embed(noise, clip),
            relabel=variations.relabeler(seed),
        )
        events = derive_events(built)
        qa = lab_questions(rng, built, events, noise=noise)
    truth = build_ground_truth(built, obs_truth, events, qa)
    if variations.up_axis != "z":
        up = "xyz".index(variations.up_axis)
        docs, truth = reframe(docs, up), reframe(truth, up)
    return SimulationResult(scene=built, sessions=docs, ground_truth=truth, seed=seed)


_POINTS = {"centroid", "extent", "position", "previous_position", "from", "to", "room_size_m"}
"""Keys of session documents and ground truth whose value is one [x, y, z] (a size permutes like a place)."""


def reframe(value: Any, up: int) -> Any:
    """Documents written in a frame whose vertical axis is `up` (a cyclic permutation of z-up: the frame stays
    right-handed, and the scene is the same scene): every place, size and coverage box is permuted."""

    def point(p: Any) -> Any:
        return in_frame(np.asarray(p), up).tolist() if isinstance(p, list) and len(p) == 3 else reframe(p, up)

    if isinstance(value, list):
        return [reframe(v, up) for v in value]
    if not isinstance(value, dict):
        return value
    out: dict[str, Any] = {}
    for key, v in value.items():
        if key in _POINTS:
            out[key] = point(v)
        elif key == "positions" and isinstance(v, list):
            out[key] = [point(p) for p in v]
        elif key == "boxes" and isinstance(v, list):
            out[key] = [[*point(b[:3]), *point(b[3:])] for b in v]
        else:
            out[key] = reframe(v, up)
    return out
