"""The evaluation harness: a small end-to-end evaluation (the CI gate), the geometric baseline and the metric
definitions on hand-made cases with known answers."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from ltmem.cli import main
from ltmem.errors import InputError
from ltmem.evals import metrics
from ltmem.evals.baselines import geometric_export
from ltmem.evals.harness import METHODS, SCRIPTED, Evaluation, evaluate, load_scenario, pooled
from ltmem.evals.llm_endpoint import ScriptedJudgeEndpoint
from ltmem.evals.report import format_tables
from ltmem.evals.simulate import simulate, write_simulation
from ltmem.tools.tokens import TOKENIZER, count_tokens

SEED = 1


@pytest.fixture(scope="module")
def scenario_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("scenario") / f"lab-seed{SEED}"
    write_simulation(simulate(SEED), path)
    return path


@pytest.fixture(scope="module")
def evaluation(scenario_dir: Path) -> Evaluation:
    # a small sweep (one tuning scene, three thresholds) keeps the module quick; `ltmem eval` sweeps 13 on 3
    return evaluate([scenario_dir], METHODS, tuning_seeds=(901,), thresholds_m=(0.5, 0.7, 1.0))


def test_full_event_f1_is_at_least_0_9_and_above_every_method_without_its_identity(evaluation: Evaluation) -> None:
    figures = evaluation.figures()
    full = figures["full"]["event_f1"]
    assert full >= 0.9, f"full Event F1 {full:.3f} fell below the CI gate of 0.9"
    for method in ("geometric", "no-reid"):
        assert figures[method]["event_f1"] < full, f"{method} is not below full on Event F1"
    # No such claim for no-volatility: at its best fixed threshold it can match or beat full on scenes whose moves
    # straddle the tolerance band (seed 1: 0.974 against 0.946); the README reports it as it comes out.


def test_fixed_threshold_methods_run_at_the_best_setting_of_their_sweep(evaluation: Evaluation) -> None:
    sweeps = {s["method"]: s for s in evaluation.to_json()["sweeps"]}
    assert set(sweeps) == {"geometric", "no-volatility"}
    for method, sw in sweeps.items():
        assert sw["tuning_scenarios"] == ["tune-lab-seed901"] and sw["thresholds_m"] == [0.5, 0.7, 1.0]
        assert sw["best_m"] == sw["thresholds_m"][sw["event_f1"].index(max(sw["event_f1"]))]
        assert f"at {sw['best_m']:g} m (best of sweep)" in evaluation.label(method)
    (run,) = evaluation.runs_of("no-volatility")
    (built,) = run.export["configs"]  # the memory records the threshold it was built with, and is answered with it
    assert built["config"]["use_volatility"] is False
    assert built["config"]["fixed_motion_threshold_m"] == sweeps["no-volatility"]["best_m"]
    assert "Fixed thresholds swept on tuning scenes" in format_tables(evaluation)


def test_full_answers_event_and_frequency_questions_at_least_as_well_as_no_reid(evaluation: Evaluation) -> None:
    """Gates on the router-independent wordings, on a scene whose moves straddle the tolerances (seed 1 measured
    0.872 / 0.571 with the questions about ties, twins and held sessions); no-reid is never above full."""
    figures = evaluation.figures()
    full = figures["full"]
    assert full["qa_event"] >= 0.8
    assert full["qa_freq"] >= 0.5
    ours = figures["no-reid"]
    assert ours["qa_event"] <= full["qa_event"] and ours["qa_freq"] <= full["qa_freq"]
    assert ours["qa_event"] < full["qa_event"] or ours["qa_freq"] < full["qa_freq"]


def test_the_llm_judge_method_spends_tokens_and_the_deterministic_one_none(evaluation: Evaluation) -> None:
    figures = evaluation.figures()
    assert figures["full+llm"]["tokens"] > 0
    assert figures["full"]["tokens"] == 0
    assert figures["full+llm"]["event_f1"] >= 0.9


def test_the_llm_row_is_labelled_a_plumbing_check_and_kept_out_of_the_paper_comparison(
    evaluation: Evaluation,
) -> None:
    doc = json.loads(json.dumps(evaluation.to_json()))
    llm = doc["methods"]["full+llm"]
    assert (llm["label"], llm["endpoint"], llm["compared_with_paper"]) == (SCRIPTED, "scripted", False)
    assert llm["tokens_counted_by"] == TOKENIZER and "WordPiece" in TOKENIZER
    assert "full+llm" not in doc["paper"]
    table = format_tables(evaluation)
    row = next(line for line in table.splitlines() if line.startswith("LT-Mem + LLM judge"))
    assert "scripted endpoint (plumbing check)" in row
    cells = row.split("(plumbing check)")[1].split()
    assert [cells[1], cells[3], cells[5]] == ["--", "--", "--"]  # no paper figure beside it
    assert f"tokens counted by {TOKENIZER}" in table


def test_the_scripted_endpoint_counts_tokens_with_the_wordpiece_tokenizer() -> None:
    import urllib.request

    messages = [{"role": "system", "content": "a a a a a a a a"}, {"role": "user", "content": "not a case"}]
    with ScriptedJudgeEndpoint() as endpoint:
        request = urllib.request.Request(
            endpoint.base_url + "/chat/completions",
            data=json.dumps({"model": "scripted", "messages": messages}).encode(),
            headers={"Content-Type": "application/json"},
        )
        with urllib.request.urlopen(request, timeout=10) as response:
            doc = json.loads(response.read())
    usage = doc["usage"]
    assert usage["prompt_tokens"] == 8 + 3 == count_tokens("a a a a a a a a") + count_tokens("not a case")
    assert usage["completion_tokens"] == count_tokens(doc["choices"][0]["message"]["content"])
    assert usage["prompt_tokens"] != 4 + 3  # what characters / 4 gave


def test_json_summary_has_the_documented_shape_with_na_as_null(evaluation: Evaluation) -> None:
    doc = json.loads(json.dumps(evaluation.to_json()))
    assert [s["name"] for s in doc["scenarios"]] == [f"lab-seed{SEED}"]
    assert set(doc["methods"]) == set(METHODS)
    for figures in doc["methods"].values():
        assert {"event_f1", "precision", "recall", "qa_event", "qa_freq", "tokens", "seconds"} <= set(figures)
    assert doc["methods"]["geometric"]["qa_event"] is None
    assert doc["methods"]["geometric"]["qa_freq"] is None
    assert doc["paper"]["full"] == {"event_f1": 0.91, "qa_event": 0.82, "qa_freq": 0.6}


def test_table_lists_ours_beside_the_papers_numbers(evaluation: Evaluation) -> None:
    table = format_tables(evaluation)
    assert "Main results" in table and "Ablation" in table
    assert "0.910" in table and "0.140" in table and "0.615" in table and "0.630" in table
    geometric = next(line for line in table.splitlines() if line.startswith("Geometric only"))
    assert geometric.split("(best of sweep)")[1].split()[2] == "N/A"


def test_cli_writes_the_json_summary(scenario_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "eval.json"
    assert main(["eval", str(scenario_dir), "--method", "geometric", "--json", str(out)]) == 0
    assert "Geometric only" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert list(doc["methods"]) == ["geometric"]


def test_a_folder_without_ground_truth_is_refused_with_its_name(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="ground_truth.json"):
        load_scenario(tmp_path)
    assert main(["eval", str(tmp_path)]) == 1


# -- the geometric baseline ----------------------------------------------------------------------------------------


def _doc(
    index: int, observations: list[tuple[str, str, list[float]]], boxes: list[list[float]] | None = None
) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "schema": "ltmem.session/v1",
        "environment": "toy",
        "session": {"index": index},
        "observations": [{"id": i, "label": label, "centroid": c} for i, label, c in observations],
    }
    if boxes is not None:
        doc["coverage"] = {"boxes": boxes}
    return doc


def _events(export: dict[str, Any]) -> list[tuple[str, int, str]]:
    labels = {t["track_id"]: t["label"] for t in export["tracks"]}
    return [(labels[e["track_id"]], e["session"], e["type"]) for e in export["events"] if e["type"] != "NONE"]


def test_geometric_baseline_calls_noise_none_and_a_far_displacement_a_move() -> None:
    export = geometric_export(
        [
            _doc(1, [("1/a", "chair", [0, 0, 0]), ("1/b", "mug", [3, 0, 0])]),
            _doc(2, [("2/a", "chair", [0.2, 0, 0]), ("2/b", "mug", [5, 0, 0])]),
        ]
    )
    assert _events(export) == [("chair", 1, "APPEAR"), ("mug", 1, "APPEAR"), ("mug", 2, "MOVE")]
    assert [t["observation_ids"] for t in export["tracks"]] == [["1/a", "2/a"], ["1/b", "2/b"]]


def test_geometric_baseline_forgets_what_left_so_a_return_is_a_new_appear() -> None:
    export = geometric_export(
        [
            _doc(1, [("1/a", "mug", [0, 0, 0])]),
            _doc(2, []),
            _doc(3, [("3/a", "mug", [0, 0, 0])]),
        ]
    )
    assert _events(export) == [("mug", 1, "APPEAR"), ("mug", 2, "DISAPPEAR"), ("mug", 3, "APPEAR")]
    assert len(export["tracks"]) == 2


def test_geometric_baseline_keeps_objects_outside_the_coverage() -> None:
    export = geometric_export(
        [
            _doc(1, [("1/a", "mug", [0, 0, 0])]),
            _doc(2, [], boxes=[[5, 5, -1, 6, 6, 1]]),
            _doc(3, [("3/a", "mug", [0.1, 0, 0])]),
        ]
    )
    assert _events(export) == [("mug", 1, "APPEAR")]


# -- metric definitions ----------------------------------------------------------------------------------------------


TRUTH = {
    "environment": "toy",
    "observations": {"1/a": "A", "2/a": "A", "3/a": "A", "1/b": "B", "2/b": "B"},
    "events": [
        {"object": "A", "session": 1, "type": "APPEAR"},
        {"object": "B", "session": 1, "type": "APPEAR"},
        {"object": "A", "session": 3, "type": "MOVE"},
        {"object": "B", "session": 3, "type": "DISAPPEAR"},
    ],
}


def test_event_score_maps_tracks_by_majority_and_compares_event_sets() -> None:
    export = {
        "tracks": [
            {"track_id": "T1", "observation_ids": ["1/a", "2/a", "2/b"]},  # majority A
            {"track_id": "T2", "observation_ids": ["1/b"]},
            {"track_id": "T3", "observation_ids": ["3/a"]},  # a fragment of A
        ],
        "events": [
            {"track_id": "T1", "session": 1, "type": "APPEAR"},
            {"track_id": "T2", "session": 1, "type": "APPEAR"},
            {"track_id": "T2", "session": 2, "type": "NONE"},  # not scored
            {"track_id": "T3", "session": 3, "type": "APPEAR"},  # spurious (A, 3, APPEAR)
            {"track_id": "T2", "session": 3, "type": "DISAPPEAR"},
        ],
    }
    score = metrics.event_score(export, TRUTH)
    assert (score.true_positives, score.predicted, score.actual) == (3, 4, 4)
    assert score.precision == pytest.approx(0.75) and score.recall == pytest.approx(0.75)
    assert score.f1 == pytest.approx(0.75)
    assert score.missed == (("A", 3, "MOVE"),)
    assert score.spurious == (("A", 3, "APPEAR"),)
    ids = metrics.identity_scores(export, TRUTH)
    assert ids["purity"] == pytest.approx(4 / 5)  # 2/b sits in A's track
    assert ids["fragmentation"] == pytest.approx((2 + 2) / 2)  # A in T1, T3; B in T1, T2


def test_positions_match_within_0_3_m_and_track_ids_are_not_compared() -> None:
    expected = {"session": 6, "event": "MOVE", "from": [0.0, 0.0, 0.0], "to": [1.0, 2.0, 0.5]}
    assert metrics.values_match({**expected, "to": [1.2, 2.2, 0.5]}, expected)  # 0.283 m
    assert not metrics.values_match({**expected, "to": [1.25, 2.2, 0.5]}, expected)  # 0.32 m
    assert not metrics.values_match({**expected, "event": "NONE"}, expected)
    assert not metrics.values_match({**expected, "from": None}, expected)
    most = {"object": "brown basket", "track_id": None, "count": 5}
    assert metrics.values_match({"object": "brown basket", "track_id": "T0004", "count": 5}, most)
    assert not metrics.values_match({"object": "brown basket", "track_id": "T0004", "count": 4}, most)
    assert not metrics.values_match({"value": 1}, {"value": True})
    assert metrics.values_match({"count": 2.0}, {"count": 2})


def test_an_answer_counts_when_it_matches_any_accepted_answer_and_none_is_wrong() -> None:
    item = {
        "id": "q1",
        "type": "most_stable",
        "answer": {"object": "fridge", "track_id": None, "count": 0},
        "accept": [{"object": "sofa", "track_id": None, "count": 0}],
    }
    assert metrics.answer_correct({"object": "sofa", "track_id": "T1", "count": 0}, item)
    assert not metrics.answer_correct({"object": "lamp", "track_id": "T1", "count": 0}, item)
    assert not metrics.answer_correct(None, item)


def test_qa_scores_split_questions_into_event_frequency_live_and_statistics() -> None:
    items = [
        {"id": "e1", "type": "first_appearance", "answer": {"session": 3}},
        {"id": "e2", "type": "moved_at", "answer": {"value": True}},
        {"id": "f1", "type": "move_count", "answer": {"count": 2}},
        {"id": "l1", "type": "landmark", "answer": {"value": True}},
    ]
    scores = metrics.qa_scores(items, {"e1": {"session": 3}, "e2": {"value": False}, "f1": {"count": 2}})
    assert scores["qa_event"].accuracy == pytest.approx(0.5)
    assert scores["qa_freq"].accuracy == 1.0
    assert scores["qa_live"].accuracy == 0.0  # unanswered
    assert scores["qa_stats"].accuracy is None  # no such question


def test_pooled_figures_sum_counts_across_scenarios_before_the_ratios(evaluation: Evaluation) -> None:
    run = evaluation.runs_of("full")[0]
    twice = pooled([run, run])
    once = pooled([run])
    assert twice["event_f1"] == pytest.approx(once["event_f1"])
    assert twice["events"]["actual"] == 2 * once["events"]["actual"]


def test_scripted_endpoint_answers_the_llm_judge_by_its_rule_and_counts_tokens() -> None:
    from ltmem.evals.llm_endpoint import ScriptedJudgeEndpoint
    from ltmem.llm.client import LlmClient, LlmConfig
    from ltmem.llm.judge import LlmJudge
    from ltmem.memory.judge import CandidateEvidence, JudgeCase
    from ltmem.models import Decision

    def case(score: float, feature: float) -> JudgeCase:
        c = CandidateEvidence("T1", "mug", 0.9, 1.0, feature, 0.9, 1.0, score, 0.2, 1, 0.3)
        return JudgeCase("toy", 2, "2/a", "mug", "T1", (c,))

    with ScriptedJudgeEndpoint() as endpoint, LlmClient(LlmConfig(base_url=endpoint.base_url)) as client:
        judge = LlmJudge(client)
        match = judge.decide(case(0.65, 0.8))
        assert (match.decision, match.track_id) == (Decision.MATCH, "T1")
        assert match.tokens_prompt > 0 and match.tokens_completion > 0
        assert judge.decide(case(0.40, 0.8)).decision is Decision.NEW_TRACK
        assert judge.decide(case(0.55, 0.8)).decision is Decision.HOLD
        assert judge.decide(case(0.65, 0.1)).decision is Decision.HOLD
        assert len(endpoint.requests) == 4


def test_scripted_verdict_follows_the_reasoning_layers_rules_not_copied_thresholds() -> None:
    from dataclasses import asdict

    from ltmem.config import ReidConfig
    from ltmem.evals.llm_endpoint import judge_verdict
    from ltmem.memory.judge import CandidateEvidence

    def candidate(score: float, feature: float, weight: float) -> dict[str, object]:
        return asdict(CandidateEvidence("T1", "mug", 0.9, 1.0, feature, 0.9, 1.0, score, 0.2, 1, 0.3, weight))

    assert judge_verdict(candidate(0.65, 0.45, 1.0))["decision"] == "HOLD"  # appearance: more likely another object
    assert judge_verdict(candidate(0.65, 0.1, 0.0)) == {  # appearance uninformative here: the score decides
        "decision": "MATCH",
        "track_id": "T1",
        "reason": "score 0.65 supports the proposed track",
    }
    stricter = ReidConfig(judge_match_score=0.7, judge_new_track_score=0.66)
    assert judge_verdict(candidate(0.65, 0.9, 1.0), stricter)["decision"] == "NEW_TRACK"
    assert judge_verdict(candidate(0.68, 0.9, 1.0), stricter)["decision"] == "HOLD"


def test_qa_scores_by_type_count_each_query_type_asked() -> None:
    items = [
        {"id": "a", "type": "moved_at", "answer": {"value": True}},
        {"id": "b", "type": "moved_at", "answer": {"value": False}},
        {"id": "c", "type": "move_count", "answer": {"count": 2}},
        {"id": "x", "type": "not_a_type", "answer": {"value": True}},
    ]
    scores = metrics.qa_scores_by_type(items, {"a": {"value": True}, "b": {"value": True}, "c": {"count": 2}})
    assert {t: (s.correct, s.total) for t, s in scores.items()} == {"moved_at": (1, 2), "move_count": (1, 1)}


def test_per_type_figures_are_pooled_reported_in_json_and_tabled(evaluation: Evaluation) -> None:
    run = evaluation.runs_of("full")[0]
    items = evaluation.scenarios[0].ground_truth["qa"]
    asked = {t: sum(1 for i in items if i["type"] == t) for t in {i["type"] for i in items}}
    once = pooled([run])["qa_by_type"]
    assert {t: v["questions"] for t, v in once.items()} == asked
    for t, v in once.items():
        right = sum(metrics.answer_correct(run.answers.get(i["id"]), i) for i in items if i["type"] == t)
        assert v["correct"] == right
        assert v["accuracy"] == pytest.approx(right / asked[t])
    twice = pooled([run, run])["qa_by_type"]
    assert {t: v["questions"] for t, v in twice.items()} == {t: 2 * n for t, n in asked.items()}
    doc = json.loads(json.dumps(evaluation.to_json()))
    assert doc["methods"]["full"]["qa_by_type"] == json.loads(json.dumps(once))
    assert doc["methods"]["geometric"]["qa_by_type"] is None
    assert doc["scenarios"][0]["results"]["full"]["qa_by_type"] == {t: v["accuracy"] for t, v in sorted(once.items())}
    table = format_tables(evaluation)
    assert "QA per query type" in table
    assert f"{once['moved_at']['correct']}/{once['moved_at']['questions']}" in table
