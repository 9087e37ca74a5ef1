"""One label key everywhere, and label compatibility through the shipped text model."""

import pytest

from ltmem.memory.labels import LabelMatcher, label_key, label_words
from ltmem.memory.queries import label_key as query_label_key
from ltmem.memory.volatility import label_prior


@pytest.mark.parametrize(
    ("a", "b"),
    [
        ("FRIDGE", "fridge"),
        ("boxes", "box"),
        ("white board", "whiteboard"),
        ("The White-Boards", "whiteboard"),
        ("  Trash   Bins ", "trash bin"),
        ("scissors", "scissor"),
        ("benches", "bench"),
        ("batteries", "battery"),
    ],
)
def test_variants_of_case_spacing_and_plural_share_one_key(a: str, b: str) -> None:
    assert label_key(a) == label_key(b)


def test_the_query_side_and_the_prior_use_the_same_key() -> None:
    assert query_label_key("Boxes") == label_key("boxes") == "box"
    assert label_prior("FRIDGES") == label_prior("fridge") < 0.1
    assert label_words("glass") == "glass" and label_words("cactus") == "cactus"


def test_without_a_text_model_keys_and_specific_forms_decide() -> None:
    m = LabelMatcher()
    assert m.compatible("Sofa", "sofas")
    assert m.compatible("chair", "office chair") and m.compatible("trash bin", "bin")
    assert not m.compatible("green chair", "red chair")  # colours disagree
    assert not m.compatible("couch", "sofa")  # a synonym needs the text model
    assert m.compatible("plant with white pot", "plant") and m.compatible("white chair near trashbin", "chair")


@pytest.fixture(scope="module")
def matcher() -> LabelMatcher:
    from ltmem.tools.embedding import label_similarity

    return LabelMatcher(label_similarity)


SYNONYMS = [
    ("couch", "sofa"),
    ("trash bin", "trash can"),
    ("trash bin", "garbage bin"),
    ("fridge", "refrigerator"),
    ("mug", "cup"),
    ("tv", "television"),
    ("office chair", "desk chair"),
    ("vacuum", "vacuum cleaner"),
    ("laptop", "notebook computer"),
    ("robot dog", "robotic dog"),
    ("monitor", "computer monitor"),
    ("blue tote bag", "blue totebag"),  # the same colour on both sides: compared without it
    ("red mug", "red cup"),
]
NON_SYNONYMS = [
    ("chair", "stool"),
    ("office chair", "armchair"),
    ("chair", "table"),
    ("sofa", "chair"),
    ("mug", "bottle"),
    ("laptop", "monitor"),
    ("printer", "fridge"),
    ("desk", "table"),
    ("box", "basket"),
    ("trash bin", "basket"),
    ("shelf", "cabinet"),
    ("keyboard", "laptop"),
    ("white board", "white desk"),
    ("green chair", "red chair"),
    ("white chair near trashbin", "trashbin"),
    ("plant with white pot", "pot"),
    ("white chair", "white desk"),  # 0.70 with the shared colour word, 0.60 without
    ("blue chair", "blue sofa"),  # 0.72 with it
    ("white chair near trashbin", "white desk"),  # the authors' Lab-S labels
]


@pytest.mark.parametrize(("a", "b"), SYNONYMS)
def test_real_synonyms_are_compatible(matcher: LabelMatcher, a: str, b: str) -> None:
    assert matcher.compatible(a, b), f"{a!r} / {b!r}: similarity {matcher.score(a, b):.3f}"


@pytest.mark.parametrize(("a", "b"), NON_SYNONYMS)
def test_real_non_synonyms_are_not(matcher: LabelMatcher, a: str, b: str) -> None:
    assert not matcher.compatible(a, b), f"{a!r} / {b!r}: similarity {matcher.score(a, b):.3f}"


def test_similarities_are_cached_for_the_store(matcher: LabelMatcher) -> None:
    m = LabelMatcher(lambda a, b: (_ for _ in ()).throw(AssertionError("model called")), known=matcher.known)
    assert m.compatible("couch", "sofa")  # answered from the cache, no model call
    fresh = LabelMatcher(matcher.similarity)
    fresh.prepare(["couch"], ["sofa", "printer"])
    assert set(fresh.added) == {("couch", "sofa"), ("couch", "printer")}
