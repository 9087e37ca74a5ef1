from ltmem.memory.labels import label_words
from ltmem.memory.volatility import label_prior, stability, update
from ltmem.models import EventType, Stability


def test_a_move_raises_volatility_from_any_starting_value() -> None:
    # The authors' run lowers V on MOVE when V < 0.5; Eq. (1) read correctly must not.
    for v in (0.02, 0.1, 0.3, 0.49, 0.5, 0.7, 0.95):
        assert update(v, EventType.MOVE) > v


def test_sitting_still_lowers_volatility_and_stays_inside_bounds() -> None:
    v = 0.9
    for _ in range(50):
        nv = update(v, EventType.NONE)
        assert nv <= v
        v = nv
    assert v == 0.02
    for _ in range(50):
        v = update(v, EventType.MOVE)
    assert v == 0.98


def test_appear_carries_no_evidence() -> None:
    assert update(0.37, EventType.APPEAR) == 0.37


def test_label_priors_prefer_the_longest_matching_class() -> None:
    assert label_prior("Printer") < 0.1
    assert label_prior("scissors") == label_prior("scissor") > 0.6
    assert label_prior("office chair") != label_prior("chair")
    assert label_prior("plant with white pot") == label_prior("plant")
    assert label_prior("zorblax") == 0.3
    assert label_words("  Scissors ") == "scissor"


def test_stability_classes() -> None:
    assert stability(0.05) is Stability.STATIC
    assert stability(0.4) is Stability.SEMI_STATIC
    assert stability(0.9) is Stability.VOLATILE


def test_event_types_accept_the_papers_spellings() -> None:
    assert EventType("RE-APPEAR") is EventType.REAPPEAR
    assert EventType("re-appear") is EventType.REAPPEAR
    assert EventType("move") is EventType.MOVE
    assert EventType("alignment failure") is EventType.ALIGNMENT_FAILURE
