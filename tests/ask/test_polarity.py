"""Which end of a scale a superlative question asks for, composed from its signs (`tools.polarity`): the
embeddings alone hardly tell "the least stable" from "the most stable"."""

from __future__ import annotations

import pytest

from ltmem.tools.polarity import never_moved, resolve, sign


@pytest.mark.parametrize(
    ("question", "expected"),
    [
        ("Which object is the least stable?", "most_moved"),  # staying x least
        ("Which object moves the least?", "most_stable"),  # moving x least
        ("Which object is the least volatile?", "most_stable"),
        ("What is the most reliable object to find in its place?", "most_stable"),
        ("Which object changes place the most?", "most_moved"),
        ("What is the steadiest thing here?", "most_stable"),  # a superlative of its own
        ("Which object almost never moves?", "most_stable"),  # "almost never" is a degree, not a negation
        ("Which object has been moved the fewest times?", "most_stable"),
    ],
)
def test_objects_most_moved_or_most_stable(question: str, expected: str) -> None:
    for winner in ("most_moved", "most_stable"):  # whichever the embeddings picked
        assert resolve(question, winner) == expected


@pytest.mark.parametrize(
    ("question", "expected"),
    [
        ("At which session were the fewest bays free?", "busiest_session"),  # free x fewest
        ("Which session had the most free parking spaces?", "quietest_session"),
        ("Which visit had the fewest parked cars?", "quietest_session"),
        ("When was the car park least busy?", "quietest_session"),
        ("When were the parking spaces almost all occupied?", "busiest_session"),  # spaces said to be taken
        ("When were plenty of bays open?", "quietest_session"),
        ("When is it hardest to park?", "busiest_session"),
        ("When would parking have been easiest?", "quietest_session"),
    ],
)
def test_sessions_busiest_or_quietest(question: str, expected: str) -> None:
    for winner in ("busiest_session", "quietest_session"):
        assert resolve(question, winner) == expected


def test_no_degree_keeps_the_winner_and_other_types_are_left_alone() -> None:
    assert sign("When should I go to find a parking spot?", parking=True) == 0
    assert resolve("When should I go to find a parking spot?", "quietest_session") == "quietest_session"
    assert resolve("Which object is the least stable?", "current_location") == "current_location"


def test_a_negated_move_without_degree_asks_for_the_objects_that_never_moved() -> None:
    assert never_moved("Which items were never relocated?")
    assert resolve("Which items were never relocated?", "most_moved") == "stable_set"
    assert resolve("Which object has never moved?", "most_moved") == "most_stable"  # one object: the steadiest
    assert not never_moved("Which object almost never moves?")
    assert not never_moved("Which object moved the most?")
