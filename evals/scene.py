"""The simulator's ground-truth scene: the contract between the simulator (which writes session
observations directly) and the renderer in `ltmem.evals.render` (which renders the same scene as RGB-D
recordings). Pure data; world frame is metres, z up, floor at z = 0, room spans [0, X] x [0, Y]."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from ..models import Vec3

Box6 = tuple[float, float, float, float, float, float]
Shape = Literal["box", "cylinder", "sphere"]
VolatilityClass = Literal["static", "semi-static", "volatile"]


@dataclass(frozen=True)
class SceneObject:
    id: str
    """Ground-truth object id, stable across sessions (e.g. "obj07")."""
    label: str
    size_m: Vec3
    """Axis-aligned extent (x, y, z) before yaw."""
    color_rgb: Vec3
    """Base colour, each channel in [0, 1]."""
    shape: Shape = "box"
    volatility_class: VolatilityClass = "static"
    appearance: tuple[float, ...] = ()
    """The object's true appearance vector; session files carry it plus appearance noise."""


@dataclass(frozen=True)
class Placement:
    object_id: str
    position: Vec3
    """Centre of the object's bounding box in the world frame."""
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class Misalignment:
    """How a misaligned session's frame is off: world point p is reported as R_z(yaw) p + t."""

    translation_m: Vec3
    yaw_rad: float = 0.0


@dataclass
class SessionTruth:
    index: int
    id: str
    recorded_at: str
    metadata: dict[str, Any] = field(default_factory=dict)
    placements: list[Placement] = field(default_factory=list)
    """Objects physically present in this session."""
    coverage: list[Box6] = field(default_factory=list)
    """World-frame boxes the session observed; empty means everything."""
    misalignment: Misalignment | None = None


@dataclass
class Scene:
    environment: str
    room_size_m: Vec3
    objects: list[SceneObject]
    sessions: list[SessionTruth]

    def object(self, object_id: str) -> SceneObject:
        for obj in self.objects:
            if obj.id == object_id:
                return obj
        raise KeyError(object_id)


@dataclass
class SimulationResult:
    scene: Scene
    sessions: list[dict[str, Any]]
    """One `ltmem.session/v1` document per session, in index order."""
    ground_truth: dict[str, Any]
    """The `ltmem.groundtruth/v1` document."""
    seed: int = 0
