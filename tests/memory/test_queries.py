"""The query side's pure functions over Delta and Meta records (no store): session diffs, disappearances,
presence over a range, a ranking's ties and the nearest object."""

from __future__ import annotations

from types import SimpleNamespace as R

from ltmem.memory import queries as q
from ltmem.models import Event, EventType

E = EventType


def _ev(session: int, kind: EventType, track: str = "T1", at: tuple[float, float, float] | None = (0, 0, 0)) -> Event:
    return Event(environment="e", session=session, track_id=track, type=kind, position=at)


LOG = [
    _ev(1, E.APPEAR),
    _ev(2, E.NONE),
    _ev(3, E.MOVE, at=(1, 0, 0)),
    _ev(3, E.APPEAR, track="T2"),
    _ev(4, E.DISAPPEAR, at=None),
    _ev(5, E.ALIGNMENT_FAILURE, track=None, at=None),
    _ev(6, E.REAPPEAR, at=(2, 0, 0)),
    _ev(7, E.DISAPPEAR, at=None),
]


def test_changes_between_two_sessions_are_grouped_by_type_without_none_or_failures() -> None:
    got = q.changes_between(LOG, 2, 6)
    assert list(got) == [E.APPEAR, E.DISAPPEAR, E.MOVE, E.REAPPEAR]
    assert [(e.session, e.track_id) for e in got[E.APPEAR]] == [(3, "T2")]
    assert [e.session for e in got[E.DISAPPEAR]] == [4]  # S7 is after the range
    assert q.changes_between(LOG, 1, 2) == {}  # a NONE is no change
    assert q.changes_between(LOG, 3, 3) == {}  # after S3 up to S3: nothing


def test_disappearances_and_returns() -> None:
    t1 = [e for e in LOG if e.track_id == "T1"]
    assert q.disappearances(t1) == ([4, 7], [6])
    assert q.disappearances([_ev(1, E.APPEAR)]) == ([], [])


def test_presence_over_a_range_follows_the_log() -> None:
    t1 = [e for e in LOG if e.track_id == "T1"]
    assert q.presence_over(t1, [2, 3, 4, 5, 6, 7]) == ([2, 3, 6], [4, 5, 7])
    assert q.presence_over([_ev(3, E.APPEAR)], [1, 2, 3]) == ([3], [1, 2])  # not yet there


def test_a_ranking_states_every_tie_of_its_leader() -> None:
    ranked = [R(n=3, id="a"), R(n=3, id="b"), R(n=2, id="c")]
    assert [r.id for r in q.tied_leaders(ranked, lambda r: r.n)] == ["a", "b"]
    assert q.tied_leaders([], lambda r: r) == []
    assert q.session_leaders({1: 5, 2: 8, 3: 8, 4: 1}, most=True) == [2, 3]
    assert q.session_leaders({1: 5, 2: 8, 3: 8, 4: 1}, most=False) == [4]
    tracks = [R(track_id="T2", move_count=0), R(track_id="T1", move_count=0), R(track_id="T3", move_count=2)]
    moves, fewest = q.fewest_moves(tracks)
    assert moves == 0 and [t.track_id for t in fewest] == ["T1", "T2"]
    assert q.fewest_moves([]) == (None, [])


def test_the_nearest_placed_record() -> None:
    others = [R(name="far", p=(9, 0, 0)), R(name="unplaced", p=None), R(name="near", p=(1, 1, 0))]
    assert q.nearest((0, 0, 0), others, lambda r: r.p).name == "near"
    assert q.nearest((0, 0, 0), [R(p=None)], lambda r: r.p) is None


def test_a_phrase_narrows_several_candidates() -> None:
    import pytest

    from ltmem.errors import InputError
    from ltmem.memory.candidates import narrowed, nearest_static, parse_narrowing

    def track(tid: str, label: str, at: tuple[float, float, float] | None, moves: int = 0) -> R:
        return R(track_id=tid, label=label, position=at, hypotheses=None, move_count=moves)

    a, b = track("T0001", "bag", (0, 0, 0)), track("T0002", "bag", (9, 0, 0), moves=1)
    sofa, desk = track("T3", "sofa", (1, 0, 0)), track("T4", "desk", (8, 1, 0))
    assert narrowed([a, b], parse_narrowing("T0002")) == [b]  # type: ignore[arg-type]
    assert narrowed([a, b], parse_narrowing("the other")) == [b]  # type: ignore[arg-type]
    assert narrowed([a, b], parse_narrowing("the one that moved")) == [b]  # type: ignore[arg-type]
    near = parse_narrowing("near the desk")
    assert near is not None and near.anchor == "desk" and narrowed([a, b], near, [desk]) == [b]
    assert narrowed([a, b], near, [track("T5", "desk", None)]) == []  # an anchor never placed
    assert parse_narrowing(None) is None and parse_narrowing("  ") is None
    with pytest.raises(InputError, match="cannot narrow by 'the blue one'"):
        parse_narrowing("the blue one")
    assert nearest_static(a, [a, b, sofa, desk], lambda t: True) == "sofa"  # another label, the nearest
    assert nearest_static(b, [a, b, sofa, desk], lambda t: t.label != "desk") == "sofa"  # only static ones
    assert nearest_static(track("T6", "bag", None), [sofa], lambda t: True) is None
