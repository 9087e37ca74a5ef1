"""The evaluation harness behind `ltmem eval`: scenarios x methods -> scores (see README.md, Evaluation).

`evaluate` runs every method on every scenario (ltmem.evals.scoring runs and scores one, pools several) after
tuning the fixed-threshold baselines (ltmem.evals.sweep); `Evaluation` holds the runs and their pooled figures,
which ltmem.evals.report formats as the paper's tables. The scoring names stay importable from here.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..errors import InputError
from .scoring import (
    EXTRA_METHODS,
    METHODS,
    PAPER,
    QA_METHODS,
    QA_TYPE_ORDER,
    SCRIPTED,
    MethodRun,
    Scenario,
    load_scenario,
    method_config,
    pooled,
    pooled_by_type,
    run_method,
)
from .sweep import THRESHOLDS_M, TUNING_SEEDS, Sweep, sweep_all

__all__ = [
    "EXTRA_METHODS",
    "LABELS",
    "METHODS",
    "PAPER",
    "QA_METHODS",
    "QA_TYPE_ORDER",
    "SCRIPTED",
    "Evaluation",
    "MethodRun",
    "Progress",
    "Scenario",
    "evaluate",
    "load_scenario",
    "method_config",
    "pooled",
    "pooled_by_type",
    "run_method",
]

log = logging.getLogger(__name__)

Progress = Callable[[Iterable[Any]], Iterable[Any]]

LABELS = {
    "full": "LT-Mem (full)",
    "full+llm": f"LT-Mem + LLM judge: {SCRIPTED}",
    "geometric": "Geometric only",
    "no-reid": "w/o Re-ID",
    "no-volatility": "w/o Volatility",
    "no-multi-hypothesis": "w/o Multi-hypothesis",
}
"""How tables name each method."""


@dataclass
class Evaluation:
    scenarios: list[Scenario]
    methods: list[str]
    runs: list[MethodRun]
    llm_base_url: str | None = None
    """The endpoint `full+llm` judged with; None: the scripted endpoint (SCRIPTED)."""
    sweeps: dict[tuple[str, str], Sweep] = field(default_factory=dict)
    """Per (method, scenario kind): the threshold sweep whose best setting the method ran at."""

    def llm_row(self) -> dict[str, Any]:
        """What the `full+llm` row measures and how its tokens were counted."""
        from ..tools.tokens import TOKENIZER

        if self.llm_base_url is None:
            return {
                "label": SCRIPTED,
                "endpoint": "scripted",
                "tokens_counted_by": TOKENIZER,
                "compared_with_paper": False,
            }
        return {
            "label": f"LLM judge at {self.llm_base_url}",
            "endpoint": self.llm_base_url,
            "tokens_counted_by": "the endpoint's own usage figures",
            "compared_with_paper": False,
        }

    def label(self, method: str, kind: str = "instance") -> str:
        if method == "full+llm":
            return f"LT-Mem + LLM judge: {self.llm_row()['label']}"
        tuned = self.sweeps.get((method, kind))
        return LABELS[method] if tuned is None else f"{LABELS[method]} at {tuned.best_m:g} m (best of sweep)"

    def runs_of(self, method: str) -> list[MethodRun]:
        return [r for r in self.runs if r.method == method]

    def instance_scenarios(self) -> set[str]:
        return {s.name for s in self.scenarios if s.kind == "instance"}

    def figures(self, kind: str = "instance") -> dict[str, dict[str, Any]]:
        """Pooled figures per method over the scenarios of one kind (`instance` for the main and ablation
        tables, `statistics` for parking); methods with no such scenario are left out."""
        names = {s.name for s in self.scenarios if s.kind == kind}
        out = {}
        for m in self.methods:
            runs = [r for r in self.runs_of(m) if r.scenario in names]
            if runs:
                out[m] = pooled(runs)
                if kind == "statistics":
                    by_name = {s.name: s for s in self.scenarios}
                    errors = [e for r in runs if (e := r.occupancy_error(by_name[r.scenario])) is not None]
                    out[m]["occupancy_error"] = sum(errors) / len(errors) if errors else None
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "scenarios": [
                {
                    "name": s.name,
                    "path": str(s.path),
                    "environment": s.environment,
                    "sessions": len(s.session_paths),
                    "events": len(s.ground_truth["events"]),
                    "questions": len(s.ground_truth.get("qa", [])),
                    "kind": s.kind,
                    "results": {
                        r.method: {**r.summary(), "occupancy_error": r.occupancy_error(s)}
                        for r in self.runs
                        if r.scenario == s.name
                    },
                }
                for s in self.scenarios
            ],
            "methods": self._with_llm_row(self.figures("instance")),
            "statistics": self._with_llm_row(self.figures("statistics")),
            "paper": {m: dict(zip(("event_f1", "qa_event", "qa_freq"), v, strict=True)) for m, v in PAPER.items()},
            "sweeps": [sw.to_json() for sw in self.sweeps.values()],
        }

    def _with_llm_row(self, figures: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        if "full+llm" in figures:
            figures["full+llm"] = {**self.llm_row(), **figures["full+llm"]}
        return figures


def _unique_names(scenarios: list[Scenario]) -> list[Scenario]:
    seen: dict[str, int] = {}
    out = []
    for s in scenarios:
        n = seen.get(s.name, 0)
        seen[s.name] = n + 1
        out.append(s if n == 0 else replace(s, name=f"{s.name}-{n + 1}"))
    return out


def evaluate(
    scenario_dirs: Sequence[str | Path],
    methods: Sequence[str] = METHODS,
    workdir: Path | None = None,
    *,
    progress: Progress | None = None,
    use_chroma: bool = True,
    llm_base_url: str | None = None,
    keep: bool = False,
    questions: bool = True,
    tune: bool = True,
    tuning_seeds: Sequence[int] = TUNING_SEEDS,
    thresholds_m: Sequence[float] = THRESHOLDS_M,
) -> Evaluation:
    """Every method on every scenario; memories go to `workdir/<scenario>/<method>-*` (a temporary folder when
    None, removed afterwards unless `keep`); `questions=False` skips question answering (QA figures None).
    With `tune`, each fixed-threshold method first sweeps its threshold on tuning scenes simulated from
    `tuning_seeds` (never the reported scenarios) and runs at its best setting (ltmem.evals.sweep)."""
    import tempfile

    for m in methods:
        if m not in METHODS:
            raise InputError(f"unknown method {m!r}; methods: {', '.join(METHODS)}", field="--method")
    scenarios = _unique_names([load_scenario(d) for d in scenario_dirs])
    tmp = None
    if workdir is None:
        tmp = tempfile.mkdtemp(prefix="ltmem-eval-")
        workdir = Path(tmp)
    warm = questions and any(m in QA_METHODS for m in methods)
    runs: list[MethodRun] = []
    kinds = [s.kind for s in scenarios]
    sweeps = sweep_all(methods, kinds, seeds=tuning_seeds, thresholds_m=thresholds_m) if tune else {}
    jobs = [(s, m) for s in scenarios for m in methods]
    try:
        steps: Iterable[tuple[Scenario, str]] = progress(jobs) if progress else jobs
        warmed: set[str] = set()
        for scenario, method in steps:
            if warm and scenario.name not in warmed:
                # Untimed: loads the models and fills the text-embedding cache with this scenario's
                # questions, so that no method's wall time carries one-time costs.
                run_method(scenario, "full", workdir / "warm-up", use_chroma=use_chroma)
                warmed.add(scenario.name)
            mem = workdir / scenario.name
            tuned = sweeps.get((method, scenario.kind))
            runs.append(
                run_method(
                    scenario,
                    method,
                    mem,
                    llm_base_url=llm_base_url,
                    use_chroma=use_chroma,
                    questions=questions,
                    threshold_m=None if tuned is None else tuned.best_m,
                )
            )
    finally:
        if tmp is not None and not keep:
            shutil.rmtree(tmp, ignore_errors=True)
    return Evaluation(scenarios, list(methods), runs, llm_base_url, sweeps)
