"""A second scene generator, written apart from the lab simulator, for the robustness suite's `independent` family.

The lab simulator (`ltmem.evals.simulate`) and the reasoning layer were built side by side, so the suite's other
families share the simulator's statistics. This generator draws scenes from other ones, to show what those hide:
- **catalog**: office, kitchen and storage objects, several per label (six chairs, three monitors, three mugs,
  three crates), the same model of chair looking nearly alike;
- **noise**: Student-t (heavy-tailed) position noise, anisotropic (depth worse than width, height best), growing
  with the object's footprint (a partial view of a table moves its centroid); extents measured 10-20% short;
- **embedder**: a class direction, a label direction and an instance direction, plus a lighting direction that
  every observation of a session shares, plus noise;
- **dynamics**: a mobility per label (mugs and backpacks move often, bookcases never), moves of 0.3-2.5 m,
  disappearances and returns, objects first arriving in later sessions;
- **frames**: healthy sessions carry a small SLAM drift (a few centimetres, a fraction of a degree); misaligned
  ones a gross error about the map's origin, a room corner, not the room's centre.

Ground truth follows the simulator's definitions (`ltmem.evals.groundtruth.derive_events`: an ideal observer dates
each change, misaligned sessions hold none) and the files are written as the simulator's are (`write_simulation`).
No question-answer pairs: the family scores events and the integrity check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..models import Vec3
from .catalog import unit
from .groundtruth import build_ground_truth, derive_events
from .scene import Box6, Misalignment, Placement, Scene, SceneObject, SessionTruth, SimulationResult

ENVIRONMENT = "independent"


@dataclass(frozen=True)
class Kind:
    label: str
    size_m: Vec3
    group: str
    """Objects of one group share an appearance direction (seats, screens, kitchen things ...)."""
    mobility: float
    """Chance of a move per session."""
    variants: tuple[str, ...]
    """How an open-vocabulary detector might name it instead."""
    copies: int = 1
    on_desk: bool = False


CATALOG: tuple[Kind, ...] = (
    Kind("chair", (0.5, 0.5, 0.9), "seat", 0.25, ("Chair", "chairs", "seat"), copies=6),
    Kind("stool", (0.4, 0.4, 0.7), "seat", 0.2, ("stools", "bar stool"), copies=2),
    Kind("armchair", (0.9, 0.9, 1.0), "seat", 0.05, ("arm chair", "Armchair")),
    Kind("table", (1.6, 0.9, 0.75), "table", 0.03, ("tables", "dining table")),
    Kind("coffee table", (1.0, 0.6, 0.45), "table", 0.05, ("coffeetable", "low table")),
    Kind("monitor", (0.6, 0.2, 0.45), "screen", 0.05, ("screen", "computer monitor", "Monitor"), 3, True),
    Kind("tv", (1.2, 0.1, 0.7), "screen", 0.01, ("television", "TV")),
    Kind("mug", (0.09, 0.09, 0.1), "kitchen", 0.4, ("cup", "mugs", "coffee cup"), 3, True),
    Kind("kettle", (0.2, 0.15, 0.25), "kitchen", 0.15, ("electric kettle",), on_desk=True),
    Kind("microwave", (0.5, 0.35, 0.3), "kitchen", 0.01, ("microwave oven",), on_desk=True),
    Kind("bin", (0.35, 0.35, 0.6), "bin", 0.1, ("trash can", "waste basket", "bins"), copies=2),
    Kind("plant pot", (0.35, 0.35, 0.8), "plant", 0.05, ("potted plant", "plant", "plantpot"), copies=2),
    Kind("backpack", (0.3, 0.2, 0.45), "bag", 0.45, ("rucksack", "bag", "back pack")),
    Kind("suitcase", (0.45, 0.25, 0.65), "bag", 0.3, ("luggage", "Suitcase")),
    Kind("crate", (0.6, 0.4, 0.3), "box", 0.3, ("box", "crates", "plastic crate"), copies=3),
    Kind("toolbox", (0.5, 0.2, 0.25), "box", 0.3, ("tool box", "tool kit")),
    Kind("ladder", (0.5, 0.1, 1.8), "tool", 0.2, ("step ladder", "stepladder")),
    Kind("fan", (0.4, 0.4, 1.1), "appliance", 0.15, ("electric fan", "standing fan")),
    Kind("printer", (0.5, 0.45, 0.35), "appliance", 0.02, ("Printer", "laser printer"), on_desk=True),
    Kind("bookcase", (0.9, 0.35, 1.9), "storage", 0.0, ("bookshelf", "book case", "shelves")),
    Kind("cabinet", (0.8, 0.5, 1.2), "storage", 0.0, ("cupboard", "filing cabinet")),
    Kind("umbrella", (0.1, 0.1, 0.9), "tool", 0.35, ("umbrellas",)),
    Kind("laptop", (0.35, 0.25, 0.03), "screen", 0.4, ("notebook", "Laptop", "laptop computer"), on_desk=True),
    Kind("fire extinguisher", (0.2, 0.2, 0.55), "tool", 0.0, ("extinguisher",)),
)
DESK_HEIGHT_M = 0.75
ANISOTROPY = np.array([1.0, 0.6, 0.3])
"""Per-axis scale of the position noise (depth, width, height)."""


def _rounded(values: np.ndarray, digits: int) -> list[float]:
    return [round(float(x), digits) for x in values]


def generate(
    seed: int,
    *,
    objects: int = 20,
    sessions: int = 10,
    room_m: tuple[float, float] | None = None,
    noise_m: float = 0.05,
    tail_dof: float = 3.0,
    drift: tuple[float, float] = (0.03, 0.3),
    same_cos: float | None = None,
    light: float = 0.3,
    embedding_dim: int = 64,
    label_variants: float = 0.1,
    misaligned: int = 1,
    shift_m: tuple[float, float] = (0.5, 1.5),
    yaw_deg: tuple[float, float] = (0.0, 0.0),
    partial: float = 0.3,
    mobility: float = 1.0,
    move_m: tuple[float, float] = (0.3, 2.5),
    churn: float = 0.05,
) -> SimulationResult:
    """One scene: `objects` drawn from the catalog in a room of `room_m` (default: 5-16 x 4-12 m), observed in
    `sessions` sessions. `noise_m`: the position noise's scale at a zero footprint (Student-t with `tail_dof`
    degrees of freedom); `drift`: healthy sessions' frame error (shift sigma in m, yaw sigma in degrees);
    `same_cos`: the cosine of two observations of one object without lighting (None: about 0.5, a weak
    embedder); `light`: the size of the session's lighting shift; `misaligned` sessions (from the third on) are off
    by a shift drawn from `shift_m` and a yaw from `yaw_deg`, both about the origin; `partial`: the chance that a
    session sees only part of the room; `mobility` scales every label's chance of a move; `churn`: the chance per
    session that an object leaves (and three times it, that it first arrives after session 1)."""
    rng = np.random.default_rng(seed)
    width, depth = room_m or (float(rng.uniform(5, 16)), float(rng.uniform(4, 12)))
    pool = [k for k in CATALOG for _ in range(k.copies)]
    chosen = [pool[int(i)] for i in rng.permutation(len(pool))[: min(objects, len(pool))]]
    chosen += [pool[int(rng.integers(len(pool)))] for _ in range(objects - len(chosen))]
    group_dir = {g: unit(rng.normal(size=embedding_dim)) for g in sorted({k.group for k in CATALOG})}
    label_dir = {k.label: unit(rng.normal(size=embedding_dim)) for k in CATALOG}

    scene_objects: list[SceneObject] = []
    kinds: dict[str, Kind] = {}
    size: dict[str, np.ndarray] = {}
    arrival: dict[str, int] = {}
    for n, kind in enumerate(chosen):
        oid = f"obj{n:02d}"
        own = 0.35 if kind.copies > 1 else 0.7  # copies are one model: they differ only a little
        look = unit(0.5 * group_dir[kind.group] + 0.6 * label_dir[kind.label] + own * rng.normal(size=embedding_dim))
        size[oid] = np.asarray(kind.size_m) * rng.uniform(0.85, 1.15, 3)
        kinds[oid] = kind
        arrival[oid] = 1 if rng.random() > 3 * churn else int(rng.integers(2, sessions + 1))
        volatility = "volatile" if kind.mobility >= 0.3 else "semi-static" if kind.mobility >= 0.1 else "static"
        scene_objects.append(
            SceneObject(oid, kind.label, tuple(_rounded(size[oid], 3)), (0.5, 0.5, 0.5), "box", volatility, tuple(look))  # type: ignore[arg-type]
        )

    def margin(oid: str) -> float:
        return float(max(size[oid][:2])) / 2 + 0.1

    def height(oid: str) -> float:
        return float(size[oid][2]) / 2 + (DESK_HEIGHT_M if kinds[oid].on_desk else 0.0)

    def anywhere(oid: str) -> np.ndarray:
        m = margin(oid)
        return np.array([rng.uniform(m, width - m), rng.uniform(m, depth - m), height(oid)])

    def moved(oid: str, here: np.ndarray) -> np.ndarray:
        m = margin(oid)
        for _ in range(20):
            d, a = rng.uniform(*move_m), rng.uniform(0, 2 * math.pi)
            there = here + np.array([d * math.cos(a), d * math.sin(a), 0.0])
            if m < there[0] < width - m and m < there[1] < depth - m:
                return there
        return here

    looks = {o.id: np.asarray(o.appearance) for o in scene_objects}
    place = {o.id: anywhere(o.id) for o in scene_objects}
    present = {o.id: arrival[o.id] == 1 for o in scene_objects}
    misaligned_at = (
        [int(s) for s in rng.choice(np.arange(3, sessions + 1), size=misaligned, replace=False)] if misaligned else []
    )
    lighting = [light * unit(rng.normal(size=embedding_dim)) for _ in range(sessions)]
    noise_scale = math.sqrt(max(1.0 / same_cos - 1.0, 0.0) / embedding_dim) if same_cos else 0.12

    truths: list[SessionTruth] = []
    docs: list[dict[str, Any]] = []
    observation_of: dict[str, str] = {}
    for t in range(1, sessions + 1):
        if t > 1:
            for o in scene_objects:
                if arrival[o.id] >= t:
                    present[o.id] = present[o.id] or arrival[o.id] == t
                    continue
                if present[o.id]:
                    r = rng.random()
                    if r < churn:
                        present[o.id] = False
                    elif r < churn + min(1.0, kinds[o.id].mobility * mobility):
                        place[o.id] = moved(o.id, place[o.id])
                elif rng.random() < 0.4:  # back, in its old place or somewhere else
                    present[o.id] = True
                    if rng.random() < 0.5:
                        place[o.id] = anywhere(o.id)
        coverage: list[Box6] = []
        if t > 1 and rng.random() < partial:
            cut = float(rng.uniform(0.25, 0.5)) * width
            left = rng.random() < 0.5
            coverage = [
                (cut, -1.0, -1.0, width + 1, depth + 1, 4.0)
                if left
                else (-1.0, -1.0, -1.0, width - cut, depth + 1, 4.0)
            ]
        if t in misaligned_at:
            shift = float(rng.uniform(*shift_m)) if shift_m[1] > 0 else 0.0
            yaw = math.radians(float(rng.uniform(*yaw_deg)) * float(rng.choice([-1, 1]))) if yaw_deg[1] > 0 else 0.0
        elif t > 1:
            shift, yaw = abs(float(rng.normal(0, drift[0]))), math.radians(float(rng.normal(0, drift[1])))
        else:
            shift = yaw = 0.0
        heading = rng.uniform(0, 2 * math.pi)
        offset = np.array([shift * math.cos(heading), shift * math.sin(heading), 0.0])
        rot = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        placements = [Placement(o.id, tuple(_rounded(place[o.id], 4))) for o in scene_objects if present[o.id]]  # type: ignore[arg-type]
        truth = SessionTruth(
            t,
            f"S{t}",
            f"2026-{1 + (t - 1) // 28:02d}-{1 + (t - 1) % 28:02d}T10:00:00Z",
            placements=placements,
            coverage=coverage,
            misalignment=Misalignment(tuple(_rounded(offset, 4)), yaw) if t in misaligned_at else None,  # type: ignore[arg-type]
        )
        truths.append(truth)
        observations = []
        for p in placements:
            where = np.asarray(p.position)
            if coverage and not all(coverage[0][k] <= where[k] <= coverage[0][k + 3] for k in range(3)):
                continue
            oid, kind = p.object_id, kinds[p.object_id]
            scale = noise_m * (1 + 0.6 * float(max(size[oid][:2])))
            centroid = rot @ where + offset + rng.standard_t(tail_dof, 3) * scale * ANISOTROPY
            label = str(rng.choice(kind.variants)) if rng.random() < label_variants else kind.label
            embedding = unit(looks[oid] + lighting[t - 1] + rng.normal(scale=noise_scale, size=embedding_dim))
            extent = size[oid] * rng.uniform(0.8, 1.1, 3)
            obs_id = f"S{t}/{oid}-{int(rng.integers(10**6)):06d}"
            observation_of[obs_id] = oid
            observations.append(
                {
                    "id": obs_id,
                    "label": label,
                    "centroid": _rounded(centroid, 4),
                    "extent": _rounded(extent, 3),
                    "volume": round(float(np.prod(extent)), 4),
                    "embedding": _rounded(embedding, 5),
                    "confidence": round(float(rng.uniform(0.5, 0.99)), 2),
                }
            )
        order = rng.permutation(len(observations))
        doc: dict[str, Any] = {
            "schema": "ltmem.session/v1",
            "environment": ENVIRONMENT,
            "session": {"index": t, "id": truth.id, "recorded_at": truth.recorded_at},
            "observations": [observations[int(k)] for k in order],
        }
        if coverage:
            doc["coverage"] = {"boxes": [list(b) for b in coverage]}
        docs.append(doc)
    scene = Scene(ENVIRONMENT, (round(width, 2), round(depth, 2), 3.0), scene_objects, truths)
    truth_doc = build_ground_truth(scene, observation_of, derive_events(scene), [])
    return SimulationResult(scene, docs, truth_doc, seed)
