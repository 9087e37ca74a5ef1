"""Cross-session re-identification rules, on hand-made scenes."""

import numpy as np
from support.scenes import look, obs, session

from ltmem.memory.engine import process_session
from ltmem.memory.reid import _assign
from ltmem.memory.state import EnvironmentState
from ltmem.models import EventType


def run(*sessions):  # type: ignore[no-untyped-def]
    state = EnvironmentState("room")
    outcomes = []
    for s in sessions:
        out = process_session(state, s)
        state = out.state
        outcomes.append(out)
    return state, outcomes


def track_of(outcome, oid):  # type: ignore[no-untyped-def]
    return next(o.track_id for o in outcome.observations if o.observation_id == oid)


def test_twins_with_the_same_label_and_look_keep_their_identities() -> None:
    twin = look(1)
    s1 = session(1, [obs("a1", "chair", (0, 0, 0.4), twin), obs("b1", "chair", (3, 0, 0.4), twin)])
    # Listed in the other order, with noise: identity must follow place, not file order.
    s2 = session(2, [obs("b2", "chair", (3.05, 0.02, 0.4), twin), obs("a2", "chair", (0.03, -0.04, 0.4), twin)])
    state, (o1, o2) = run(s1, s2)
    assert track_of(o2, "a2") == track_of(o1, "a1")
    assert track_of(o2, "b2") == track_of(o1, "b1")
    assert {e.type for e in o2.events} == {EventType.NONE}


CONTEXT = ["printer", "sofa", "fridge", "desk", "shelf", "box", "box", "box", "box", "box"]


def context(index: int) -> list[dict]:  # type: ignore[type-arg]
    """Static objects seen in every session, five of one label that look different: what the calibration learns
    from (the same object looks alike from session to session; objects of one label look apart)."""
    return [
        obs(f"c{k}-{index}", n, (4.0 + 2 * k, 3.0, 0.5), look(100 + 17 * index + k, like=look(50 + k), cos=0.97))
        for k, n in enumerate(CONTEXT)
    ]


def test_an_object_moves_while_another_of_its_label_appears_in_its_old_place() -> None:
    red, blue = look(2), look(3)
    history = [session(k, [obs(f"red{k}", "chair", (0, 0, 0.4), red), *context(k)]) for k in (1, 2, 3)]
    s4 = session(
        4, [obs("blue4", "chair", (0, 0.05, 0.4), blue), obs("red4", "chair", (2.5, 1.0, 0.4), red), *context(4)]
    )
    _, outs = run(*history, s4)
    red_track, o4 = track_of(outs[0], "red1"), outs[3]
    assert track_of(o4, "red4") == red_track
    assert track_of(o4, "blue4") != red_track
    types = {(e.track_id, e.type) for e in o4.events}
    assert (red_track, EventType.MOVE) in types
    assert (track_of(o4, "blue4"), EventType.APPEAR) in types


def test_before_appearance_is_calibrated_place_decides_a_swap_in_place() -> None:
    # Two sessions, no history: nothing shows yet that looks tell objects apart here, so the chair in the old
    # place keeps the identity (as label and geometry alone would), rather than trusting an uncalibrated cosine.
    red, blue = look(2), look(3)
    s1 = session(1, [obs("red1", "chair", (0, 0, 0.4), red)])
    s2 = session(2, [obs("blue2", "chair", (0, 0.05, 0.4), blue), obs("red2", "chair", (2.5, 1.0, 0.4), red)])
    _, (o1, o2) = run(s1, s2)
    assert track_of(o2, "blue2") == track_of(o1, "red1")


def test_assignment_is_globally_consistent_not_first_come() -> None:
    # o_x is listed first and fits A fairly; o_y fits A far better. First-come matching would give A to
    # o_x and make o_y a new track; the one-to-one assignment maximises the total and gives A to o_y.
    a, b = look(4), look(5)
    mid = look(6, like=a, cos=0.85)
    s1 = session(1, [obs("A1", "box", (0, 0, 0), a), obs("B1", "box", (1, 0, 0), b)])
    s2 = session(2, [obs("x2", "box", (0.5, 0, 0), look(7, like=mid, cos=0.99)), obs("y2", "box", (0.02, 0, 0), a)])
    _, (o1, o2) = run(s1, s2)
    assert track_of(o2, "y2") == track_of(o1, "A1")
    assert track_of(o2, "x2") != track_of(o1, "A1")


def test_a_different_label_is_not_matched_on_place_and_an_uncalibrated_look() -> None:
    v = look(8)
    _, (o1, o2) = run(session(1, [obs("a", "mug", (0, 0, 0), v)]), session(2, [obs("b", "cup holder", (0, 0, 0), v)]))
    assert track_of(o2, "b") != track_of(o1, "a")
    assert sorted(e.type for e in o2.events) == [EventType.APPEAR, EventType.DISAPPEAR]


def test_a_different_look_in_the_same_place_is_a_new_track_once_looks_are_calibrated() -> None:
    history = [session(k, [obs(f"a{k}", "bag", (1, 1, 0), look(9)), *context(k)]) for k in (1, 2, 3)]
    _, outs = run(*history, session(4, [obs("b", "bag", (1, 1, 0), look(10)), *context(4)]))
    assert track_of(outs[3], "b") != track_of(outs[0], "a1")
    cal = outs[2].state.calibration.fit()  # what session 4 was scored with
    assert cal.informativeness > 0.5 and cal.posterior(0.97) > 0.9 > 0.1 > cal.posterior(0.1)
    record = next(o for o in outs[3].observations if o.observation_id == "b")
    bag = next(c for c in record.evidence["candidates"] if c["track_id"] == track_of(outs[0], "a1"))
    assert record.evidence["rule"] == "no admissible candidate" and bag["vetoed"] and bag["E3"] < 0.1


def renamed(fourth: list[dict], suitcase: bool = False) -> tuple:  # type: ignore[type-arg]
    """Three sessions of a backpack (with a suitcase of the same look beside it), and what calibrates appearance;
    then a fourth session."""

    def seen(k: int) -> list[dict]:  # type: ignore[type-arg]
        twin = [obs(f"sc{k}", "suitcase", (1.4, 1, 0.2), look(23, like=look(20), cos=0.97))] if suitcase else []
        return [obs(f"bp{k}", "backpack", (1, 1, 0.2), look(20)), *twin, *context(k)]

    return run(*[session(k, seen(k)) for k in (1, 2, 3)], session(4, [*fourth, *context(4)]))


def test_an_object_renamed_in_place_keeps_its_track_when_its_look_says_so() -> None:
    # "rucksack" shares no key with "backpack" and, without a text model, is not compatible with it: the label alone
    # would make a new track and the backpack disappear. Place and calibrated appearance say it is the backpack.
    state, outs = renamed([obs("rs4", "rucksack", (1.05, 1, 0.2), look(21, like=look(20), cos=0.97))])
    backpack = track_of(outs[0], "bp1")
    assert track_of(outs[3], "rs4") == backpack
    assert {e.type for e in outs[3].events if e.track_id == backpack} == {EventType.NONE}
    assert state.tracks[backpack].label == "backpack"
    record = next(o for o in outs[3].observations if o.observation_id == "rs4")
    assert record.evidence["relabelled"]["track_id"] == backpack


def test_an_object_renamed_in_the_second_session_keeps_its_track() -> None:
    # One session of history: the second's eight objects in place are all the positives there are, well apart from
    # objects of other labels. The AUC's lower bound trusts that separation (relabelling needs informativeness
    # 0.5); a shrinkage by the number of positives waited for about eleven, and the backpack disappeared while a
    # "rucksack" appeared on its spot.
    things = ["printer", "sofa", "fridge", "desk", "shelf", "lamp", "plant", "bin"]

    def room(k: int) -> list[dict]:  # type: ignore[type-arg]
        return [
            obs(f"{n}{k}", n, (4.0 + 2 * j, 3.0, 0.5), look(100 + 17 * k + j, like=look(50 + j), cos=0.97))
            for j, n in enumerate(things)
        ]

    rucksack = obs("rs2", "rucksack", (1.05, 1, 0.2), look(21, like=look(20), cos=0.97))
    state, outs = run(
        session(1, [obs("bp1", "backpack", (1, 1, 0.2), look(20)), *room(1)]), session(2, [rucksack, *room(2)])
    )
    assert state.calibration.fit().informativeness < 0.5 <= state.calibration.fit_across_labels().informativeness
    assert track_of(outs[1], "rs2") == track_of(outs[0], "bp1")


def test_a_renamed_track_answers_to_its_other_name_in_later_sessions() -> None:
    # Once re-identified as "rucksack", the backpack is a candidate for rucksacks anywhere: carried 2.5 m off (far
    # beyond where a label that compatibility does not relate is considered), it is a move, not a new object.
    state, outs = renamed([obs("rs4", "rucksack", (1.05, 1, 0.2), look(21, like=look(20), cos=0.97))])
    backpack = track_of(outs[0], "bp1")
    assert state.tracks[backpack].aliases == ("rucksack",) and state.tracks[backpack].label == "backpack"
    out = process_session(state, session(5, [obs("rs5", "rucksack", (3.5, 1, 0.2), look(20)), *context(5)]))
    assert track_of(out, "rs5") == backpack
    assert {e.type for e in out.events if e.track_id == backpack} == {EventType.MOVE}
    assert out.state.tracks[backpack].aliases == ("rucksack",)


def test_another_label_in_place_with_another_look_is_another_object() -> None:
    _, outs = renamed([obs("rs4", "rucksack", (1.05, 1, 0.2), look(22))])
    backpack = track_of(outs[0], "bp1")
    assert track_of(outs[3], "rs4") != backpack
    assert {e.type for e in outs[3].events if e.track_id == backpack} == {EventType.DISAPPEAR}


def test_a_renamed_object_that_could_be_either_of_two_unseen_tracks_is_neither() -> None:
    # A suitcase of the same look stands beside the backpack, and neither is seen under its own label.
    _, outs = renamed([obs("rs4", "rucksack", (1.2, 1, 0.2), look(21, like=look(20), cos=0.97))], suitcase=True)
    assert track_of(outs[3], "rs4") not in {track_of(outs[0], "bp1"), track_of(outs[0], "sc1")}


DISTINCT = ["printer", "sofa", "fridge", "desk", "shelf", "lamp", "plant", "whiteboard", "table", "microwave"]


def test_a_renamed_object_is_its_own_track_not_the_far_lone_track_of_its_new_name() -> None:
    # A backpack and a rucksack, the rucksack 5.8 m away; in session 4 the rucksack is gone and the backpack is seen
    # in its place as "rucksack". The rucksack's track is the only one of that name, a lone pair whose prior would
    # make the sighting a 5.8 m move against appearance (the room has no look-alikes yet, so no veto). The same
    # place and look under the name it had is the better story: the backpack stays, the rucksack disappears.
    def distinct(k: int) -> list[dict]:  # type: ignore[type-arg]
        return [
            obs(f"c{i}-{k}", n, (4.0 + 2 * i, 3.0, 0.5), look(100 + 17 * k + i, like=look(50 + i), cos=0.97))
            for i, n in enumerate(DISTINCT)
        ]

    def seen(k: int) -> list[dict]:  # type: ignore[type-arg]
        return [obs(f"bp{k}", "backpack", (1, 1, 0.2), look(20)), obs(f"rk{k}", "rucksack", (6, 4, 0.2), look(40))]

    history = [session(k, [*seen(k), *distinct(k)]) for k in (1, 2, 3)]
    renamed_bp = obs("rs4", "rucksack", (1.05, 1, 0.2), look(21, like=look(20), cos=0.97))
    _, outs = run(*history, session(4, [renamed_bp, *distinct(4)]))
    backpack, rucksack = track_of(outs[0], "bp1"), track_of(outs[0], "rk1")
    assert track_of(outs[3], "rs4") == backpack
    events = {(e.track_id, e.type) for e in outs[3].events if e.track_id in (backpack, rucksack)}
    assert events == {(backpack, EventType.NONE), (rucksack, EventType.DISAPPEAR)}


def test_without_embeddings_label_and_geometry_decide() -> None:
    _, (o1, o2) = run(
        session(1, [obs("a", "printer", (0, 0, 0)), obs("b", "plant", (2, 0, 0))]),
        session(2, [obs("c", "plant", (2.1, 0, 0)), obs("d", "printer", (0.05, 0, 0))]),
    )
    assert track_of(o2, "d") == track_of(o1, "a")
    assert track_of(o2, "c") == track_of(o1, "b")


def test_evidence_is_stored_with_each_decision() -> None:
    v = look(11)
    _, (_, o2) = run(session(1, [obs("a", "mug", (0, 0, 0), v)]), session(2, [obs("b", "mug", (0.1, 0, 0), v)]))
    rec = o2.observations[0]
    cand = rec.evidence["candidates"][0]
    assert set(cand) >= {"E1", "E2", "E3", "E4", "E5", "score"}
    assert rec.evidence["rule"] == "clear evidence"
    assert abs(cand["score"] - rec.score) < 1e-6


def alike_boxes(k: int) -> list[dict]:  # type: ignore[type-arg]
    """Five boxes that look all but alike (seen with noise): look-alikes seen apart that keep appearance weak
    here (informativeness below 0.5), with objects of other labels that calibrate it."""
    box = look(60)
    return context(k)[:5] + [
        obs(
            f"b{j}-{k}",
            "box",
            (4.0 + 2 * j, 6.0, 0.5),
            look(300 + 17 * k + j, like=look(70 + j, like=box, cos=0.99), cos=0.9),
        )
        for j in range(5)
    ]


def test_a_renamed_object_is_recognised_where_look_alikes_of_one_label_keep_appearance_weak() -> None:
    # Five boxes that look all but alike (and are seen with noise) keep appearance weak among boxes: their
    # sightings sit as close to the other boxes as to themselves. Against objects of other labels it is clear,
    # and that is the question for a backpack seen in its place as a "rucksack": the other story is another
    # object standing there under its own name, not another box.
    def seen(k: int, bag: dict) -> list[dict]:  # type: ignore[type-arg]
        return [bag, *alike_boxes(k)]

    history = [session(k, seen(k, obs(f"bp{k}", "backpack", (1, 1, 0.2), look(20)))) for k in (1, 2, 3)]
    state, outs = run(*history)
    assert state.calibration.fit().informativeness < 0.5 < state.calibration.of_other_labels().fit().informativeness
    backpack = track_of(outs[0], "bp1")
    same = process_session(
        state, session(4, seen(4, obs("rs4", "rucksack", (1.05, 1, 0.2), look(21, like=look(20), cos=0.97))))
    )
    assert track_of(same, "rs4") == backpack
    other = process_session(state, session(4, seen(4, obs("rs4", "rucksack", (1.05, 1, 0.2), look(22)))))
    assert track_of(other, "rs4") != backpack


def test_a_poor_sighting_in_the_objects_own_place_is_not_ruled_out_by_appearance() -> None:
    # A backpack that calibrated appearance all but rules out, where the backpack stood, in a room whose look-alikes
    # keep appearance weak (the boxes): a bad crop or new light is likelier than a look-alike taking its exact
    # place, so appearance only weighs and place keeps the track (the veto waits for trusted appearance).
    state, outs = run(
        *[session(k, [obs(f"bp{k}", "backpack", (1, 1, 0.2), look(20)), *alike_boxes(k)]) for k in (1, 2, 3)]
    )
    assert state.calibration.fit().informativeness < 0.5
    backpack = track_of(outs[0], "bp1")
    out = process_session(state, session(4, [obs("bp4", "backpack", (1.05, 1, 0.2), look(22)), *alike_boxes(4)]))
    assert track_of(out, "bp4") == backpack
    assert {e.type for e in out.events if e.track_id == backpack} == {EventType.NONE}


def chairs_history(fifth: list[dict], other: bool = True, other_cos: float = 0.97) -> tuple:  # type: ignore[type-arg]
    """A chair (with, if `other`, a second chair 3 m away) seen in sessions 1-3, gone in session 4 while the rest
    is seen; then a fifth session, the second chair in its place at cosine `other_cos` to its look. The context
    calibrates appearance."""
    a, b = look(30), look(31)

    def seen(k: int, chair: bool = True) -> list[dict]:  # type: ignore[type-arg]
        first = [obs(f"a{k}", "chair", (0, 0, 0.4), look(200 + k, like=a, cos=0.97))] if chair else []
        second = [obs(f"b{k}", "chair", (3, 0, 0.4), look(300 + k, like=b, cos=0.97))] if other else []
        return [*first, *second, *context(k)]

    fifth_b = [obs("b5", "chair", (3.02, 0, 0.4), look(305, like=b, cos=other_cos))] if other else []
    sessions = [session(k, seen(k)) for k in (1, 2, 3)] + [session(4, seen(4, chair=False))]
    return run(*sessions, session(5, [*fifth, *fifth_b, *context(5)]))


def test_a_moved_object_seen_poorly_is_judged_as_if_alone_once_the_other_of_its_label_is_matched_in_place() -> None:
    # The chair comes back 3 m away in a poor crop (cosine 0.6 to its own look, as a real frame against another
    # background can be). The other chair, matched in its own place, says nothing against this one having moved:
    # the decision is the one a room with a single chair gets, not a new chair founded on appearance alone.
    back = [obs("a5", "chair", (0, 3, 0.4), look(205, like=look(30), cos=0.6))]
    _, outs = chairs_history(back)
    _, alone = chairs_history(back, other=False)
    assert track_of(outs[4], "a5") == track_of(outs[0], "a1")
    assert track_of(alone[4], "a5") == track_of(alone[0], "a1")
    assert track_of(outs[4], "b5") == track_of(outs[0], "b1")
    mine = {e.type for e in outs[4].events if e.track_id == track_of(outs[0], "a1")}
    assert mine == {e.type for e in alone[4].events if e.track_id == track_of(alone[0], "a1")}
    assert EventType.APPEAR not in {e.type for e in outs[4].events}


def test_the_other_of_its_label_matched_in_place_in_a_poor_crop_also_leaves_a_moved_object_alone() -> None:
    # Both chairs are seen poorly: the moved one 3 m away, the other in its own place at cosine 0.8 to its look,
    # which appearance reads as more likely another chair (so the judge, not the hard rule, matches it). Its place
    # and the lack of any rival still settle it, and the moved chair is judged as in a room with one chair.
    back = [obs("a5", "chair", (0, 3, 0.4), look(205, like=look(30), cos=0.6))]
    _, outs = chairs_history(back, other_cos=0.8)
    _, alone = chairs_history(back, other=False)
    b5 = next(o for o in outs[4].observations if o.observation_id == "b5")
    assert b5.track_id == track_of(outs[0], "b1") and b5.evidence["rule"].startswith("judge")
    assert track_of(outs[4], "a5") == track_of(outs[0], "a1")
    assert track_of(alone[4], "a5") == track_of(alone[0], "a1")
    assert EventType.APPEAR not in {e.type for e in outs[4].events}


def test_the_assignment_gives_up_two_weak_pairs_for_one_strong_one_and_not_the_reverse() -> None:
    # Observation 0 fits track A well; fitting every observation would need 0 -> B and 1 -> A, two weak pairs of
    # a smaller total. The maximum-score assignment keeps 0 -> A and leaves 1 unassigned (a new track)...
    assert _assign({(0, "A"): 0.986, (0, "B"): 0.458, (1, "A"): 0.49}, 2, 0.45) == {0: "A"}
    # ...but where the two pairs together are the likelier story, it makes both.
    assert _assign({(0, "A"): 0.9, (0, "B"): 0.85, (1, "A"): 0.85}, 2, 0.45) == {0: "B", 1: "A"}


def test_the_assignment_weighs_pairs_by_their_odds_not_their_scores() -> None:
    # The authors' Lab-L, vacuum and white board both called 'vacuum': the vacuum's own pair scores 0.95, the swap
    # 0.66 and 0.80. Summed scores (1.46 against 0.95) chose the swap; odds of 2 and 4 against 19 do not.
    assert _assign({(0, "A"): 0.95, (0, "B"): 0.66, (1, "A"): 0.80}, 2, 0.45) == {0: "A"}
    # A pair at reject_score itself (log-odds counted from there: nothing) is still an edge, assigned where
    # nothing competes for it.
    assert _assign({(0, "A"): 0.45, (0, "B"): 0.45, (1, "B"): 0.9}, 2, 0.45) == {0: "A", 1: "B"}


def test_two_poor_sightings_left_for_one_track_are_not_a_lone_pair() -> None:
    # Two chairs far away, both unlike the missing one: which, if either, it is stays for the evidence to say,
    # and it says neither.
    unlike = [obs(f"x{k}", "chair", (k, 3, 0.4), look(400 + k, like=look(30), cos=0.6)) for k in (0, 2)]
    _, outs = chairs_history(unlike)
    first = track_of(outs[0], "a1")
    assert first not in {track_of(outs[4], "x0"), track_of(outs[4], "x2")}


def test_the_top_k_is_asked_of_the_observations_label_pool_not_of_every_track() -> None:
    # A CLIP-like room: every look lies in one narrow cone, so objects of other labels sit at cosine 0.83 to
    # each other. A monitor comes back 3 m from its place in a crop the embedder puts nearer the other monitor
    # (seen in place) and eight objects of other labels than its own track. Asked for the top 5 of every track,
    # retrieval returned no room for it: it was no candidate, founded a track, and the monitor DISAPPEARed. Asked
    # of the two monitors, it is a candidate, and once the other monitor is matched in place, a lone pair.
    rng = np.random.default_rng(7)

    def unit(v: np.ndarray) -> list[float]:
        return [round(float(x), 6) for x in v / np.linalg.norm(v)]

    axis = np.eye(16)
    cone = [np.asarray(unit(axis[0] + 0.45 * axis[k])) for k in range(16)]

    def noisy(v: np.ndarray) -> list[float]:
        return unit(v + 0.03 * rng.normal(size=16))

    names = ["printer", "sofa", "fridge", "desk", "shelf", "lamp", "bin", "plant"]

    def seen(k: int, moved: list[float] | None = None) -> list[dict]:  # type: ignore[type-arg]
        rest = [obs(f"{n}{k}", n, (4.0 + 1.5 * j, 3.0, 0.5), noisy(cone[2 + j])) for j, n in enumerate(names)]
        first = obs(f"a{k}", "monitor", (0, 3, 0.9) if moved else (0, 0, 0.9), moved or noisy(cone[12]))
        return [*rest, first, obs(f"b{k}", "monitor", (3, 0, 0.9), noisy(cone[13]))]

    state, outs = run(*[session(k, seen(k)) for k in (1, 2, 3)])
    assert state.calibration.fit().informativeness >= 0.5  # appearance is trusted here, retrieval narrows
    poor = np.asarray(unit(cone[13] + 0.05 * axis[2:10].sum(axis=0) - 0.1 * axis[12]))
    first = track_of(outs[0], "a1")
    own = float(poor @ np.asarray(state.tracks[first].appearance))
    assert sum(float(poor @ np.asarray(t.appearance)) > own for t in state.tracks.values()) >= 5
    out = process_session(state, session(4, seen(4, moved=poor.tolist())))
    rec = next(o for o in out.observations if o.observation_id == "a4")
    assert first in [c["track_id"] for c in rec.evidence["candidates"]]
    assert rec.track_id == first
    assert {e.type for e in out.events if e.track_id == first} == {EventType.MOVE}
    assert EventType.APPEAR not in {e.type for e in out.events}


def test_a_label_pool_larger_than_k_is_searched_itself_when_the_index_top_k_holds_fewer_of_it() -> None:
    # Eight tracks of other labels and one monitor (B) look nearest the sighting; monitor A, the right track, is
    # sixth of every track but second of the six monitors. The index's top 5 holds one monitor: the pool is then
    # searched itself, and A is a candidate (before, trusted appearance narrowed the candidates to B).
    from ltmem.config import Config
    from ltmem.memory.calibration import GRID, Calibration
    from ltmem.memory.labels import LabelMatcher
    from ltmem.memory.reid import ExactRetriever, _candidates
    from ltmem.memory.state import TrackState
    from ltmem.models import Observation, Status

    basis = np.eye(32)

    def at_cos(c: float, j: int) -> np.ndarray:
        return c * basis[0] + np.sqrt(1 - c * c) * basis[j]

    looks = {"B": at_cos(0.95, 1), "A": at_cos(0.5, 2), **{f"M{j}": at_cos(0.3, 3 + j) for j in range(4)}}
    looks |= {f"O{j}": at_cos(0.9, 10 + j) for j in range(8)}
    state = EnvironmentState("room")
    for k, (tid, v) in enumerate(looks.items()):
        label = "sofa" if tid.startswith("O") else "monitor"
        state.tracks[tid] = TrackState(tid, label, 1, 0.5, 0.5, Status.PRESENT, (3.0 * k, 0, 0), 1, v, looks=1)
    calibration = Calibration(
        knots_cos=tuple(GRID), knots_posterior=tuple(0.98 if c > 0.8 else 0.02 for c in GRID), informativeness=0.9
    )
    sighting = Observation(id="s", label="monitor", centroid=(100.0, 0, 0))
    compat = LabelMatcher().groups(["monitor", "sofa"])
    retriever = ExactRetriever(list(state.tracks.values()))
    assert "A" not in [tid for tid, _ in retriever.query(basis[:1], 5)[0]]
    (cands,) = _candidates(state, [sighting], [basis[0]], Config(), retriever, compat, calibration)
    assert "A" in cands and "B" in cands
    assert not {t for t in cands if t.startswith("O")}
    assert len(cands) == 5  # the pool's top k, not all six monitors
