"""The ablations remove one component each: `no-volatility` the volatility-conditioned tolerance,
`no-multi-hypothesis` the competing hypotheses of a stable object."""

from __future__ import annotations

from support.scenes import look, obs, session

from ltmem.config import Config
from ltmem.evals.harness import METHODS, method_config
from ltmem.memory.engine import process_session
from ltmem.memory.state import EnvironmentState
from ltmem.models import Action, EventType


def printer_sessions(displacement_m: float) -> list[object]:
    """A printer (a stable object) seen away from its place once, then back."""
    printer = look(5)
    return [
        session(1, [obs("p1", "printer", (0, 0, 0), printer)]),
        session(2, [obs("p2", "printer", (displacement_m, 0, 0), printer)]),
        session(3, [obs("p3", "printer", (0.05, 0, 0), printer)]),
    ]


def outcome(config: Config, displacement_m: float) -> tuple[Action, list[tuple[int, EventType]]]:
    """The printer's action in session 2 and its events over the three sessions."""
    state = EnvironmentState("room")
    outs = []
    for s in printer_sessions(displacement_m):
        out = process_session(state, s, config=config)  # type: ignore[arg-type]
        state = out.state
        outs.append(out)
    (track,) = state.tracks.values()
    events = [(e.session, e.type) for o in outs for e in o.events if e.track_id == track.track_id]
    return outs[1].actions[track.track_id], events


NOISE = [(1, EventType.APPEAR), (2, EventType.NONE), (3, EventType.NONE)]
THERE_AND_BACK = [(1, EventType.APPEAR), (2, EventType.MOVE), (3, EventType.MOVE)]


def test_each_ablation_is_a_method_with_one_switch_off() -> None:
    assert {"no-volatility", "no-multi-hypothesis"} <= set(METHODS)
    full = method_config("full")
    assert (full.use_volatility, full.use_multi_hypothesis) == (True, True)
    no_vol = method_config("no-volatility")
    assert (no_vol.use_volatility, no_vol.use_multi_hypothesis) == (False, True)
    no_mh = method_config("no-multi-hypothesis")
    assert (no_mh.use_volatility, no_mh.use_multi_hypothesis) == (True, False)


def test_full_waits_on_a_stable_object_seen_away_once_and_resolves_it_as_noise() -> None:
    action, events = outcome(method_config("full"), 1.2)
    assert action is Action.MULTI_HYPOTHESIS and events == NOISE


def test_without_multi_hypothesis_the_same_sighting_is_a_move_there_and_back() -> None:
    action, events = outcome(method_config("no-multi-hypothesis"), 1.2)
    assert action is not Action.MULTI_HYPOTHESIS and events == THERE_AND_BACK


def test_without_volatility_the_fixed_tolerance_still_keeps_hypotheses() -> None:
    # 0.6 m lies beyond the fixed 0.5 m but within 1.4 x of it: the hypotheses wait, as in full
    action, events = outcome(method_config("no-volatility"), 0.6)
    assert action is Action.MULTI_HYPOTHESIS and events == NOISE
    # 1.2 m is beyond 1.4 x the fixed tolerance (full's learned one would call it noise): a move at once
    _, events = outcome(method_config("no-volatility"), 1.2)
    assert events == THERE_AND_BACK


def test_with_both_switches_off_the_old_no_volatility_moves_at_once() -> None:
    config = Config(use_volatility=False, use_multi_hypothesis=False)
    action, events = outcome(config, 0.6)
    assert action is not Action.MULTI_HYPOTHESIS and events == THERE_AND_BACK
