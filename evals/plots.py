"""PNG plots of an evaluation (`ltmem eval --plots DIR`) and of the demo replay (matplotlib, Agg backend).

- `volatility.png`: V_t per object across sessions, full method, first lab scenario (the paper's volatility
  figure), coloured by the object's ground-truth volatility class.
- `timeline.png`: per object, its events by session (marker per type) for the full method, with the true
  events as open rings; and `object-<label>.png`: one object's positions (top view) session by session,
  coloured by V_t, its MOVEs annotated (the paper's robot-dog figure).
- `metrics.png`: Event F1, QA-Event, QA-Freq by method (grouped bars), the paper's numbers as black ticks.
- `occupancy.png`: for each parking scenario, observed cars per session (memory) against the truth, with
  weekday and time of day.
- Replay: `replay-volatility.png` (ours against the authors' V_t for four objects) and `replay-<env>-<object>.png`.
- Robustness suite (`ltmem eval --stress --plots DIR`): `stress.png`, event F1 of `full`, `no-appearance` and
  `naive` per family and level, with the misaligned sessions `full` caught under each misalignment level.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .harness import Evaluation, MethodRun, Scenario
    from .stress import StressReport

EVENT_STYLE: dict[str, tuple[str, str]] = {
    "APPEAR": ("o", "#2ca02c"),
    "MOVE": ("D", "#1f77b4"),
    "DISAPPEAR": ("X", "#d62728"),
    "REAPPEAR": ("^", "#9467bd"),
    "ALIGNMENT_FAILURE": ("s", "#7f7f7f"),
}
CLASS_COLOURS = {"static": "#d62728", "semi-static": "#ff7f0e", "volatile": "#1f77b4"}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    _pyplot().close(fig)
    return path


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "object"


def _track_labels(run: MethodRun, scenario: Scenario) -> dict[str, str]:
    """Display name per track: its ground-truth object's label (with the object id when labels repeat)."""
    from .metrics import track_to_object

    mapping = track_to_object(run.export, scenario.ground_truth)
    objects = {o["id"]: o for o in scenario.ground_truth.get("objects", [])}
    counts: dict[str, int] = {}
    for o in objects.values():
        counts[o["label"]] = counts.get(o["label"], 0) + 1
    out = {}
    for t in run.export["tracks"]:
        obj = objects.get(mapping.get(t["track_id"], ""))
        if obj is None:
            out[t["track_id"]] = f"{t['label']} ({t['track_id']})"
        else:
            out[t["track_id"]] = obj["label"] if counts[obj["label"]] == 1 else f"{obj['label']} ({obj['id']})"
    return out


def plot_volatility(run: MethodRun, scenario: Scenario, path: Path) -> Path:
    plt = _pyplot()
    objects = {o["id"]: o for o in scenario.ground_truth.get("objects", [])}
    from .metrics import track_to_object

    mapping = track_to_object(run.export, scenario.ground_truth)
    names = _track_labels(run, scenario)
    fig, ax = plt.subplots(figsize=(9, 5))
    tracks = sorted(((t, s) for t, s in run.volatility.items() if s), key=lambda kv: kv[1][-1][1])
    last = max((s for v in run.volatility.values() for s, _ in v), default=1)
    sessions = int(scenario.ground_truth.get("sessions") or last)
    label_y: list[float] = []
    for _, series in tracks:  # end labels in order of final V, at least 0.032 apart, kept inside [0, 1]
        label_y.append(max(series[-1][1], label_y[-1] + 0.032) if label_y else series[-1][1])
    overflow = max(0.0, (label_y[-1] if label_y else 0.0) - 1.0)
    for (tid, series), y in zip(tracks, label_y, strict=True):
        cls = objects.get(mapping.get(tid, ""), {}).get("volatility_class", "")
        colour = CLASS_COLOURS.get(cls)
        xs, ys = zip(*series, strict=True)
        ax.plot(xs, ys, marker="o", ms=3, lw=1.5, color=colour, alpha=0.85)
        ax.annotate(
            names[tid],
            (xs[-1], ys[-1]),
            xytext=(sessions + 0.35, y - overflow),
            textcoords="data",
            fontsize=7,
            va="center",
            color=colour,
            arrowprops={"arrowstyle": "-", "color": "#bbb", "lw": 0.6},
        )
    for s in scenario.ground_truth.get("misaligned_sessions", []):
        ax.axvspan(s - 0.5, s + 0.5, color="#bbbbbb", alpha=0.3, lw=0)
    ax.set_xlim(0.7, sessions + 2.4)
    ax.set_ylim(0, 1.02)
    ax.set_xticks(range(1, sessions + 1))
    ax.set_xlabel("session (t = 1: label prior; grey band: misaligned session, held)")
    ax.set_ylabel("volatility $V_t$")
    ax.set_title(f"Volatility per object across sessions: {scenario.name}, {run.method}")
    ax.axhline(0.25, color="#999", ls=":", lw=1)
    ax.axhline(0.6, color="#999", ls=":", lw=1)
    ax.text(0.75, 0.25, "static below", fontsize=7, ha="left", va="bottom", color="#666")
    ax.text(0.75, 0.6, "volatile above", fontsize=7, ha="left", va="bottom", color="#666")
    handles = [plt.Line2D([], [], color=c, lw=2, label=k) for k, c in CLASS_COLOURS.items()]
    ax.legend(
        handles=handles,
        title="true class",
        loc="upper center",
        bbox_to_anchor=(0.5, -0.13),
        ncol=3,
        fontsize=8,
        title_fontsize=8,
        frameon=False,
    )
    ax.grid(alpha=0.25)
    return _save(fig, path)


def plot_timeline(run: MethodRun, scenario: Scenario, path: Path) -> Path:
    """Rows: ground-truth objects; filled markers: the memory's events; open rings: the true events."""
    plt = _pyplot()
    from .metrics import SCORED, track_to_object

    mapping = track_to_object(run.export, scenario.ground_truth)
    objects = scenario.ground_truth.get("objects", [])
    row = {o["id"]: i for i, o in enumerate(objects)}
    sessions = int(scenario.ground_truth.get("sessions") or 10)
    fig, ax = plt.subplots(figsize=(9, 0.42 * len(objects) + 1.6))
    for o in objects:
        i = row[o["id"]]
        present = [k + 1 for k, p in enumerate(o.get("positions", [])) if p is not None]
        ax.scatter(present, [i] * len(present), s=6, color="#cccccc", zorder=1)
    for e in scenario.ground_truth["events"]:
        if e["type"] in SCORED and e["object"] in row:
            ax.scatter(
                e["session"],
                row[e["object"]],
                s=170,
                facecolors="none",
                edgecolors=EVENT_STYLE[e["type"]][1],
                linewidths=1.4,
                zorder=2,
            )
    offsets: dict[tuple[int, int], int] = {}
    for e in run.export["events"]:
        if e["type"] not in SCORED or not e["track_id"]:
            continue
        obj = mapping.get(e["track_id"])
        if obj not in row:
            continue
        key = (e["session"], row[obj])
        n = offsets.get(key, 0)
        offsets[key] = n + 1
        marker, colour = EVENT_STYLE[e["type"]]
        ax.scatter(e["session"] + 0.18 * n, row[obj], marker=marker, s=45, color=colour, zorder=3)
    for s in scenario.ground_truth.get("misaligned_sessions", []):
        ax.axvspan(s - 0.5, s + 0.5, color="#bbbbbb", alpha=0.3, lw=0)
    ax.set_yticks(range(len(objects)))
    ax.set_yticklabels([f"{o['label']} ({o['id']})" for o in objects], fontsize=8)
    ax.invert_yaxis()
    ax.set_xticks(range(1, sessions + 1))
    ax.set_xlim(0.5, sessions + 0.8)
    ax.set_xlabel("session (grey dots: present; grey band: misaligned session)")
    ax.set_title(f"Events per object: {scenario.name}, {run.method} (filled) against the truth (rings)")
    handles = [
        plt.Line2D([], [], marker=m, color=c, ls="", label=k) for k, (m, c) in EVENT_STYLE.items() if k in SCORED
    ]
    handles.append(plt.Line2D([], [], marker="o", mfc="none", mec="#555", ls="", ms=10, label="true event"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=5, fontsize=8, frameon=False)
    ax.grid(axis="x", alpha=0.25)
    return _save(fig, path)


def plane_axes(positions: Sequence[Sequence[float] | None]) -> tuple[int, int]:
    """The two coordinate axes with the largest spread: the floor plane (z up in the simulator, y up in the
    authors' SLAM frame)."""
    import numpy as np

    pts = np.array([p for p in positions if p is not None], dtype=float).reshape(-1, 3)
    if len(pts) < 2:
        return (0, 1)
    spread = pts.std(axis=0)
    a, b = sorted(np.argsort(-spread)[:2].tolist())
    return (int(a), int(b))


def _object_panel(
    ax_xy: Axes,
    ax_v: Axes,
    title: str,
    positions: Sequence[Sequence[float] | None],
    volatility: Sequence[tuple[int, float]],
    events: Sequence[tuple[int, str]],
    *,
    other_volatility: Sequence[tuple[int, float | None]] | None = None,
    plane: tuple[int, int] = (0, 1),
) -> None:
    plt = _pyplot()
    i0, i1 = plane
    positions = [None if p is None else (p[i0], p[i1]) for p in positions]
    v_by_session = dict(volatility)
    cmap = plt.get_cmap("coolwarm_r")
    pts = [(k + 1, p) for k, p in enumerate(positions) if p is not None]
    if pts:
        xs = [p[0] for _, p in pts]
        ys = [p[1] for _, p in pts]
        ax_xy.plot(xs, ys, color="#999", lw=1, zorder=1)
        carried: dict[int, float] = {}
        v_now = volatility[0][1] if volatility else 0.5
        for k in range(1, len(positions) + 1):  # a held or unobserved session keeps the V before it
            v_now = v_by_session.get(k, v_now)
            carried[k] = v_now
        cs = [cmap(carried[k]) for k, _ in pts]
        ax_xy.scatter(xs, ys, c=cs, s=60, edgecolors="k", linewidths=0.5, zorder=2)
        kinds: dict[int, list[str]] = {}
        for k, kind in events:
            kinds.setdefault(k, []).append(kind)
        groups: list[tuple[Sequence[float], list[int]]] = []
        for k, p in pts:
            near = next((g for g in groups if abs(g[0][0] - p[0]) < 0.25 and abs(g[0][1] - p[1]) < 0.25), None)
            if near is None:
                groups.append((p, [k]))
            else:
                near[1].append(k)
        for at, ks in groups:
            names: list[str] = []
            run_start: int | None = None
            for i, k in enumerate(ks):
                kk = [x for x in kinds.get(k, []) if x != "NONE"]
                quiet_next = (
                    i + 1 < len(ks) and ks[i + 1] == k + 1 and not [x for x in kinds.get(k + 1, []) if x != "NONE"]
                )
                if kk:
                    names.append(f"S{k} {'+'.join(kk)}")
                elif quiet_next:
                    run_start = k if run_start is None else run_start
                else:
                    names.append(f"S{run_start}-S{k}" if run_start is not None else f"S{k}")
                    run_start = None
            right = at[0] > (min(xs) + max(xs)) / 2  # labels point inwards, away from the colour bar
            ax_xy.annotate(
                ", ".join(names),
                (at[0], at[1]),
                xytext=(-6 if right else 6, -11 if right else 5),
                textcoords="offset points",
                fontsize=7,
                ha="right" if right else "left",
                fontweight="bold" if any("MOVE" in n for n in names) else "normal",
            )
        ax_xy.margins(0.3)
        sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, 1))
        ax_xy.figure.colorbar(sm, ax=ax_xy, fraction=0.04, pad=0.02, label="$V_t$")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_xlabel(f"{'xyz'[i0]} (m)")
    ax_xy.set_ylabel(f"{'xyz'[i1]} (m)")
    ax_xy.set_title(title, fontsize=10)
    ax_xy.grid(alpha=0.25)
    if volatility:
        sx, sv = zip(*volatility, strict=True)
        ax_v.plot(sx, sv, marker="o", color="#1f77b4", label="V_t (ours)")
    if other_volatility:
        ox = [s for s, v in other_volatility if v is not None]
        ov = [v for _, v in other_volatility if v is not None]
        ax_v.plot(ox, ov, marker="s", ls="--", color="#ff7f0e", label="V_t (authors)")
    for k, kinds_at in ((k, kind) for k, kind in events for kind in kind.split("+")):
        kind = kinds_at
        if kind in EVENT_STYLE and kind != "APPEAR":
            ax_v.axvline(k, color=EVENT_STYLE[kind][1], alpha=0.4, lw=2)
            ax_v.text(k + 0.08, 0.03, kind, rotation=90, fontsize=7, ha="left", va="bottom", color=EVENT_STYLE[kind][1])
    ax_v.set_ylim(0, 1.0)
    ax_v.set_xlim(0.5, len(positions) + 0.5)
    ax_v.set_xticks(range(1, len(positions) + 1))
    ax_v.set_xlabel("session")
    ax_v.set_ylabel("$V_t$")
    ax_v.grid(alpha=0.25)
    ax_v.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)


def plot_object(run: MethodRun, scenario: Scenario, object_id: str, path: Path) -> Path:
    """One object's positions (true, top view) coloured by our V_t, our events annotated (robot-dog figure)."""
    plt = _pyplot()
    from .metrics import track_to_object

    obj = next(o for o in scenario.ground_truth["objects"] if o["id"] == object_id)
    mapping = track_to_object(run.export, scenario.ground_truth)
    tracks = [t for t in run.export["tracks"] if mapping.get(t["track_id"]) == object_id]
    main = max(tracks, key=lambda t: len(t["observation_ids"]))["track_id"] if tracks else None
    ids = {t["track_id"] for t in tracks}
    events = [(e["session"], e["type"]) for e in run.export["events"] if e["track_id"] in ids]
    fig, (ax_xy, ax_v) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1.1, 1], "wspace": 0.45})
    title = f"{obj['label']} ({object_id}): true positions, colour = V_t (red static, blue volatile)"
    every = [p for o in scenario.ground_truth["objects"] for p in o.get("positions", [])]
    _object_panel(
        ax_xy,
        ax_v,
        title,
        obj.get("positions", []),
        run.volatility.get(main or "", []),
        events,
        plane=plane_axes(every),
    )
    fig.suptitle(f"{scenario.name}, {run.method}: Live / Delta / Meta memory of one object", fontsize=11)
    return _save(fig, path)


def plot_metrics(evaluation: Evaluation, path: Path) -> Path:
    plt = _pyplot()
    from .harness import PAPER

    figures = evaluation.figures()
    keys = [("event_f1", "Event F1"), ("qa_event", "QA-Event"), ("qa_freq", "QA-Freq")]
    methods = [m for m in evaluation.methods if m in figures]
    width = 0.8 / max(1, len(methods))
    fig, ax = plt.subplots(figsize=(9, 4.5))
    colours = plt.get_cmap("tab10")
    for i, m in enumerate(methods):
        xs = [j + (i - (len(methods) - 1) / 2) * width for j in range(len(keys))]
        vals = [figures[m][k] for k, _ in keys]
        heights = [0 if v is None else v for v in vals]
        bars = ax.bar(xs, heights, width * 0.92, color=colours(i), label=evaluation.label(m))
        for x, v, b in zip(xs, vals, bars, strict=True):
            ax.text(x, (v or 0) + 0.01, "N/A" if v is None else f"{v:.2f}", ha="center", va="bottom", fontsize=7)
            if v is None:
                b.set_alpha(0.0)
        paper = PAPER.get(m, (None, None, None))  # full+llm is not compared with the paper
        for x, p in zip(xs, paper, strict=True):
            if p is not None:
                ax.plot([x - width * 0.45, x + width * 0.45], [p, p], color="k", lw=2)
    ax.plot([], [], color="k", lw=2, label="paper")
    ax.set_xticks(range(len(keys)))
    ax.set_xticklabels([name for _, name in keys])
    ax.set_ylim(0, 1.12)
    ax.set_ylabel("score")
    n = len(evaluation.scenarios)
    ax.set_title(f"Metrics by method ({n} scenario{'s' if n != 1 else ''}; black ticks: the paper's figures)")
    ax.legend(fontsize=8, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.08), frameon=False)
    ax.grid(axis="y", alpha=0.25)
    return _save(fig, path)


def plot_occupancy(runs: Sequence[tuple[Scenario, MethodRun]], path: Path) -> Path:
    plt = _pyplot()
    fig, axes = plt.subplots(len(runs), 1, figsize=(9, 3.4 * len(runs)), squeeze=False)
    for ax, (scenario, run) in zip(axes[:, 0], runs, strict=True):
        info = scenario.ground_truth.get("session_info", [])
        sessions = [i["index"] for i in info]
        truth = [i["present"] for i in info]
        ours = [sum(run.label_counts.get(s, {}).values()) for s in sessions]
        width = 0.4
        ax.bar([s - width / 2 for s in sessions], truth, width, color="#bbbbbb", label="true cars present")
        ax.bar([s + width / 2 for s in sessions], ours, width, color="#1f77b4", label=f"observed ({run.method} memory)")
        labels = [
            f"S{i['index']}\n{i['metadata'].get('weekday', '')}\n{i['metadata'].get('time_of_day', '')}" for i in info
        ]
        ax.set_xticks(sessions)
        ax.set_xticklabels(labels, fontsize=7)
        if ours and max(ours) > 0:
            busiest = sessions[ours.index(max(ours))]
            quietest = sessions[ours.index(min(ours))]
            for name, x, y in (("busiest", busiest, max(ours)), ("quietest", quietest, min(ours))):
                ax.annotate(
                    name, (x + width / 2, y), xytext=(0, 3), textcoords="offset points", ha="center", fontsize=7
                )
        ax.set_ylabel("cars")
        ax.set_ylim(0, max([*truth, *ours, 1]) * 1.15)
        ax.set_title(f"Occupancy per session: {scenario.name}", fontsize=10)
        ax.legend(fontsize=8, loc="upper right")
        ax.grid(axis="y", alpha=0.25)
    fig.tight_layout()
    return _save(fig, path)


def write_plots(evaluation: Evaluation, out_dir: str | Path) -> list[Path]:
    """Every evaluation plot that the run has data for; returns the files written."""
    out = Path(out_dir)
    written = [plot_metrics(evaluation, out / "metrics.png")] if evaluation.instance_scenarios() else []
    method = next((m for m in ("full", "full+llm", "no-volatility", "no-reid") if m in evaluation.methods), None)
    if method is None:
        return written
    runs = {(r.scenario, r.method): r for r in evaluation.runs}
    labs = [s for s in evaluation.scenarios if s.ground_truth.get("qa") and "park" not in s.environment]
    parking = [s for s in evaluation.scenarios if "park" in s.environment]
    if labs:
        scenario = labs[0]
        run = runs[(scenario.name, method)]
        written.append(plot_volatility(run, scenario, out / "volatility.png"))
        written.append(plot_timeline(run, scenario, out / "timeline.png"))
        moves: dict[str, int] = {}
        for e in scenario.ground_truth["events"]:
            if e["type"] == "MOVE":
                moves[e["object"]] = moves.get(e["object"], 0) + 1
        dog = next((o["id"] for o in scenario.ground_truth["objects"] if o["label"] == "robot dog"), None)
        pick = dog or (max(moves, key=lambda k: moves[k]) if moves else scenario.ground_truth["objects"][0]["id"])
        label = next(o["label"] for o in scenario.ground_truth["objects"] if o["id"] == pick)
        written.append(plot_object(run, scenario, pick, out / f"object-{_slug(label)}.png"))
    if parking:
        written.append(plot_occupancy([(s, runs[(s.name, method)]) for s in parking], out / "occupancy.png"))
    return written


# -- replay --------------------------------------------------------------------------------------------------------

REPLAY_VOLATILITY = (
    ("lab-l", "brown basket"),
    ("lab-s", "fire extinguisher"),
    ("lab-l", "green chair"),
    ("lab-l", "printer"),
)
"""The paper's four representative volatility dynamics."""


def write_replay_plots(report: dict[str, Any], out_dir: str | Path) -> list[Path]:
    plt = _pyplot()
    out = Path(out_dir)
    written: list[Path] = []
    modes: dict[str, dict[str, dict[str, Any]]] = {}
    for r in report["environments"]:
        modes.setdefault(r.get("appearance", "image"), {})[r["environment"]] = r
    by_env = modes.get("image") or next(iter(modes.values()), {})
    plain = modes.get("none", {})
    fig, axes = plt.subplots(1, len(REPLAY_VOLATILITY), figsize=(13, 3.3), sharey=True)
    for ax, (env, name) in zip(axes, REPLAY_VOLATILITY, strict=True):
        obj = next((o for o in by_env.get(env, {}).get("objects", []) if o["object"] == name), None)
        if obj is None:
            ax.set_title(f"{name} ({env}): absent", fontsize=9)
            continue
        if obj["volatility_history_ours"]:
            xs, ys = zip(*obj["volatility_history_ours"], strict=True)
            ax.plot(xs, ys, marker="o", label="ours, visual embeddings")
        other = next((o for o in plain.get(env, {}).get("objects", []) if o["object"] == name), None)
        if other is not None and other["volatility_history_ours"]:
            xs, ys = zip(*other["volatility_history_ours"], strict=True)
            ax.plot(xs, ys, marker="^", ls=":", color="#2ca02c", label="ours, label + geometry")
        theirs = [(s, v) for s, v in obj["volatility_history_theirs"] if v is not None]
        if theirs:
            tx, ty = zip(*theirs, strict=True)
            ax.plot(tx, ty, marker="s", ls="--", label="authors")
        for k, kind in enumerate(obj["events_theirs"], start=1):
            if kind == "MOVE":
                ax.axvline(k, color="#1f77b4", alpha=0.15, lw=3)
        ax.set_title(f"{name} ({env})", fontsize=9)
        ax.set_xticks(range(1, 11))
        ax.set_xlabel("session (bands: their MOVEs)", fontsize=8)
        ax.set_ylim(0, 1.05)
        ax.grid(alpha=0.25)
    axes[0].set_ylabel("$V_t$")
    axes[0].legend(fontsize=8)
    fig.suptitle(
        "Volatility on the authors' data: ours against their published run (main track per object)", fontsize=11
    )
    fig.tight_layout()
    written.append(_save(fig, out / "replay-volatility.png"))
    for env, name in (("lab-s", "robot dog"),):
        source, how = (plain, "label + geometry") if env in plain else (by_env, "visual embeddings")
        obj = next((o for o in source.get(env, {}).get("objects", []) if o["object"] == name), None)
        if obj is None:
            continue
        every = [p for o in source[env]["objects"] for p in o["positions"]]
        fig, (ax_xy, ax_v) = plt.subplots(
            1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1.1, 1], "wspace": 0.45}
        )
        events = [(k, ev) for k, ev in enumerate(obj["events_ours"], start=1) if ev]
        _object_panel(
            ax_xy,
            ax_v,
            f"{name} ({env}): published positions (floor plane), colour = our V_t",
            obj["positions"],
            [tuple(p) for p in obj["volatility_history_ours"]],  # type: ignore[misc]
            events,
            other_volatility=[tuple(p) for p in obj["volatility_history_theirs"]],  # type: ignore[misc]
            plane=plane_axes(every),
        )
        fig.suptitle(f"{env} {name} ({how}): our events (labels) and V_t against the authors' V_t", fontsize=11)
        written.append(_save(fig, out / f"replay-{env}-{_slug(name)}.png"))
    return written


def plot_look_alikes(report: dict[str, Any], path: Path) -> Path:
    """Per lab, each pair of objects under one label: event F1 with images (y) against label + geometry (x);
    below the diagonal, images agree less with the authors."""
    plt = _pyplot()
    labs = list(report["summary"])
    fig, axes = plt.subplots(1, len(labs), figsize=(4.6 * len(labs), 4.4), squeeze=False)
    for ax, env in zip(axes[0], labs, strict=True):
        rows = [r for r in report["pairs"] if r["environment"] == env]
        xs, ys = [r["none"]["f1"] for r in rows], [r["image"]["f1"] for r in rows]
        worse = [y < x - 1e-9 for x, y in zip(xs, ys, strict=True)]
        ax.scatter(xs, ys, s=18, c=["#d62728" if w else "#1f77b4" for w in worse], alpha=0.75)
        lo = min(xs + ys) - 0.03
        ax.plot([lo, 1], [lo, 1], color="grey", lw=0.8, ls="--")
        ax.set_xlim(lo, 1)
        ax.set_ylim(lo, 1)
        s = report["summary"][env]
        ax.set_title(f"{env}: {s['image_worse']} of {s['pairs']} pairs worse with images (red)", fontsize=9)
        ax.set_xlabel("event F1, label + geometry")
        ax.set_ylabel("event F1, visual embeddings")
        ax.grid(alpha=0.25)
    fig.suptitle("Look-alike replays: two of a lab's objects under one label, against the authors' events", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


# -- robustness suite ----------------------------------------------------------------------------------------------


def plot_stress(report: StressReport, path: Path) -> Path:
    """Grouped bars: event F1 of each stress method per family / level; families separated by gaps."""
    plt = _pyplot()
    from .stress import STRESS_METHODS

    results = report.results
    xs: list[float] = []
    x = 0.0
    for i, r in enumerate(results):
        if i and r.family != results[i - 1].family:
            x += 0.6
        xs.append(x)
        x += 1.0
    width = 0.8 / len(STRESS_METHODS)
    colours = plt.get_cmap("tab10")
    fig, ax = plt.subplots(figsize=(max(9.0, 0.42 * x + 2), 4.8))
    for k, m in enumerate(STRESS_METHODS):
        offset = (k - (len(STRESS_METHODS) - 1) / 2) * width
        ax.bar([v + offset for v in xs], [r.f1(m) for r in results], width * 0.92, color=colours(k), label=m)
    for v, r in zip(xs, results, strict=True):
        check = r.integrity.get("full", {})
        if check.get("misaligned"):
            ax.text(v, 1.02, f"{check['caught']}/{check['misaligned']}", ha="center", va="bottom", fontsize=6)
    ax.set_xticks(xs)
    ax.set_xticklabels([f"{r.family}\n{r.level}" for r in results], rotation=90, fontsize=7)
    ax.set_ylim(0, 1.22)
    ax.set_ylabel("event F1")
    n = len(report.seeds)
    ax.set_title(
        f"Robustness suite ({n} seed{'s' if n != 1 else ''} per level; "
        "numbers above: misaligned sessions held by full)",
        fontsize=9,
    )
    ax.legend(fontsize=8, ncol=3, loc="upper center", frameon=False)
    ax.grid(axis="y", alpha=0.25)
    return _save(fig, path)
