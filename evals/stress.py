"""The robustness suite behind `ltmem eval --stress`: the simulator's stress options, family by family.

For every family and level (`FAMILIES`) and every seed, the lab scene is simulated with the level's options and
three methods are scored on it with the evaluation's own scoring (`scoring.run_method`, `metrics`):

- `full`: the reasoning layer with its defaults;
- `no-appearance`: `full` on the same sessions with every `embedding` and `image` field removed;
- `naive`: the label-only nearest-neighbour tracker of `ltmem.evals.baselines`.

Memories use exact retrieval (no Chroma index, `use_chroma=False`) and answer no questions, for speed. Figures
per level are pooled over its seeds as `scoring.pooled` pools them (event counts summed before the ratios). The
integrity check is scored on `full`'s export (and on `no-appearance`'s, in the JSON): a misaligned session is
caught when its export session is `held`; a healthy session held is a held session that is not misaligned.

Appearance and label levels of one seed share the same scene: their draws come from random streams of their
own (see `ltmem.evals.variations`), so a column compares like with like.
"""

from __future__ import annotations

import json
import re
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ..errors import InputError
from . import scoring
from .independent import generate
from .scoring import MethodRun, Scenario
from .simulate import simulate, write_simulation

STRESS_METHODS = ("full", "no-appearance", "naive")
"""The three methods of every row, in column order."""
APPEARANCE_FIELDS = ("embedding", "image")
"""Observation fields that `no-appearance` removes."""
DEFAULT_SEEDS = 5


@dataclass(frozen=True)
class Level:
    name: str
    options: dict[str, Any]
    """Keyword arguments of `ltmem.evals.simulate.simulate` (of `ltmem.evals.independent.generate` for the
    independent generator)."""
    quick: bool = False
    """Part of `--quick`."""
    generator: Literal["lab", "independent"] = "lab"
    """The lab simulator, or the scene generator written apart from it."""


@dataclass(frozen=True)
class Family:
    name: str
    description: str
    levels: tuple[Level, ...]


def _levels(key: str, values: Iterable[Any], names: Iterable[str], quick: Iterable[Any]) -> tuple[Level, ...]:
    """One level per value of one simulate option; those in `quick` are part of `--quick`."""
    keep = set(quick)
    return tuple(Level(n, {key: v}, v in keep) for v, n in zip(values, names, strict=True))


def _independent(*levels: tuple[str, dict[str, Any], bool]) -> tuple[Level, ...]:
    """Levels of the independent generator: (name, options of `ltmem.evals.independent.generate`, quick)."""
    return tuple(Level(name, options, quick, "independent") for name, options, quick in levels)


FAMILIES: tuple[Family, ...] = (
    Family("default", "the simulator's default difficulty", (Level("default", {}, True),)),
    Family(
        "appearance",
        "appearance noise: the same object's cosine across sessions",
        _levels("appearance_cos", (0.95, 0.8, 0.65, 0.5), ("cos 0.95", "cos 0.80", "cos 0.65", "cos 0.50"), (0.5,)),
    ),
    Family(
        "clip-like",
        "a CLIP-like embedder: every vector in a narrow cone, appearance nearly uninformative",
        (
            Level("dim 32", {"embedder": "clip-like"}, True),
            Level("dim 512", {"embedder": "clip-like", "embedding_dim": 512}),
        ),
    ),
    Family(
        "labels",
        "open-vocabulary label variants (synonyms, plurals, case, spacing) per observation",
        _levels("label_variants", (0.0, 0.05, 0.1, 0.2), ("0%", "5%", "10%", "20%"), (0.2,)),
    ),
    Family(
        "shift",
        "one misaligned session, shifted horizontally",
        _levels("misalign_shift_m", (0.3, 0.5, 1.5, 3.0), ("0.3 m", "0.5 m", "1.5 m", "3 m"), (1.5,)),
    ),
    Family(
        "yaw",
        "one misaligned session, rotated about the room's centre (no shift)",
        _levels("misalign_yaw_deg", (2.0, 3.0, 6.0, 15.0), ("2 deg", "3 deg", "6 deg", "15 deg"), (6.0,)),
    ),
    Family(
        "gross",
        "one session registered far off: a quarter turn, or the wrong way round",
        _levels("misalign_yaw_deg", (90.0, 180.0), ("90 deg", "180 deg"), (180.0,)),
    ),
    Family(
        "y up",
        "the same scenes written in a y-up frame (vision tools, the authors' labs): a yaw error turns about y",
        (
            Level("yaw 3 deg", {"up_axis": "y", "misalign_yaw_deg": 3.0}),
            Level("yaw 6 deg", {"up_axis": "y", "misalign_yaw_deg": 6.0}, True),
        ),
    ),
    Family(
        "two misaligned",
        "two misaligned sessions in one run",
        (
            Level("1.5 m x2", {"misaligned": 2, "misalign_shift_m": 1.5}, True),
            Level("6 deg x2", {"misaligned": 2, "misalign_yaw_deg": 6.0}),
        ),
    ),
    Family(
        "moves",
        "move distances near the motion tolerance (default band 0.5-1.0 m)",
        (
            Level("0.3-0.5 m", {"move_range_m": (0.3, 0.5)}),
            Level("0.5-1.0 m", {"move_range_m": (0.5, 1.0)}, True),
            Level("1.0-1.5 m", {"move_range_m": (1.0, 1.5)}),
        ),
    ),
    Family(
        "unobserved",
        "changes the robot could not see: in an unobserved region, or inside a misaligned session",
        (
            Level("hidden", {"unobserved_changes": True, "occlusion": 2.0}, True),
            Level("in misaligned", {"change_in_misaligned": True}),
        ),
    ),
    Family(
        "twins",
        "twins whose volatilities differ: one static, one volatile",
        (
            Level("1 pair", {"twins_mixed": True}, True),
            Level("2 pairs", {"twins_mixed": True, "twins": 2}),
        ),
    ),
    Family(
        "scale",
        "fewer or more objects than the default 12: fewer anchors for the integrity check, more look-alikes",
        (Level("6 objects", {"objects": 6}, True), Level("30 objects", {"objects": 30})),
    ),
    Family(
        "noise",
        "every observation's position and appearance noise, halved or doubled",
        (Level("noise 0.5", {"noise": 0.5}), Level("noise 2", {"noise": 2.0}, True)),
    ),
    Family(
        "combined",
        "several stresses in one run: each family alone is gentler than real data",
        (
            Level("occl 2 + yaw 3 deg", {"occlusion": 2.0, "misalign_yaw_deg": 3.0}, True),
            Level("noise 2 + labels 20%", {"noise": 2.0, "label_variants": 0.2}),
            Level("3 misaligned", {"misaligned": 3}),
            Level("20 obj + clip + labels 10%", {"objects": 20, "embedder": "clip-like", "label_variants": 0.1}),
        ),
    ),
    Family(
        "independent",
        "scenes from a generator written apart from the simulator: other catalog (six chairs, three mugs ...), "
        "heavy-tailed noise, SLAM drift, session lighting",
        _independent(
            ("default", {}, True),
            ("chairs on the move", {"objects": 24, "mobility": 1.5, "move_m": (0.3, 1.2)}, False),
            ("heavy tails", {"tail_dof": 2.0, "noise_m": 0.08}, False),
            ("labels 25%", {"label_variants": 0.25}, False),
        ),
    ),
    Family(
        "independent frames",
        "the independent generator's misalignment about the map's corner, long runs, objects coming and going",
        _independent(
            ("yaw 3-5 deg x2", {"misaligned": 2, "shift_m": (0.0, 0.0), "yaw_deg": (3.0, 5.0)}, True),
            ("shift 0.5-0.7 m x2", {"misaligned": 2, "shift_m": (0.5, 0.7)}, False),
            ("20 sessions", {"sessions": 20, "objects": 15}, False),
            ("churn", {"churn": 0.15, "sessions": 14}, False),
        ),
    ),
)


@dataclass
class LevelResult:
    family: str
    level: str
    options: dict[str, Any]
    seeds: list[int]
    generator: str = "lab"
    runs: dict[str, list[MethodRun]] = field(default_factory=dict)
    """Per method: one run per seed."""
    integrity: dict[str, dict[str, int]] = field(default_factory=dict)
    """Per memory method: misaligned, caught, healthy, healthy_held (sessions, over the seeds)."""
    events: int = 0
    """True events over the seeds."""

    def f1(self, method: str) -> float:
        return float(scoring.pooled(self.runs[method])["event_f1"])

    def to_json(self) -> dict[str, Any]:
        return {
            "family": self.family,
            "level": self.level,
            "generator": self.generator,
            "options": self.options,
            "seeds": self.seeds,
            "events": self.events,
            "methods": {
                m: {
                    **{k: v for k, v in scoring.pooled(runs).items() if not k.startswith("qa_") and k != "tokens"},
                    "per_seed_f1": [r.events.f1 for r in runs],
                }
                for m, runs in self.runs.items()
            },
            "integrity": self.integrity,
        }


@dataclass
class StressReport:
    seeds: list[int]
    quick: bool
    results: list[LevelResult]
    seconds: float

    def to_json(self) -> dict[str, Any]:
        return {
            "suite": "ltmem.stress/v1",
            "seeds": self.seeds,
            "quick": self.quick,
            "retrieval": "exact (no Chroma index)",
            "methods": list(STRESS_METHODS),
            "seconds": round(self.seconds, 1),
            "levels": [r.to_json() for r in self.results],
        }


Progress = Callable[[list[tuple[Family, Level, int]]], Iterable[tuple[Family, Level, int]]]


def selected_levels(quick: bool = False, families: Iterable[str] | None = None) -> list[tuple[Family, Level]]:
    """The (family, level) pairs to run: every level, or the quick ones; of every family, or of those named."""
    names = {f.name for f in FAMILIES}
    wanted = set(names if families is None else families)
    if wanted - names:
        raise InputError(
            f"unknown stress famil{'ies' if len(wanted - names) > 1 else 'y'} {', '.join(sorted(wanted - names))}; "
            f"families: {', '.join(f.name for f in FAMILIES)}",
            field="--family",
        )
    return [(f, lv) for f in FAMILIES if f.name in wanted for lv in f.levels if lv.quick or not quick]


def strip_appearance(document: dict[str, Any]) -> dict[str, Any]:
    """A session document without any observation's `embedding` or `image` field."""
    observations = [{k: v for k, v in o.items() if k not in APPEARANCE_FIELDS} for o in document["observations"]]
    return {**document, "observations": observations}


def _write_plain(folder: Path, plain: Path) -> None:
    """Copy a scenario folder with appearance removed from every session file."""
    (plain / "sessions").mkdir(parents=True, exist_ok=True)
    for path in sorted((folder / "sessions").glob("*.json")):
        doc = strip_appearance(json.loads(path.read_text(encoding="utf-8")))
        (plain / "sessions" / path.name).write_text(json.dumps(doc, separators=(",", ":")) + "\n", encoding="utf-8")
    shutil.copyfile(folder / "ground_truth.json", plain / "ground_truth.json")


def integrity(export: dict[str, Any], ground_truth: dict[str, Any]) -> dict[str, int]:
    """Misaligned sessions and how many were held; healthy sessions and how many were held."""
    env = ground_truth["environment"]
    held = {s["index"] for s in export.get("sessions", []) if s.get("environment", env) == env and s["held"]}
    misaligned = set(ground_truth["misaligned_sessions"])
    healthy = set(range(1, int(ground_truth["sessions"]) + 1)) - misaligned
    return {
        "misaligned": len(misaligned),
        "caught": len(held & misaligned),
        "healthy": len(healthy),
        "healthy_held": len(held & healthy),
    }


def _add(total: dict[str, int], part: dict[str, int]) -> dict[str, int]:
    return {k: total.get(k, 0) + v for k, v in part.items()}


def _seed_span(seeds: Sequence[int]) -> str:
    """A run of consecutive seeds as "6-25", else the list."""
    if list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    return ", ".join(map(str, seeds))


def run_stress(
    seeds: int | Sequence[int] = DEFAULT_SEEDS,
    *,
    quick: bool = False,
    families: Iterable[str] | None = None,
    workdir: Path | None = None,
    progress: Progress | None = None,
) -> StressReport:
    """Every level of every family (or of `families`) over seeds 1..`seeds`, or the seeds listed (`quick`: the
    first seed, the quick levels); scenario folders and memories go to `workdir` (a temporary folder, removed,
    when None)."""
    started = time.perf_counter()
    seed_list = list(range(1, seeds + 1)) if isinstance(seeds, int) else list(dict.fromkeys(seeds))
    seed_list = seed_list[:1] if quick else seed_list
    levels = selected_levels(quick, families)
    results = {
        (f.name, lv.name): LevelResult(f.name, lv.name, dict(lv.options), seed_list, lv.generator) for f, lv in levels
    }
    jobs = [(f, lv, seed) for f, lv in levels for seed in seed_list]
    tmp = tempfile.mkdtemp(prefix="ltmem-stress-") if workdir is None else None
    root = Path(tmp) if tmp is not None else Path(str(workdir))
    try:
        for family, level, seed in progress(jobs) if progress else jobs:
            result = results[(family.name, level.name)]
            folder = root / re.sub(r"[^a-z0-9.]+", "-", f"{family.name}-{level.name}-seed{seed}".lower())
            scene = (
                generate(seed, **level.options) if level.generator == "independent" else simulate(seed, **level.options)
            )
            write_simulation(scene, folder)
            _write_plain(folder, folder.with_name(folder.name + "-plain"))
            scenario = scoring.load_scenario(folder)
            plain = scoring.load_scenario(folder.with_name(folder.name + "-plain"))
            result.events += len(scenario.ground_truth["events"])
            for method in STRESS_METHODS:
                run = _run(method, scenario, plain, root / "memories")
                result.runs.setdefault(method, []).append(run)
                if method != "naive":
                    part = integrity(run.export, scenario.ground_truth)
                    result.integrity[method] = _add(result.integrity.get(method, {}), part)
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    return StressReport(seed_list, quick, list(results.values()), time.perf_counter() - started)


def _run(method: str, scenario: Scenario, plain: Scenario, memories: Path) -> MethodRun:
    if method == "no-appearance":
        run = scoring.run_method(plain, "full", memories, use_chroma=False, questions=False)
        run.method = method
        return run
    return scoring.run_method(scenario, method, memories, use_chroma=False, questions=False)


# -- reporting ---------------------------------------------------------------------------------------------------

HEADERS = [
    "Family",
    "Level",
    "Events",
    "full",
    "no-appearance",
    "naive",
    "Tracks/object",
    "Misaligned caught",
    "Healthy held",
    "(no-appearance)",
]


def _ratio(a: int, b: int) -> str:
    return f"{a}/{b}" if b else "--"


def table_rows(report: StressReport) -> list[list[str]]:
    rows = []
    for r in report.results:
        check, plain = r.integrity.get("full", {}), r.integrity.get("no-appearance", {})
        rows.append(
            [
                r.family,
                r.level,
                str(r.events),
                *(f"{r.f1(m):.3f}" for m in STRESS_METHODS),
                f"{scoring.pooled(r.runs['full'])['fragmentation']:.2f}",
                _ratio(check.get("caught", 0), check.get("misaligned", 0)),
                _ratio(check.get("healthy_held", 0), check.get("healthy", 0)),
                f"{_ratio(plain.get('caught', 0), plain.get('misaligned', 0))}, "
                f"{_ratio(plain.get('healthy_held', 0), plain.get('healthy', 0))}",
            ]
        )
    return rows


def format_table(report: StressReport) -> str:
    rows = table_rows(report)
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(HEADERS)]

    def line(cells: list[str]) -> str:
        pairs = enumerate(zip(cells, widths, strict=True))
        return "  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in pairs)

    seeds = report.seeds
    head = (
        f"Robustness suite: event F1 per method, {len(seeds)} seed{'s' if len(seeds) != 1 else ''} per level "
        f"({_seed_span(seeds)}), exact retrieval (no Chroma), {report.seconds:.0f} s"
    )
    note = (
        "Tracks/object: tracks of `full` per true object (1.00: no fragmentation). Misaligned caught / healthy "
        "held: sessions\nof `full` held by the integrity check (misaligned ones / the others); (no-appearance): "
        "the same two for `full` with\nappearance removed."
    )
    return "\n".join([head, "", line(HEADERS), "  ".join("-" * w for w in widths), *map(line, rows), "", note])
