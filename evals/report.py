"""The tables of `ltmem eval`: the paper's main and ablation tables (ours beside the paper's numbers), details,
QA per query type, spatial statistics and the threshold sweeps, from an `ltmem.evals.harness.Evaluation`."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from . import metrics
from .harness import LABELS, Evaluation
from .scoring import PAPER, QA_TYPE_ORDER


def _fmt(value: float | None, digits: int = 3) -> str:
    return "N/A" if value is None else f"{value:.{digits}f}"


def _rows(headers: list[str], rows: list[list[str]]) -> Iterator[str]:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    yield "  ".join(h.ljust(w) if i == 0 else h.rjust(w) for i, (h, w) in enumerate(zip(headers, widths, strict=True)))
    yield "  ".join("-" * w for w in widths)
    for r in rows:
        yield "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True)))


def _per_type_table(figures: dict[str, dict[str, Any]], title: str) -> list[str]:
    """QA accuracy per query type (correct/asked) for the methods that answer questions."""
    answering = [m for m, f in figures.items() if f.get("qa_by_type")]
    if not answering:
        return []
    types = list(dict.fromkeys(t for m in answering for t in figures[m]["qa_by_type"]))
    types.sort(key=lambda t: QA_TYPE_ORDER.get(t, len(QA_TYPE_ORDER)))

    def cell(m: str, t: str) -> str:
        score = figures[m]["qa_by_type"].get(t)
        return "--" if score is None else f"{_fmt(score['accuracy'])} ({score['correct']}/{score['questions']})"

    rows = [[t, metrics.qa_category(t) or "", *(cell(m, t) for m in answering)] for t in types]
    return ["", f"{title}: QA per query type (correct/asked)", ""] + list(
        _rows(["Query type", "Metric", *answering], rows)
    )


def format_tables(evaluation: Evaluation) -> str:
    """The paper's main and ablation tables, ours beside the paper's numbers ("paper" columns)."""
    figures = evaluation.figures()
    headers = ["Method", "Event F1", "(paper)", "QA-Event", "(paper)", "QA-Freq", "(paper)", "Tokens", "Seconds"]

    def row(m: str) -> list[str]:
        f = figures[m]
        paper = [_fmt(p) for p in PAPER[m]] if m in PAPER else ["--"] * 3  # full+llm: not compared
        tokens = f"{f['tokens']:,}" if f["tokens"] else "--"
        return [
            evaluation.label(m),
            _fmt(f["event_f1"]),
            paper[0],
            _fmt(f["qa_event"]),
            paper[1],
            _fmt(f["qa_freq"]),
            paper[2],
            tokens,
            f"{f['seconds']:.1f}",
        ]

    main = [m for m in ("geometric", "full", "full+llm") if m in figures]
    ablation = [m for m in ("no-reid", "no-volatility", "no-multi-hypothesis", "full") if m in figures]
    n = len(evaluation.instance_scenarios())
    plural = "s" if n != 1 else ""
    out: list[str] = []
    if n:
        out += [f"Main results ({n} instance-tracking scenario{plural}; paper: Lab-S and Lab-L combined)", ""]
        out += list(_rows(headers, [row(m) for m in main])) if main else ["(no main-table method run)"]
        if "full+llm" in main:
            llm = evaluation.llm_row()
            out += [
                "",
                f"LLM judge row: {llm['label']}; not compared with the paper's Gemini figures; tokens "
                f"counted by {llm['tokens_counted_by']}.",
            ]
        out += ["", "Ablation", ""]
        out += list(_rows(headers[:7], [row(m)[:7] for m in ablation])) if ablation else ["(no ablation method run)"]
    extra_headers = ["Method", "Precision", "Recall", "QA-Live", "QA-More", "QA-Stats", "Purity", "Tracks/object"]
    extra = [
        [
            evaluation.label(m),
            _fmt(figures[m]["precision"]),
            _fmt(figures[m]["recall"]),
            _fmt(figures[m]["qa_live"]),
            _fmt(figures[m]["qa_more"]),
            _fmt(figures[m]["qa_stats"]),
            _fmt(figures[m]["purity"]),
            _fmt(figures[m]["fragmentation"], 2),
        ]
        for m in evaluation.methods
        if m in figures
    ]
    if extra:
        out += ["", "Details", ""] + list(_rows(extra_headers, extra))
    out += _per_type_table(figures, "Instance tracking")
    stats = evaluation.figures("statistics")
    if stats:
        k = len(evaluation.scenarios) - n
        if out:
            out.append("")
        out += [f"Spatial statistics ({k} parking scenario{'s' if k != 1 else ''}; not pooled above)", ""]
        out += list(
            _rows(
                ["Method", "QA-Stats", "Occupancy error", "Event F1", "Purity", "Tracks/object"],
                [
                    [
                        evaluation.label(m, "statistics"),
                        _fmt(f["qa_stats"]),
                        _fmt(f["occupancy_error"], 2),
                        _fmt(f["event_f1"]),
                        _fmt(f["purity"]),
                        _fmt(f["fragmentation"], 2),
                    ]
                    for m, f in stats.items()
                ],
            )
        )
        out += _per_type_table(stats, "Spatial statistics")
    out += _sweep_table(evaluation)
    return "\n".join(out)


def _sweep_table(evaluation: Evaluation) -> list[str]:
    if not evaluation.sweeps:
        return []
    first = next(iter(evaluation.sweeps.values()))
    headers = ["Method", "Tuned on", *(f"{t:g} m" for t in first.thresholds_m), "Best"]
    rows = [
        [LABELS[sw.method], f"{len(sw.tuning)} {sw.kind} scenes", *(_fmt(f) for f in sw.event_f1), f"{sw.best_m:g} m"]
        for sw in evaluation.sweeps.values()
    ]
    title = "Fixed thresholds swept on tuning scenes (not the reported ones): Event F1 per threshold"
    return ["", title, "", *_rows(headers, rows)]
