"""Fixed-threshold baselines at their best setting: each threshold is swept on tuning scenes that are not the
reported ones, and the reported run uses the best (a baseline we beat only because it was left untuned proves
nothing).

Swept: the geometric baseline's change threshold and the `no-volatility` ablation's fixed motion threshold. The
tuning scenes are simulated here, of the same kinds as the reported scenarios (lab: instance tracking; parking:
occupancy statistics), from seeds the reported simulated scenarios do not use.
"""

from __future__ import annotations

import logging
import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

SWEPT = ("geometric", "no-volatility")
"""Methods with one fixed distance threshold."""
THRESHOLDS_M = tuple(round(0.3 + 0.1 * i, 1) for i in range(13))
"""The sweep: 0.3 to 1.5 m in steps of 0.1 m."""
TUNING_SEEDS = (901, 902, 903)
"""Seeds of the tuning scenes (the README's reported runs use seeds 1-10)."""


@dataclass(frozen=True)
class Sweep:
    method: str
    kind: str
    """Scenario kind the threshold was tuned on (instance or statistics)."""
    tuning: tuple[str, ...]
    """Names of the tuning scenes."""
    thresholds_m: tuple[float, ...]
    event_f1: tuple[float, ...]
    """Pooled Event F1 over the tuning scenes, per threshold."""

    @property
    def best_m(self) -> float:
        """The threshold with the highest tuning F1; a tie goes to the smaller threshold (the first found)."""
        best = max(self.event_f1)
        return self.thresholds_m[self.event_f1.index(best)]

    def to_json(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "kind": self.kind,
            "tuning_scenarios": list(self.tuning),
            "thresholds_m": list(self.thresholds_m),
            "event_f1": [round(f, 4) for f in self.event_f1],
            "best_m": self.best_m,
        }


def tuning_scenarios(kind: str, workdir: Path, seeds: Sequence[int] = TUNING_SEEDS) -> list[Any]:
    """Simulate the tuning scenes of one kind into `workdir` (lab scenes for `instance`, parking for `statistics`)."""
    from .scoring import load_scenario
    from .simulate import simulate, write_simulation

    scene = "lab" if kind == "instance" else "parking"
    out = []
    for seed in seeds:
        path = workdir / f"tune-{scene}-seed{seed:03d}"
        write_simulation(simulate(seed, scene=scene), path)
        out.append(load_scenario(path))
    return out


def sweep(
    method: str,
    scenarios: Sequence[Any],
    workdir: Path,
    thresholds_m: Sequence[float] = THRESHOLDS_M,
    *,
    use_chroma: bool = False,
) -> Sweep:
    """Run `method` at every threshold on the tuning `scenarios` and pool its Event F1 per threshold."""
    from tqdm import tqdm

    from .scoring import pooled, run_method

    f1 = []
    # a bar on a terminal only (disable=None): the sweep is the longest part of a default `ltmem eval`
    for threshold in tqdm(thresholds_m, desc=f"tune {method}", unit="threshold", leave=False, disable=None):
        runs = [
            run_method(s, method, workdir, use_chroma=use_chroma, questions=False, threshold_m=threshold)
            for s in scenarios
        ]
        value = pooled(runs)["event_f1"]
        f1.append(0.0 if value is None or math.isnan(value) else float(value))
    kind = scenarios[0].kind if scenarios else "instance"
    return Sweep(method, kind, tuple(s.name for s in scenarios), tuple(thresholds_m), tuple(f1))


def sweep_all(
    methods: Sequence[str],
    kinds: Sequence[str],
    *,
    seeds: Sequence[int] = TUNING_SEEDS,
    thresholds_m: Sequence[float] = THRESHOLDS_M,
    workdir: Path | None = None,
) -> dict[tuple[str, str], Sweep]:
    """Per (method, scenario kind): the sweep of each swept method among `methods`."""
    wanted = [m for m in methods if m in SWEPT]
    if not wanted:
        return {}
    log.info("tuning %s: %d thresholds on %d scenes per kind", ", ".join(wanted), len(thresholds_m), len(seeds))
    with tempfile.TemporaryDirectory(prefix="ltmem-sweep-", dir=workdir) as tmp:
        root = Path(tmp)
        out = {}
        for kind in dict.fromkeys(kinds):
            scenes = tuning_scenarios(kind, root / kind, seeds)
            for m in wanted:
                out[(m, kind)] = sweep(m, scenes, root / kind / m, thresholds_m)
        return out
