"""Change detection, the update policy and the structural integrity check."""

import numpy as np
from support.scenes import look, obs, session

from ltmem.config import ChangeConfig, Config
from ltmem.memory.engine import process_session
from ltmem.memory.policy import motion_tolerance_m, plausible_residuals
from ltmem.memory.queries import environment_sigma_m
from ltmem.memory.state import EnvironmentState
from ltmem.models import Action, EventType, Status

ROOM = [[-10, -10, -10, 10, 10, 10]]
LEFT_HALF = [[-10, -10, -10, 0, 10, 10]]


def run(*sessions, config=None):  # type: ignore[no-untyped-def]
    state = EnvironmentState("room")
    outs = []
    for s in sessions:
        out = process_session(state, s, config=config or Config())
        state = out.state
        outs.append(out)
    return state, outs


def events_of(outs, track_id):  # type: ignore[no-untyped-def]
    return [(e.session, e.type) for o in outs for e in o.events if e.track_id == track_id]


def only_track(state, label):  # type: ignore[no-untyped-def]
    (t,) = [t for t in state.tracks.values() if t.label == label]
    return t


def test_not_seen_where_the_session_looked_is_a_disappearance() -> None:
    mug = look(1)
    state, outs = run(
        session(1, [obs("m1", "mug", (2, 0, 0), mug)], coverage=ROOM),
        session(2, [], coverage=ROOM),
    )
    t = only_track(state, "mug")
    assert events_of(outs, t.track_id) == [(1, EventType.APPEAR), (2, EventType.DISAPPEAR)]
    assert t.status is Status.ABSENT


def test_not_seen_where_the_session_did_not_look_is_unobserved_not_gone() -> None:
    mug = look(1)
    state, outs = run(
        session(1, [obs("m1", "mug", (2, 0, 0), mug)], coverage=ROOM),
        session(2, [], coverage=LEFT_HALF),
        session(3, [obs("m3", "mug", (2.02, 0, 0), mug)], coverage=ROOM),
    )
    t = only_track(state, "mug")
    assert outs[1].state.tracks[t.track_id].status is Status.UNOBSERVED
    assert outs[1].actions[t.track_id] is Action.HOLD
    assert events_of(outs, t.track_id) == [(1, EventType.APPEAR), (3, EventType.NONE)]


def test_a_return_after_disappearance_is_a_reappear_wherever_it_is() -> None:
    bag = look(2)
    state, outs = run(
        session(1, [obs("b1", "tote bag", (1, 1, 0), bag)]),
        session(2, []),
        session(3, [obs("b3", "tote bag", (4, 2, 0), bag)]),
    )
    t = only_track(state, "tote bag")
    assert events_of(outs, t.track_id)[-1] == (3, EventType.REAPPEAR)
    assert t.position == (4, 2, 0)


def test_noise_within_the_tolerance_of_a_static_object_is_no_change_but_a_volatile_object_moves() -> None:
    fridge, mug = look(3), look(4)
    s = [session(1, [obs("f1", "fridge", (0, 0, 1), fridge), obs("m1", "mug", (3, 0, 1), mug)])]
    s.append(session(2, [obs("f2", "fridge", (0.7, 0, 1), fridge), obs("m2", "mug", (3.7, 0, 1), mug)]))
    state, outs = run(*s)
    assert events_of(outs, only_track(state, "fridge").track_id)[-1] == (2, EventType.NONE)
    assert events_of(outs, only_track(state, "mug").track_id)[-1] == (2, EventType.MOVE)


def test_a_fixed_threshold_cannot_tell_the_two_apart() -> None:
    fridge, mug = look(3), look(4)
    s = [session(1, [obs("f1", "fridge", (0, 0, 1), fridge), obs("m1", "mug", (3, 0, 1), mug)])]
    s.append(session(2, [obs("f2", "fridge", (0.7, 0, 1), fridge), obs("m2", "mug", (3.7, 0, 1), mug)]))
    state, outs = run(*s, config=Config(use_volatility=False, use_multi_hypothesis=False))
    assert events_of(outs, only_track(state, "fridge").track_id)[-1] == (2, EventType.MOVE)


def test_a_static_object_seen_far_away_once_is_multi_hypothesis_then_noise() -> None:
    printer = look(5)
    state, outs = run(
        session(1, [obs("p1", "printer", (0, 0, 0), printer)]),
        session(2, [obs("p2", "printer", (1.2, 0, 0), printer)]),
        session(3, [obs("p3", "printer", (0.05, 0, 0), printer)]),
    )
    t = only_track(state, "printer")
    assert outs[1].actions[t.track_id] is Action.MULTI_HYPOTHESIS
    assert len(outs[1].state.tracks[t.track_id].hypotheses) == 2
    assert outs[1].events == []  # the decision waits
    assert events_of(outs, t.track_id) == [(1, EventType.APPEAR), (2, EventType.NONE), (3, EventType.NONE)]
    assert t.move_count == 0 and not t.hypotheses


def test_a_static_object_that_stays_in_its_new_place_is_promoted_and_the_move_dated_to_its_first_sighting() -> None:
    printer = look(5)
    state, outs = run(
        session(1, [obs("p1", "printer", (0, 0, 0), printer)]),
        session(2, [obs("p2", "printer", (1.3, 0, 0), printer)]),
        session(3, [obs("p3", "printer", (1.35, 0, 0), printer)]),
    )
    t = only_track(state, "printer")
    moves = [e for o in outs for e in o.events if e.type is EventType.MOVE]
    assert [(e.session, e.decided_session) for e in moves] == [(2, 3)]
    assert t.move_count == 1
    assert abs(t.position[0] - 1.325) < 1e-6


def test_a_misaligned_session_is_held_whole_and_changes_nothing_else() -> None:
    names = ["fridge", "sofa", "printer", "shelf"]
    looks = {n: look(10 + i) for i, n in enumerate(names)}
    places = {n: (float(i), float(i % 2), 0.5) for i, n in enumerate(names)}
    s1 = session(1, [obs(f"{n}1", n, places[n], looks[n]) for n in names])
    s2 = session(2, [obs(f"{n}2", n, places[n], looks[n]) for n in names])
    shifted = {n: (p[0] + 0.6, p[1] + 0.3, p[2]) for n, p in places.items()}
    s3 = session(3, [obs(f"{n}3", n, shifted[n], looks[n]) for n in names] + [obs("new3", "mug", (5, 5, 0), look(99))])
    s4 = session(4, [obs(f"{n}4", n, places[n], looks[n]) for n in names])
    state, outs = run(s1, s2, s3, s4)
    held = outs[2]
    assert held.record.held and held.record.anchor_displacement_m > 0.3
    assert [e.type for e in held.events] == [EventType.ALIGNMENT_FAILURE]
    assert held.state.tracks.keys() == outs[1].state.tracks.keys()
    for tid, t in held.state.tracks.items():
        before = outs[1].state.tracks[tid]
        assert (t.position, t.volatility, t.status) == (before.position, before.volatility, before.status)
    assert all(o.track_id is None for o in held.observations)
    assert {e.type for e in outs[3].events} == {EventType.NONE}


def test_one_anchor_that_really_moved_does_not_hold_the_session() -> None:
    names = ["fridge", "sofa", "printer", "shelf", "desk"]
    looks = {n: look(20 + i) for i, n in enumerate(names)}
    places = {n: (float(i), 0.0, 0.5) for i, n in enumerate(names)}
    s1 = session(1, [obs(f"{n}1", n, places[n], looks[n]) for n in names])
    moved = dict(places, sofa=(1.0, 3.0, 0.5))
    s2 = session(2, [obs(f"{n}2", n, moved[n], looks[n]) for n in names])
    _, outs = run(s1, s2)
    assert not outs[1].record.held


def test_a_static_object_seen_far_beyond_what_noise_explains_moves_at_once() -> None:
    printer = look(5)
    state, outs = run(
        session(1, [obs("p1", "printer", (0, 0, 0), printer)]),
        session(2, [obs("p2", "printer", (3.0, 0, 0), printer)]),
    )
    t = only_track(state, "printer")
    assert events_of(outs, t.track_id) == [(1, EventType.APPEAR), (2, EventType.MOVE)]
    assert outs[1].actions[t.track_id] is Action.OVERWRITE


def test_processing_a_session_leaves_the_given_state_untouched() -> None:
    printer, mug = look(5), look(6)
    state, _ = run(
        session(1, [obs("p1", "printer", (0, 0, 0), printer), obs("m1", "mug", (2, 0, 0), mug)]),
        session(2, [obs("p2", "printer", (1.2, 0, 0), printer), obs("m2", "mug", (2, 0, 0), mug)]),
    )
    before = {tid: (repr(t), [h.model_dump() for h in t.hypotheses]) for tid, t in state.tracks.items()}
    process_session(state, session(3, [obs("p3", "printer", (1.25, 0, 0), printer)]))
    after = {tid: (repr(t), [h.model_dump() for h in t.hypotheses]) for tid, t in state.tracks.items()}
    assert after == before


def test_a_track_new_to_an_environment_takes_its_prior_noise_from_the_environments_other_tracks() -> None:
    change = ChangeConfig()
    precise = environment_sigma_m([[0.03, 0.02, 0.04]] * 4)
    wandering = environment_sigma_m([[0.4, 0.3, 0.5]] * 4)
    assert precise is not None and wandering is not None and precise < 0.03 < 0.2 < wandering
    # no history of its own: the environment's noise decides, where the paper's band (0.5-1.0 m) would not
    assert motion_tolerance_m(0.5, change, (), precise) < 0.3 < 0.75 < motion_tolerance_m(0.5, change, (), wandering)
    assert motion_tolerance_m(0.5, change, ()) == 0.75
    # too few tracks with a history of their own: no environment estimate, the band is the prior
    assert environment_sigma_m([[0.03, 0.02]] * 2 + [[0.5]]) is None
    # its own history still outweighs the environment as it grows
    own = [0.3] * 12
    assert abs(motion_tolerance_m(0.5, change, own, precise) - motion_tolerance_m(0.5, change, own)) < 0.25


def test_a_residual_that_the_environment_calls_a_move_does_not_widen_a_tracks_band() -> None:
    change = ChangeConfig()
    # one displacement of 0.6 m, judged no change in a track's first sessions under the paper's band: for an
    # object whose size says 3 cm of noise, it was a move, and it is not taken as the track's noise
    assert plausible_residuals(0.1, change, [0.6], 0.03) == []
    # a sofa's 0.6 m is within what its size says, and a history that wanders as far explains it as well
    assert plausible_residuals(0.1, change, [0.6], 0.2) == [0.6]
    assert plausible_residuals(0.1, change, [0.6, 0.55, 0.5], 0.03) == [0.6, 0.55, 0.5]
    # among small displacements, the lone large one goes
    assert plausible_residuals(0.1, change, [0.04, 0.6, 0.05], 0.03) == [0.04, 0.05]


def test_a_small_object_moved_again_after_a_move_missed_in_its_first_sessions_is_a_move() -> None:
    # label, footprint (m), per-axis centroid noise (m), place: noise grows with size, as with partial views, and
    # the room's typical object is large
    room = [
        ("mug", 0.1, 0.01, (1.0, 1.0, 0.8)),
        ("phone", 0.15, 0.01, (2.0, 1.0, 0.8)),
        ("stapler", 0.2, 0.015, (3.0, 1.0, 0.8)),
        ("table", 1.5, 0.12, (1.0, 4.0, 0.4)),
        ("desk", 1.6, 0.13, (3.0, 6.0, 0.4)),
        ("cabinet", 1.8, 0.14, (6.0, 6.0, 0.9)),
        ("shelf", 2.0, 0.15, (4.0, 4.0, 1.0)),
        ("sofa", 2.2, 0.18, (7.0, 4.0, 0.4)),
    ]

    def seen(k: int, label: str, size: float, sigma: float, at: tuple[float, float, float]) -> dict:  # type: ignore[type-arg]
        wobble = sigma * np.array([(-1) ** k, 0.5 * (-1) ** (k // 2), 0.0])  # about one sigma each way, in turn
        o = obs(f"{label}{k}", label, tuple(float(v) for v in np.asarray(at) + wobble))  # type: ignore[arg-type]
        o["extent"] = [size, size * 0.8, 0.3]
        return o

    head = {1: (6.0, 1.0, 0.8), 2: (6.6, 1.0, 0.8), 4: (6.5, 1.4, 0.8)}  # moves 0.6 m, then 0.4 m; unseen in session 3
    sessions = []
    for k in (1, 2, 3, 4):
        rows = [seen(k, *r) for r in room]
        if k in head:
            rows.append(seen(k, "headphones", 0.2, 0.01, head[k]))
        cover = ROOM if k != 3 else [[-10, -10, -10, 5.5, 10, 10], [6.5, -10, -10, 10, 10, 10]]
        sessions.append(session(k, rows, coverage=cover))
    state, outs = run(*sessions)
    assert all(not o.integrity.held for o in outs)
    t = only_track(state, "headphones")
    # session 2's move fell inside the paper's band (no noise known yet); session 4's, with the environment's
    # noise for objects of its size known, is a move however the track's own first displacement read
    assert events_of(outs, t.track_id) == [(1, EventType.APPEAR), (2, EventType.NONE), (4, EventType.MOVE)]
    for label in ("table", "desk", "cabinet", "shelf", "sofa"):
        assert [e for s, e in events_of(outs, only_track(state, label).track_id) if s > 1] == [EventType.NONE] * 3
