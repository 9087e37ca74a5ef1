"""Replay of the authors' published Lab-S / Lab-L memories through LT-Mem, and agreement with their output.

Each published session becomes one `ltmem.session/v1` document (one observation per present object, at its
published world position; `ltmem.evals.ltmem_demo`), with the appearance embedding computed from the object's
real frame by the visual embedder (`ltmem.perception.embedding.embed_image_file`). The documents are
ingested into a fresh memory with the default configuration and compared with the authors' own run:

- event agreement: their events (APPEAR, DISAPPEAR, MOVE, REAPPEAR per object and session) taken as truth,
  scored with `metrics.event_score` (our tracks mapped to objects by majority of observations);
- move counts per object, ours beside theirs (`moveCount`);
- volatility ranking: Spearman's rho between our final V and their `finalVolatility` over the objects;
- the paper's qualitative answers, asked through `ltmem ask` (deterministic router): scissors first appear
  at session 3 (Lab-L); the robot dog in Lab-S moved at session 6; the brown basket moved most (Lab-L);
  the printer is a usable landmark (Lab-L);
- disagreements: every (object, session) where our event differs from theirs (their run is noisy itself).
"""

from __future__ import annotations

import math
import tempfile
from collections import defaultdict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from . import ltmem_demo, metrics

SCORED = metrics.SCORED

QUALITATIVE: tuple[tuple[str, str, str, dict[str, Any]], ...] = (
    ("lab-l", "scissors first appear at session 3", "When did the scissors first appear?", {"session": 3}),
    ("lab-s", "robot dog moved at session 6", "Did the robot dog move at Session 6?", {"value": True}),
    ("lab-l", "brown basket moved most", "Which object moved most frequently?", {"object": "brown basket"}),
    ("lab-l", "printer is a usable landmark", "Can the printer be used as a landmark?", {"value": True}),
)
"""(environment, claim, question, the part of the structured answer that must match)."""


def _slug(name: str) -> str:
    return name.replace(" ", "-")


def authors_truth(env: str, memory: dict[str, Any]) -> dict[str, Any]:
    """The authors' output in the shape of `ltmem.groundtruth/v1` (observations, events), for the metrics."""
    observations: dict[str, str] = {}
    events = []
    for name, obj in memory["objects"].items():
        for k, session in enumerate(memory["sessions"], start=1):
            entry = obj["sessions"].get(session) or {}
            if entry.get("present") and entry.get("position"):
                observations[f"{session}/{_slug(name)}"] = name
            kind = entry.get("event")
            if kind in SCORED:
                events.append({"object": name, "session": k, "type": kind})
    return {"environment": env, "observations": observations, "events": events}


APPEARANCES = ("image", "none")
"""`image`: embeddings from the observation frames (visual embedder); `none`: label and geometry only."""


def documents(env: str, root: Path, appearance: str = "image") -> list[dict[str, Any]]:
    """Session documents; with `image`, visual embeddings computed from the observation frames replace the
    image paths."""
    from ..perception.embedding import embed_image_file

    docs = ltmem_demo.sessions_from_memory(env, root, images=appearance == "image")
    for doc in docs:
        for obs in doc["observations"]:
            image = obs.pop("image", None)
            if image:
                obs["embedding"] = [float(v) for v in embed_image_file(root / image)]
    return docs


def relabelled(docs: list[dict[str, Any]], names: dict[str, str]) -> list[dict[str, Any]]:
    """Copies of the documents with each object named in `names` observed under its new label (ids, positions
    and embeddings unchanged, so the authors' truth still applies)."""
    return [
        {**doc, "observations": [{**o, "label": names.get(o["label"], o["label"])} for o in doc["observations"]]}
        for doc in docs
    ]


def _spearman(a: list[float], b: list[float]) -> float | None:
    from scipy.stats import spearmanr

    if len(a) < 3 or len(set(a)) < 2 or len(set(b)) < 2:
        return None
    rho = float(spearmanr(a, b).statistic)
    return None if math.isnan(rho) else rho


def _matches(answer: Any, expected: dict[str, Any]) -> bool:
    return isinstance(answer, dict) and all(metrics.values_match(answer.get(k), v) for k, v in expected.items())


def _facts(objects: list[dict[str, Any]]) -> dict[str, tuple[str, bool]]:
    """Each claim checked on the memory itself (tracks mapped to objects by majority), beside what `ask` says:
    a claim can hold in the memory while the question fails (e.g. an object split over several tracks)."""
    by = {o["object"]: o for o in objects}
    out: dict[str, tuple[str, bool]] = {}
    sc = next((o for name, o in by.items() if name.startswith("scissor")), None)
    if sc is not None:
        first = next((k for k, ev in enumerate(sc["events_ours"], start=1) if ev and "APPEAR" in ev.split("+")), None)
        out["scissors first appear at session 3"] = (f"first APPEAR at S{first}", first == 3)
    dog = by.get("robot dog")
    if dog is not None:
        at6 = dog["events_ours"][5] if len(dog["events_ours"]) > 5 else None
        out["robot dog moved at session 6"] = (f"events at S6: {at6 or 'NONE'}", bool(at6 and "MOVE" in at6.split("+")))
    if objects:
        top = max(o["moves_ours"] for o in objects)
        leaders = sorted(o["object"] for o in objects if o["moves_ours"] == top)
        out["brown basket moved most"] = (f"most moves ({top}): {', '.join(leaders)}", leaders == ["brown basket"])
    printer = by.get("printer")
    if printer is not None and printer["volatility_ours"] is not None:
        ok = printer["volatility_ours"] < 0.25 and printer["moves_ours"] == 0
        out["printer is a usable landmark"] = (
            f"V {printer['volatility_ours']:.2f}, {printer['moves_ours']} moves, {len(printer['tracks'])} track(s)",
            ok,
        )
    return out


def replay_environment(
    env: str,
    root: Path,
    workdir: Path,
    appearance: str = "image",
    docs: list[dict[str, Any]] | None = None,
    *,
    questions: bool = True,
) -> dict[str, Any]:
    """Ingest one environment and compare it with the authors' run (see the module docstring); `docs` replaces
    the published session documents (e.g. relabelled ones); without `questions` the paper's claims are not
    asked."""
    from ..commands.shipped import Ingestor
    from ..errors import LtMemError
    from ..ingestion.session_files import session_from_document
    from ..store.sqlite import SqliteStore
    from ..store.vectors import ChromaIndex
    from ..tools.ask import ask
    from ..tools.memory import Memory

    memory = ltmem_demo.load_memory(env, root)
    truth = authors_truth(env, memory)
    docs = documents(env, root, appearance) if docs is None else docs
    with SqliteStore(workdir) as store:
        Ingestor(store, index=ChromaIndex(workdir)).ingest([session_from_document(d) for d in docs])
        export = store.export(env).model_dump(mode="json")
        history = store.volatility_history(env)
        answers: dict[str, Any] = {}
        mem = Memory(store)
        for q_env, claim, question, _ in QUALITATIVE:
            if q_env == env and questions:
                try:
                    answers[claim] = ask(mem, question, environment=env).answer
                except LtMemError as exc:
                    answers[claim] = {"error": str(exc)}
    mapping = metrics.track_to_object(export, truth)
    score = metrics.event_score(export, truth)
    ours_events: dict[tuple[str, int], list[str]] = defaultdict(list)
    for e in export["events"]:
        if e["track_id"] in mapping:
            ours_events[(mapping[e["track_id"]], e["session"])].append(e["type"])
    objects = []
    for name, obj in memory["objects"].items():
        tracks = [t for t in export["tracks"] if mapping.get(t["track_id"]) == name]
        ours_v = max((t["volatility"] for t in tracks), default=None)
        main = max(tracks, key=lambda t: len(t["observation_ids"]), default=None)
        objects.append(
            {
                "object": name,
                "tracks": [t["track_id"] for t in tracks],
                "moves_ours": sum(t["move_count"] for t in tracks),
                "moves_theirs": int(obj.get("moveCount", 0)),
                "volatility_ours": None if ours_v is None else round(float(ours_v), 4),
                "volatility_theirs": float(obj.get("finalVolatility", math.nan)),
                "volatility_history_ours": [[s, round(v, 4)] for s, v in history.get(main["track_id"], [])]
                if main
                else [],
                "volatility_history_theirs": [
                    [k, (obj["sessions"].get(s) or {}).get("volatility")]
                    for k, s in enumerate(memory["sessions"], start=1)
                ],
                "events_theirs": [(obj["sessions"].get(s) or {}).get("event") for s in memory["sessions"]],
                "events_ours": [
                    "+".join(ours_events.get((name, k), [])) or None for k in range(1, len(memory["sessions"]) + 1)
                ],
                "positions": [(obj["sessions"].get(s) or {}).get("position") for s in memory["sessions"]],
            }
        )
    disagreements = []
    for o in objects:
        for k, (theirs, ours) in enumerate(zip(o["events_theirs"], o["events_ours"], strict=True), start=1):
            theirs_s = theirs if theirs in SCORED else "NONE"
            ours_set = {t for t in (ours or "").split("+") if t in SCORED} or {"NONE"}
            if theirs_s not in ours_set or len(ours_set) > 1:
                disagreements.append({"object": o["object"], "session": k, "theirs": theirs_s, "ours": ours or "NONE"})
    paired = [(o["volatility_ours"], o["volatility_theirs"]) for o in objects if o["volatility_ours"] is not None]
    rho = _spearman([a for a, _ in paired], [b for _, b in paired])
    facts = _facts(objects)
    qualitative = [
        {
            "claim": claim,
            "question": question,
            "expected": expected,
            "answer": answers.get(claim),
            "agrees": _matches(answers.get(claim), expected),
            "memory_fact": facts.get(claim, (None, False))[0],
            "memory_agrees": facts.get(claim, (None, False))[1],
        }
        for q_env, claim, question, expected in QUALITATIVE
        if q_env == env
    ]
    return {
        "environment": env,
        "appearance": appearance,
        "event_agreement": {
            "f1": score.f1,
            "precision": score.precision,
            "recall": score.recall,
            "theirs": score.actual,
            "ours": score.predicted,
            "agreed": score.true_positives,
        },
        "volatility_spearman": rho,
        "held_sessions": [s["index"] for s in export["sessions"] if s["held"]],
        "tracks": len(export["tracks"]),
        "objects": objects,
        "qualitative": qualitative,
        "disagreements": disagreements,
    }


def replay_demo(
    root: str | Path,
    *,
    appearances: tuple[str, ...] = APPEARANCES,
    progress: Callable[[Iterable[tuple[str, str]]], Iterable[tuple[str, str]]] | None = None,
) -> dict[str, Any]:
    """Replay Lab-S and Lab-L from the demo folder `root`, once per appearance mode (`image` first: the
    primary replay); InputError when the data is not there."""
    from ..errors import InputError

    root = Path(root)
    missing = [e for e in ltmem_demo.ENVIRONMENTS if not (root / f"{e}-memory.json").is_file()]
    if missing:
        raise InputError(f"{root}: no {missing[0]}-memory.json (the LT-Mem demo data folder)", field="--ltmem-demo")
    jobs: Iterable[tuple[str, str]] = [(a, e) for a in appearances for e in ltmem_demo.ENVIRONMENTS]
    with tempfile.TemporaryDirectory(prefix="ltmem-replay-") as tmp:
        reports = [
            replay_environment(env, root, Path(tmp) / f"{env}-{a}", a)
            for a, env in (progress(jobs) if progress else jobs)
        ]
    return {"source": str(root), "environments": reports}


def format_report(report: dict[str, Any]) -> str:
    lines = ["Replay of the authors' LT-Mem demo memories (their output taken as truth)", ""]
    for r in report["environments"]:
        ea = r["event_agreement"]
        rho = r["volatility_spearman"]
        how = "visual embeddings from the frames" if r["appearance"] == "image" else "label and geometry only"
        lines.append(
            f"{r['environment']} ({how}): event agreement F1 {ea['f1']:.3f} (precision {ea['precision']:.3f}, recall "
            f"{ea['recall']:.3f}; {ea['agreed']} of their {ea['theirs']} events, {ea['ours']} ours); "
            f"volatility Spearman rho {'N/A' if rho is None else f'{rho:.3f}'}; held sessions: "
            f"{', '.join(map(str, r['held_sessions'])) or 'none'}"
        )
        width = max(len(o["object"]) for o in r["objects"])
        lines.append(f"  {'object'.ljust(width)}  moves ours/theirs  V ours/theirs")
        for o in sorted(r["objects"], key=lambda o: -o["volatility_theirs"]):
            v = "N/A" if o["volatility_ours"] is None else f"{o['volatility_ours']:.2f}"
            lines.append(
                f"  {o['object'].ljust(width)}  {o['moves_ours']:>4} / {o['moves_theirs']:<10}  "
                f"{v} / {o['volatility_theirs']:.2f}"
            )
        for q in r["qualitative"]:
            verdict = "agrees" if q["agrees"] else "DISAGREES"
            lines.append(f"  [{verdict}] {q['claim']}: {q['question']} -> {q['answer']}")
            if q.get("memory_fact"):
                held = "holds" if q["memory_agrees"] else "does not hold"
                lines.append(f"      in the memory the claim {held}: {q['memory_fact']}")
        if r["disagreements"]:
            lines.append(f"  {len(r['disagreements'])} event disagreements (object, session: theirs vs ours):")
            for d in r["disagreements"]:
                lines.append(f"    {d['object']}, S{d['session']}: {d['theirs']} vs {d['ours']}")
        lines.append("")
    return "\n".join(lines).rstrip()
