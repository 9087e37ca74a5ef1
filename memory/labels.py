"""Labels: the one key they are compared by, and compatibility between different labels.

Open-vocabulary detectors name one object in several ways ("sofa" / "couch", "trash bin" / "trash can",
"FRIDGE", "white board", "boxes"). Everything that compares labels (re-identification candidates, the
integrity check's anchors, calibration, queries) goes through this module:

- `label_key` is equality up to case, punctuation, articles, spacing and a plural ("The White-Boards" and
  "whiteboard" share the key "whiteboard").
- `LabelMatcher.compatible` is compatibility: the same key; or one label's head phrase (before a relational word:
  "white chair near trashbin" names a chair) a more specific form of the other's ("chair" / "office chair",
  "bin" / "trash bin") unless their colour words disagree ("green chair" / "red chair"); or a
  sentence-embedding cosine of at least `threshold` between the two labels (synonyms), without the colour
  words when both name the same colour (a shared "white" lifts "white chair" / "white desk" to 0.70).

The text model is injected (`LabelSimilarity`), so the core stays free of models; without one only keys and
the specific-form rule decide. Similarities already computed are kept (`known`) so that the store can persist
them and later sessions need no model for labels it has seen.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Sequence
from functools import lru_cache

import numpy as np

from ..config import ReidConfig

_ARTICLES = {"the", "a", "an", "my", "our", "that", "this"}
_WORD = re.compile(r"[a-z0-9]+")

COLOUR_WORDS = frozenset(
    "red green blue yellow orange purple violet pink brown black white grey gray silver gold beige cyan"
    " magenta turquoise navy maroon".split()
)
"""Colour words: two labels naming different colours are different objects, however close their nouns."""

LabelSimilarity = Callable[[Sequence[str], Sequence[str]], np.ndarray]
"""Cosine similarities between two lists of label phrases, as a (len(a), len(b)) matrix."""


def normalise(text: str) -> str:
    """Lower case, words only, leading articles dropped: "The  Robot-Dog" -> "robot dog"."""
    words = _WORD.findall(text.lower())
    while words and words[0] in _ARTICLES:
        words = words[1:]
    return " ".join(words)


def squash(text: str) -> str:
    """`normalise` without spaces, so "white board" and "whiteboard" meet."""
    return normalise(text).replace(" ", "")


def singular(text: str) -> str:
    """A crude singular of the last word: "boxes" -> "box", "chairs" -> "chair", "scissors" -> "scissor";
    "glass", "cactus", "axis" and short words are kept."""
    words = text.split()
    if not words:
        return text
    w = words[-1]
    if w.endswith(("ss", "us", "is")) or len(w) <= 3:
        return text
    if w.endswith(("ches", "shes", "xes", "sses")):
        w = w[:-2]
    elif w.endswith("ies") and len(w) > 4:
        w = w[:-3] + "y"
    elif w.endswith("s"):
        w = w[:-1]
    return " ".join([*words[:-1], w])


@lru_cache(maxsize=65536)
def label_words(text: str) -> str:
    """The label as normalised singular words ("Trash Bins" -> "trash bin"): the phrase a text model reads."""
    return singular(normalise(text))


@lru_cache(maxsize=65536)
def label_key(text: str) -> str:
    """The key labels are equal by: normalised, singular, without spaces ("White Boards" -> "whiteboard")."""
    return label_words(text).replace(" ", "")


RELATIONS = frozenset(
    "near with on in by at of under behind beside next between above below from for inside outside".split()
)
"""Words that start a relational tail ("white chair near trashbin", "plant with white pot"): the object named is
the head phrase before it."""


def head_words(phrase: str) -> list[str]:
    """The head phrase of normalised label words: everything before the first relational word."""
    words = phrase.split()
    for k, w in enumerate(words):
        if k and w in RELATIONS:
            return words[:k]
    return words


def _colours(words: Sequence[str]) -> frozenset[str]:
    return frozenset(w for w in words if w in COLOUR_WORDS)


def _different_colours(wa: Sequence[str], wb: Sequence[str]) -> bool:
    ca, cb = _colours(wa), _colours(wb)
    return bool(ca and cb and ca != cb)


def _structural(a: str, b: str) -> bool | None:
    """What the words alone settle about two label phrases with different keys: False on a colour conflict,
    True when one head phrase is a more specific form of the other, None when only meaning can tell."""
    wa, wb = head_words(a), head_words(b)
    if _different_colours(wa, wb):
        return False
    short, long_ = (wa, wb) if len(wa) <= len(wb) else (wb, wa)
    if short and long_[len(long_) - len(short) :] == short:
        return True
    return None


def related_by_words(a: str, b: str) -> bool:
    """Whether the words alone make two labels compatible: equal keys, or one's head phrase a more specific form of
    the other's ("white chair" / "white chair near trashbin", "plant" / "plant with white pot")."""
    pa, pb = label_words(a), label_words(b)
    return pa.replace(" ", "") == pb.replace(" ", "") or _structural(pa, pb) is True


def colourless(a: str, b: str) -> tuple[str, str]:
    """Two label phrases of the same colour without it: their agreement on colour is known, and a shared colour
    word lifts the text cosine of different things ("white chair" / "white desk" 0.70, "chair" / "desk" 0.60)."""
    ca, cb = _colours(a.split()), _colours(b.split())
    if not ca or ca != cb:
        return a, b
    wa, wb = [w for w in a.split() if w not in ca], [w for w in b.split() if w not in cb]
    return (" ".join(wa), " ".join(wb)) if wa and wb else (a, b)


def colours_conflict(a: str, b: str) -> bool:
    """Whether two labels name different colours ("white chair" / "green chair")."""
    return _different_colours(head_words(label_words(a)), head_words(label_words(b)))


class LabelMatcher:
    """Label compatibility with a cache of the text model's similarities (keyed by ordered phrase pairs)."""

    def __init__(
        self,
        similarity: LabelSimilarity | None = None,
        *,
        threshold: float = ReidConfig.label_threshold,
        known: dict[tuple[str, str], float] | None = None,
    ) -> None:
        self.similarity = similarity
        self.threshold = threshold
        self.known: dict[tuple[str, str], float] = dict(known or {})
        self.added: dict[tuple[str, str], float] = {}
        """Similarities computed by this matcher (for the store to persist)."""
        self._decided: dict[tuple[str, str], bool] = {}

    @staticmethod
    def _pair(a: str, b: str) -> tuple[str, str]:
        return (a, b) if a <= b else (b, a)

    def prepare(self, labels_a: Iterable[str], labels_b: Iterable[str]) -> None:
        """Compute, in one model call, every similarity that `compatible` will need for these labels."""
        if self.similarity is None:
            return
        phrases_a = sorted({label_words(x) for x in labels_a})
        phrases_b = sorted({label_words(x) for x in labels_b})
        todo = sorted(
            {
                self._pair(a, b)
                for a in phrases_a
                for b in phrases_b
                if a.replace(" ", "") != b.replace(" ", "")
                and self._pair(a, b) not in self.known
                and _structural(a, b) is None
            }
        )
        if not todo:
            return
        left = sorted({a for a, _ in todo})
        right = sorted({b for _, b in todo})
        sims = np.asarray(self.similarity(left, right), dtype=np.float64)
        li = {p: i for i, p in enumerate(left)}
        ri = {p: i for i, p in enumerate(right)}
        for a, b in todo:
            value = round(float(sims[li[a], ri[b]]), 4)
            self.known[(a, b)] = value
            self.added[(a, b)] = value

    def score(self, a: str, b: str) -> float:
        """1.0 for equal keys, else the text model's cosine (0.0 when there is no model)."""
        pa, pb = label_words(a), label_words(b)
        if pa.replace(" ", "") == pb.replace(" ", ""):
            return 1.0
        pair = self._pair(pa, pb)
        if pair not in self.known:
            self.prepare([a], [b])
        return self.known.get(pair, 0.0)

    def compatible(self, a: str, b: str) -> bool:
        pa, pb = label_words(a), label_words(b)
        if pa.replace(" ", "") == pb.replace(" ", ""):
            return True
        pair = self._pair(pa, pb)
        hit = self._decided.get(pair)
        if hit is None:
            rule = _structural(*pair)
            hit = rule if rule is not None else self.score(*colourless(*pair)) >= self.threshold
            self._decided[pair] = hit
        return hit

    def groups(self, labels: Iterable[str]) -> dict[str, set[str]]:
        """For each distinct label key among `labels`: the keys compatible with it (itself included)."""
        by_key: dict[str, str] = {}
        for lab in labels:
            by_key.setdefault(label_key(lab), lab)
        keys = sorted(by_key)
        self.prepare(by_key.values(), by_key.values())
        out: dict[str, set[str]] = {k: {k} for k in keys}
        for i, a in enumerate(keys):
            for b in keys[i + 1 :]:
                if self.compatible(by_key[a], by_key[b]):
                    out[a].add(b)
                    out[b].add(a)
        return out
