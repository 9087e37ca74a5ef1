"""Which end of a scale a superlative question asks for: the most moved or the most stable object, the busiest or
the quietest session.

Sentence embeddings hardly see the difference between "the least stable" and "the most stable", or between "the
fewest free bays" and "the most free bays". The two readings differ in signs that compose: a concept (moving, +1;
staying, -1 / occupied, +1; free, -1) times a degree (most, +1; least, -1), times -1 under a negation ("never
moved"). The router asks this only when its winner is one of a pair, and keeps the winner when the question
states no degree.
"""

from __future__ import annotations

import re

# Word stems, matched at the start of a word ("relocat" matches "relocated"); degrees are whole words or pairs.
MOVING = tuple("move moving mobil relocat displac shift wander volatil unstable unsteady chang".split())
STAYING = tuple("stable stabl immobil static steady steadi stationar reliabl fixed unchang stay".split())
OCCUPIED = tuple("car vehicle occupied taken full busy busi crowd packed parked hard difficult struggl congest".split())
FREE = tuple("free empty empti available open vacan easy easi quiet".split())
SPACES = ("space", "spot", "bay", "place")
"""Parking places: free ones unless the question says they were taken."""
MOST = tuple("most more plenty lots many greatest highest largest maximum max peak".split())
MOST += ("nearly all", "almost all")
LEAST = tuple("least fewest fewer less lowest smallest minimum min rarely seldom hardly barely".split())
LEAST += ("almost never", "hardly ever", "nearly never")
NEGATIONS = ("never", "not", "no", "n't")
SUPERLATIVE = re.compile(r"^(steadi|stabl|busi|full|empti|easi|hard|quiet)(est)$")
"""A concept stated as its own superlative ("the steadiest", "the busiest"): degree most."""

OBJECT_PAIR = ("most_moved", "most_stable")
SESSION_PAIR = ("busiest_session", "quietest_session")
PAIRS = {t: pair for pair in (OBJECT_PAIR, SESSION_PAIR) for t in pair}
SINGULAR = frozenset({"object", "item", "thing"})
WINDOW = 3
"""A degree word qualifies a concept word at most this many words away."""


def _words(question: str) -> list[str]:
    return re.findall(r"[a-z]+|n't", question.lower().replace("n't", " n't"))


def _concept(word: str, plus: tuple[str, ...], minus: tuple[str, ...]) -> int:
    if word.startswith(plus):
        return 1
    return -1 if word.startswith(minus) else 0


def _degree(words: list[str], i: int) -> int:
    """The degree qualifying the word at `i`: its own superlative form, or the nearest degree word in the window."""
    if SUPERLATIVE.match(words[i]):
        return 1
    near: list[tuple[int, int]] = []
    for j in range(max(0, i - WINDOW), min(len(words), i + WINDOW + 1)):
        pair = " ".join(words[j : j + 2])
        if words[j] in MOST or pair in MOST:
            near.append((abs(j - i), 1))
        elif words[j] in LEAST or pair in LEAST:
            near.append((abs(j - i), -1))
    return min(near)[1] if near else 0


def _negated(words: list[str], i: int) -> bool:
    before = words[max(0, i - WINDOW) : i]
    return any(w in NEGATIONS and " ".join(before[k - 1 : k + 1]) not in LEAST for k, w in enumerate(before))


def sign(question: str, parking: bool) -> int:
    """+1 for the moving / occupied end, -1 for the staying / free end, 0 when the question does not say."""
    words = _words(question)
    plus, minus = (OCCUPIED, FREE) if parking else (MOVING, STAYING)
    for i, w in enumerate(words):
        if w in MOST or w in LEAST:
            continue  # "hardly" is a degree, not "hard"
        concept = _concept(w, plus, minus)
        if not concept and parking and w.startswith(SPACES):
            taken = any(x.startswith(("taken", "occupied", "full")) for x in words[i + 1 : i + 1 + WINDOW])
            concept = 1 if taken else -1
        if not concept:
            continue
        degree = _degree(words, i)
        if degree:
            return concept * degree * (-1 if _negated(words, i) else 1)
    return 0


def never_moved(question: str) -> bool:
    """A negated moving ("never relocated", "hasn't moved") with no degree: the objects that did not move at all."""
    words = _words(question)
    hits = [i for i, w in enumerate(words) if _concept(w, MOVING, STAYING) == 1 and w not in LEAST]
    return bool(hits) and all(_negated(words, i) and not _degree(words, i) for i in hits)


def resolve(question: str, winner: str) -> str:
    """The winner, or the other end of its pair when the question's signs say so."""
    pair = PAIRS.get(winner)
    if pair is None:
        return winner
    if pair == OBJECT_PAIR and never_moved(question):
        # "Which items were never relocated?" lists them; "Which object never moves?" asks for the steadiest one
        return "most_stable" if set(_words(question)) & SINGULAR else "stable_set"
    s = sign(question, parking=pair == SESSION_PAIR)
    if s == 0:
        return winner
    return pair[0] if s > 0 else pair[1]
