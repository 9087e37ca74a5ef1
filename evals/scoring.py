"""Scoring one method on one scenario (ltmem.evals.harness runs them all, ltmem.evals.report prints the tables).

A scenario is a folder with `sessions/*.json` (`ltmem.session/v1`) and `ground_truth.json`
(`ltmem.groundtruth/v1`). Every method builds a fresh memory per scenario in a work folder and is scored with
`ltmem.evals.metrics`: Event F1 / precision / recall, QA-Event, QA-Freq (plus QA-Live, QA-More and QA-Stats), identity
purity and fragmentation, LLM tokens and wall seconds. Figures over several scenarios are pooled: event counts
(true positives, predicted, actual) and question counts are summed before the ratios are taken.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..config import DEFAULT_CONFIG, Config
from ..errors import InputError, LtMemError
from . import metrics
from .metrics import EventScore, QaScore

log = logging.getLogger(__name__)

METHODS = ("full", "geometric", "no-reid", "no-volatility", "no-multi-hypothesis", "full+llm")
"""Every method, in the order tables list them."""
EXTRA_METHODS = ("naive",)
"""Methods `run_method` also runs that `ltmem eval` does not list: the robustness suite's naive tracker."""

PAPER: dict[str, tuple[float | None, float | None, float | None]] = {
    "full": (0.910, 0.820, 0.600),
    "geometric": (0.630, None, None),
    "no-reid": (0.140, 0.120, 0.070),
    "no-volatility": (0.615, 0.640, 0.130),
}
"""The paper's Event F1, QA-Event, QA-Freq (Tables main and ablation; Lab-S and Lab-L combined, Gemini 2.5 Pro).
`full+llm` is not compared with them: its default endpoint is the deterministic judge behind HTTP (SCRIPTED)."""

SCRIPTED = "scripted endpoint (plumbing check)"
"""What the `full+llm` row is without `--llm-base-url`: the scripted endpoint decides by the reasoning layer's own
rules (the deterministic judge, plus the hard rule's appearance condition; ltmem.evals.llm_endpoint), so it is
close to `full`, not a model's judgement, and measures the plumbing and the token count."""

QA_METHODS = frozenset({"full", "no-reid", "no-volatility", "no-multi-hypothesis", "full+llm"})
"""Methods whose memory answers questions; the geometric baseline keeps no event log (N/A)."""


def method_config(method: str, base: Config = DEFAULT_CONFIG) -> Config:
    """The reasoning-layer configuration of a memory-based method."""
    if method in ("full", "full+llm"):
        return base
    if method == "no-reid":
        return replace(base, use_reid=False)
    if method == "no-volatility":
        return replace(base, use_volatility=False)
    if method == "no-multi-hypothesis":
        return replace(base, use_multi_hypothesis=False)
    raise InputError(f"method {method!r} has no reasoning-layer configuration", field="--method")


@dataclass(frozen=True)
class Scenario:
    name: str
    path: Path
    session_paths: tuple[Path, ...]
    ground_truth: dict[str, Any]

    @property
    def environment(self) -> str:
        return str(self.ground_truth["environment"])

    @property
    def kind(self) -> str:
        """`statistics` when every question is a spatial-statistics one (the parking scene: many look-alike
        cars, scored by per-session counts, as in the paper's Parking Lot), else `instance` (history tracking)."""
        qa = self.ground_truth.get("qa") or []
        if qa and all(q["type"] in metrics.QA_STATS_TYPES for q in qa):
            return "statistics"
        return "instance"


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario folder; InputError names what is missing."""
    root = Path(path)
    gt_path = root / "ground_truth.json"
    if not gt_path.is_file():
        raise InputError(f"{root}: no ground_truth.json (a scenario holds sessions/*.json and ground_truth.json)")
    sessions = tuple(sorted((root / "sessions").glob("*.json")))
    if not sessions:
        raise InputError(f"{root}: no session files in {root / 'sessions'}")
    try:
        truth = json.loads(gt_path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise InputError(f"{gt_path}: not JSON ({exc})", file=str(gt_path)) from None
    for key in ("environment", "observations", "events"):
        if key not in truth:
            raise InputError(f"{gt_path}: missing field {key!r}", file=str(gt_path), field=key)
    return Scenario(root.name, root, sessions, truth)


@dataclass
class MethodRun:
    """One method on one scenario."""

    scenario: str
    method: str
    events: EventScore
    identity: dict[str, float]
    qa: dict[str, QaScore] | None
    """None where the method answers no questions (geometric)."""
    tokens: int
    seconds: float
    answers: dict[str, Any] = field(default_factory=dict)
    """Per QA item id: the structured answer (None: no answer or an error)."""
    qa_by_type: dict[str, QaScore] = field(default_factory=dict)
    """Per query type asked: correct / asked (empty where the method answers no questions)."""
    export: dict[str, Any] = field(default_factory=dict, repr=False)
    volatility: dict[str, list[tuple[int, float]]] = field(default_factory=dict, repr=False)
    """Per track: (session, V after it); session 0 is the prior where the store records it."""
    label_counts: dict[int, dict[str, int]] = field(default_factory=dict, repr=False)
    """Per session: observations per label (Meta memory)."""

    def occupancy_error(self, scenario: Scenario) -> float | None:
        """Mean absolute difference between the memory's observations per session and the true number of
        objects the session observed (ground truth `session_info[].observed`); None for the geometric baseline."""
        info = scenario.ground_truth.get("session_info") or []
        if not info or not self.label_counts:
            return None
        diffs = [abs(sum(self.label_counts.get(i["index"], {}).values()) - i["observed"]) for i in info]
        return sum(diffs) / len(diffs)

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "scenario": self.scenario,
            "method": self.method,
            "event_f1": self.events.f1,
            "precision": self.events.precision,
            "recall": self.events.recall,
            **{k: (None if self.qa is None else self.qa[k].accuracy) for k in metrics.QA_CATEGORIES},
            "purity": self.identity["purity"],
            "fragmentation": self.identity["fragmentation"],
            "qa_by_type": {t: s.accuracy for t, s in sorted(self.qa_by_type.items())} if self.qa is not None else None,
            "tokens": self.tokens,
            "seconds": round(self.seconds, 3),
        }
        return out


def _answer_questions(store: Any, items: list[dict[str, Any]], environment: str) -> tuple[dict[str, Any], int]:
    from ..tools.ask import ask
    from ..tools.memory import Memory

    memory = Memory(store)
    answers: dict[str, Any] = {}
    tokens = 0
    for item in items:
        if metrics.qa_category(item["type"]) is None:
            continue
        try:
            result = ask(memory, item["question"], environment=environment)
        except LtMemError as exc:
            log.debug("%s: %s", item["id"], exc)
            answers[item["id"]] = None
            continue
        answers[item["id"]] = metrics.scored_answer(result)
        tokens += result.tokens.prompt + result.tokens.completion
    return answers, tokens


def run_method(
    scenario: Scenario,
    method: str,
    workdir: Path,
    *,
    llm_base_url: str | None = None,
    use_chroma: bool = True,
    questions: bool = True,
    threshold_m: float | None = None,
) -> MethodRun:
    """Build a fresh memory for one method in a new folder inside `workdir` and score it. (A new folder each
    time: Chroma caches its client per path within a process, so a deleted and recreated path breaks it.)
    `threshold_m`: the fixed distance threshold of `geometric` or `no-volatility` (ltmem.evals.sweep)."""
    if method not in METHODS + EXTRA_METHODS:
        raise InputError(f"unknown method {method!r}; methods: {', '.join(METHODS)}", field="--method")
    started = time.perf_counter()
    truth = scenario.ground_truth
    if method in ("geometric", "naive"):
        from .baselines import geometric_export, naive_export

        docs = [json.loads(p.read_text(encoding="utf-8")) for p in scenario.session_paths]
        if method == "geometric":
            export = geometric_export(docs) if threshold_m is None else geometric_export(docs, threshold_m)
        else:
            export = naive_export(docs)
        return MethodRun(
            scenario.name,
            method,
            metrics.event_score(export, truth),
            metrics.identity_scores(export, truth),
            None,
            0,
            time.perf_counter() - started,
            export=export,
        )

    import tempfile

    from ..commands.shipped import Ingestor
    from ..ingestion.ingestor import load_all
    from ..store.sqlite import SqliteStore

    workdir.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix=method.replace("+", "-") + "-", dir=workdir))
    judge = None
    with ExitStack() as stack:
        if method == "full+llm":
            from ..llm.client import LlmClient, LlmConfig
            from ..llm.judge import LlmJudge

            if llm_base_url is None:
                from .llm_endpoint import ScriptedJudgeEndpoint

                llm_base_url = stack.enter_context(ScriptedJudgeEndpoint()).base_url
            client = stack.enter_context(LlmClient(LlmConfig(base_url=llm_base_url, model="scripted")))
            judge = LlmJudge(client)
        index = None
        if use_chroma:
            from ..store.vectors import ChromaIndex

            index = ChromaIndex(workdir)
        store = stack.enter_context(SqliteStore(workdir))
        config = method_config(method)
        if threshold_m is not None and method == "no-volatility":
            config = replace(config, fixed_motion_threshold_m=threshold_m)
        ingestor = Ingestor(store, index=index, config=config, judge=judge)
        summaries = ingestor.ingest(load_all(scenario.session_paths))
        tokens = sum(s.tokens for s in summaries)
        export = store.export(scenario.environment).model_dump(mode="json")
        volatility = store.volatility_history(scenario.environment)
        label_counts = store.label_counts(scenario.environment)
        answers: dict[str, Any] = {}
        qa = None
        by_type: dict[str, QaScore] = {}
        if questions and method in QA_METHODS:
            items = list(truth.get("qa", []))
            answers, qa_tokens = _answer_questions(store, items, scenario.environment)
            tokens += qa_tokens
            qa = metrics.qa_scores(items, answers)
            by_type = metrics.qa_scores_by_type(items, answers)
    return MethodRun(
        scenario.name,
        method,
        metrics.event_score(export, truth),
        metrics.identity_scores(export, truth),
        qa,
        tokens,
        time.perf_counter() - started,
        answers=answers,
        qa_by_type=by_type,
        export=export,
        volatility=volatility,
        label_counts=label_counts,
    )


# -- pooling ----------------------------------------------------------------------------------------------------------


def pooled(runs: Sequence[MethodRun]) -> dict[str, Any]:
    """One method's figures over several scenarios: event and question counts summed before the ratios."""
    tp = sum(r.events.true_positives for r in runs)
    predicted = sum(r.events.predicted for r in runs)
    actual = sum(r.events.actual for r in runs)
    p = tp / predicted if predicted else 1.0
    rec = tp / actual if actual else 1.0
    f1 = 2 * p * rec / (p + rec) if p + rec else 0.0
    out: dict[str, Any] = {"event_f1": f1, "precision": p, "recall": rec}
    for cat in metrics.QA_CATEGORIES:
        scored = [r.qa[cat] for r in runs if r.qa is not None]
        total = sum(s.total for s in scored)
        out[cat] = sum(s.correct for s in scored) / total if scored and total else None
        out[f"{cat}_questions"] = total if scored else None
    observations = [(r.identity["purity"], sum(len(t["observation_ids"]) for t in r.export["tracks"])) for r in runs]
    weight = sum(n for _, n in observations)
    out["purity"] = sum(p_ * n for p_, n in observations) / weight if weight else None
    out["fragmentation"] = sum(r.identity["fragmentation"] for r in runs) / len(runs) if runs else None
    out["qa_by_type"] = pooled_by_type(runs)
    out["tokens"] = sum(r.tokens for r in runs)
    out["seconds"] = round(sum(r.seconds for r in runs), 3)
    out["events"] = {"true_positives": tp, "predicted": predicted, "actual": actual}
    return out


def pooled_by_type(runs: Sequence[MethodRun]) -> dict[str, dict[str, Any]] | None:
    """QA per query type over several scenarios (questions summed before the ratio); None when no run of the
    method answers questions."""
    answering = [r for r in runs if r.qa is not None]
    if not answering:
        return None
    counts: dict[str, list[int]] = {}
    for r in answering:
        for qtype, score in r.qa_by_type.items():
            c = counts.setdefault(qtype, [0, 0])
            c[0] += score.correct
            c[1] += score.total
    return {
        t: {"accuracy": c / n if n else None, "correct": c, "questions": n}
        for t, (c, n) in sorted(counts.items(), key=lambda kv: QA_TYPE_ORDER.get(kv[0], len(QA_TYPE_ORDER)))
    }


QA_TYPE_ORDER = {
    t: i
    for i, t in enumerate(
        metrics.QA_EVENT_TYPES + metrics.QA_FREQ_TYPES + metrics.QA_LIVE_TYPES + metrics.QA_STATS_TYPES
    )
}
"""The order in which tables list query types."""
