"""The deterministic question router of `ltmem ask --llm none`: question -> (type, object, sessions) or "cannot
answer from memory".

Session references come from patterns ("Session 6", "S6", "sessions 1 and 10", "S3-S6", "the first/last session",
"the first and the last session", "from the first visit to the last"; not "the first session that ..." or "what's
the last session the X ...", which ask for a session rather than naming one). The object is the known label the
question names (exactly, or by sentence-embedding similarity of a phrase); a phrase that picks one of several such
objects ("the other", "near the sofa", "the one that moved") is taken out first and passed on as the narrowing. The
type is the nearest prototype question by sentence embedding, after masking the object and the sessions, nudged by
cue words, and restricted to the types that fit the number of sessions and whether an object is named; within the
pairs that embeddings confuse (busiest / quietest, most moved / most stable) the question's signs decide
(`tools.polarity`: "the least stable" is the most moved); "how many X" counts a label (an inventory of X), unless X
is objects in general or a count of events ("how many times", "how many cars moved"). A question in another
language, about an attribute the memory does not hold, or scoring below the calibrated confidence (`CONFIDENCE_MIN`,
see `tools.calibration`) is unsupported. The tables are in `tools.router_data`.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from functools import cache

import numpy as np

from ..config import ReidConfig
from ..memory import queries as q
from ..memory.labels import COLOUR_WORDS, colourless, colours_conflict, related_by_words
from ..models import ASK_TYPES, UnsupportedValue
from . import polarity
from .answers import MAX_SESSIONS, NEEDS_OBJECT, SESSIONS_NEEDED
from .embedding import TextEmbedder
from .router_data import ATTRIBUTES, CUES, ENGLISH, NOT_COUNTED, OBSERVERS, ORDINALS, PROTOTYPES, STOP

CUE_BONUS = 0.05
"""Score added per unit of cue weight (capped at MAX_CUE_BONUS)."""
MAX_CUE_BONUS = 0.3
OBJECT_PENALTY = 0.3
"""Taken off the types that need an object when the question names none, and off the others when it does."""
UNKNOWN_OBJECT_MARGIN = 0.4
"""How far a per-object reading (a phrase masked as the object) must beat the aggregate winner for the phrase to be
taken for an unknown object: the object-fit penalty plus slack ("the highest number of moves" reads 0.36 better
as move_count of "highest" than as most_moved; "where is the backpack" 0.69 better as a location)."""
SEMANTIC_MARGIN = 0.08
"""A phrase names one label by similarity only when it beats the next label by this margin."""
OBJECT_MIN_SCORE = ReidConfig.label_threshold
"""A phrase names a label when their similarity reaches this: the labels' own compatibility threshold, so that a
question names the objects re-identification would call by that label ("sofa" is not "chair", 0.61)."""
CONFIDENCE_MIN = 0.48
"""Below this routing score a question is not understood: the threshold that best separates the held-out
in-scope questions from the out-of-scope ones of `router_data` (`python -m ltmem.tools.calibration` prints it;
a test checks that it is the calibration's result)."""

_NUM = r"(\d{1,6})"
_SESSION_LIST = re.compile(
    r"\bsessions?\s*#?\s*"
    + _NUM
    + r"((?:\s*(?:,|and|&|to|until|through|vs\.?|versus|-|–)\s*(?:s|session)?\s*#?\s*\d{1,6})*)",
    re.I,
)
_S_SHORT = re.compile(r"\bS\s?" + _NUM + r"\b")
_LAST_WORDS = ("last", "latest", "final", "newest", "most recent")
_LAST = "|".join(_LAST_WORDS)
_NOUN = "(?:session|visit|recording|run)"
"""What an ordinal names a session by ("the third visit")."""
_ORDINAL_SESSION = re.compile(r"\b(" + "|".join(ORDINALS) + "|" + _LAST + r"|previous)\s+" + _NOUN + r"\b", re.I)
_ORDINAL_PAIR = re.compile(
    r"\b("
    + "|".join(ORDINALS)
    + r")\s+(?:and|to|until|through|vs\.?)\s+(?:the\s+)?("
    + "|".join(ORDINALS)
    + "|"
    + _LAST
    + r")\s+"
    + _NOUN
    + r"s?\b",
    re.I,
)
"""Two ordinals sharing one noun ("the first and the last session", "the second and fifth visits")."""
_TO_THE_LAST = re.compile(r"\b(?:to|until|through|and)\s+the\s+(" + _LAST + r")(?:\s+one)?\b(?!\s+" + _NOUN + ")", re.I)
"""The elided end of a range ("from the first visit to the last"), read only after a named session."""
_ASKS_WHICH = re.compile(r"\s+(?:that|which|in which|where|when|on which|at which|with)\b", re.I)
_ASKS_FOR = re.compile(r"\b(?:what|which)(?:'s|\s+is|\s+was)\s+the\s+$", re.I)


def _asks_for_session(text: str, m: re.Match[str]) -> bool:
    """ "the first session that included it", "what's the last session the X was seen in": the question asks for a
    session rather than naming one."""
    return bool(_ASKS_WHICH.match(text, m.end()) or _ASKS_FOR.search(text[: m.start()]))


_TRACK_ID = re.compile(r"\b(T\d{3,})\b")
_CHANGED = re.compile(
    r"\b(?:moved|move|moves|disappeared|appeared|reappeared|vanished|left|arrived|changed|went|came)\b"
)  # "how many cars moved" counts changes, not cars
_SINCE = re.compile(r"\bsince\b", re.I)
_OTHER = re.compile(r"\bthe other\b", re.I)
_MOVED_ONE = re.compile(r"\b(?:the one\s+)?(?:that|which)\s+(?:has\s+|was\s+|got\s+)?moved\b", re.I)
_NEAR = re.compile(r"\b(near|next to|beside|close to)\s+(?:the\s+)?([a-z][a-z ]*[a-z])", re.I)
_LETTER = re.compile(r"[^\W\d_]")


@dataclass(frozen=True)
class Routed:
    type: str
    object: str | None
    """The label (or track id) the question names, as the memory spells it."""
    sessions: tuple[int, ...]
    score: float
    """The confidence: the best score of a type that fits the sessions named (prototype similarity plus cue
    bonus, before the object-fit penalty), which CONFIDENCE_MIN bounds."""
    narrow: str | None = None
    """The phrase that picks one of several objects of the label ("the other", "near the sofa", ...)."""
    unknown_object: str | None = None
    """A phrase in an object's place that names no known object (the question is then about it)."""


def unsupported(question: str, *, language: bool = True) -> UnsupportedValue | None:
    """Why a question cannot be answered from memory before routing it: another language (when `language`: the
    router reads English only; an LLM agent reads others), or an attribute the memory does not hold."""
    letters = _LETTER.findall(question)
    latin = sum(1 for c in letters if c.isascii())
    words = set(re.findall(r"[a-z]+", question.lower()))  # "what's" is "what" and "s"
    if language and letters and (latin < len(letters) / 2 or not words & ENGLISH):
        return UnsupportedValue(kind="language", detail="the router understands English questions only")
    for pattern, what in ATTRIBUTES:
        if re.search(pattern, question, re.I):
            return UnsupportedValue(
                kind="attribute", detail=f"the memory holds positions, events and counts of objects, not {what}"
            )
    return None


def split_narrowing(question: str, labels: list[str]) -> tuple[str, str | None]:
    """The question without a phrase that narrows several objects down, and that phrase: "the other X",
    "X near the <known label>", "the X that moved" / "the one that moved"."""
    if m := _OTHER.search(question):
        return question[: m.start()] + "the" + question[m.end() :], "the other"
    keys = {q.label_key(lab) for lab in labels}
    for m in _MOVED_ONE.finditer(question):
        before = re.findall(r"[a-z]+", question[: m.start()].lower())
        # "the one that moved", or "the <known label> that moved" (not "the object that was moved most")
        if m.group(0).lower().startswith("the one") or any(
            q.label_key(" ".join(before[-n:])) in keys for n in (1, 2, 3)
        ):
            return (question[: m.start()] + question[m.end() :]).replace("  ", " "), "the one that moved"
    for m in _NEAR.finditer(question):
        words = m.group(2).split()
        for n in range(len(words), 0, -1):  # the longest known label after "near"
            anchor = " ".join(words[:n])
            if q.label_key(anchor) in keys:
                end = m.start(2) + len(anchor)
                return (question[: m.start()].rstrip() + question[end:]).strip(), f"{m.group(1)} the {anchor}"
    return question, None


def session_refs(question: str, last_session: int | None) -> list[int]:
    """Session numbers in the order the question names them."""
    found: list[tuple[int, int]] = []
    for m in _SESSION_LIST.finditer(question):
        found.append((m.start(), int(m.group(1))))
        for n in re.findall(r"\d{1,6}", m.group(2) or ""):
            found.append((m.start() + 1, int(n)))
    for m in _S_SHORT.finditer(question):
        found.append((m.start(), int(m.group(1))))
    for m in _ORDINAL_SESSION.finditer(question):
        if _asks_for_session(question, m):
            continue
        word = m.group(1).lower()
        if word in ORDINALS:
            found.append((m.start(), ORDINALS[word]))
        elif last_session is not None and word in _LAST_WORDS:
            found.append((m.start(), last_session))
    for m in _ORDINAL_PAIR.finditer(question):
        first, second = m.group(1).lower(), m.group(2).lower()
        found.append((m.start(), ORDINALS[first]))
        if second in ORDINALS or last_session is not None:
            found.append((m.start(2), ORDINALS.get(second, last_session or 0)))
    if found and last_session is not None:
        found += [(m.start(), last_session) for m in _TO_THE_LAST.finditer(question)]
    out: list[int] = []
    for _, n in sorted(found):
        if n not in out:
            out.append(n)
    return out


def mask_sessions(question: str) -> str:
    text = _SESSION_LIST.sub(lambda m: "session N" + (" and session M" if m.group(2) else ""), question)
    text = _S_SHORT.sub("session N", text)
    text = _ORDINAL_PAIR.sub("session N and session M", text)
    text = _ORDINAL_SESSION.sub(lambda m: m.group(0) if _asks_for_session(m.string, m) else "session N", text)
    return _TO_THE_LAST.sub(lambda m: m.group(0) if "session N" not in text else "to session M", text)


def _plain(text: str) -> list[str]:
    """The lower-case words of a text, a possessive "'s" dropped: what object spans are counted in."""
    return re.findall(r"[a-z0-9]+", text.lower().replace("'s ", " "))


def _phrases(words: list[str], max_len: int = 4) -> list[tuple[int, int]]:
    spans = []
    for n in range(max_len, 0, -1):
        for i in range(len(words) - n + 1):
            span = words[i : i + n]
            if span[0] in STOP or span[-1] in STOP:
                continue
            spans.append((i, i + n))
    return spans


def find_object(
    question: str, labels: list[str], embedder: TextEmbedder
) -> tuple[str | None, tuple[int, int] | None, float]:
    """The label a question names and the word span naming it: exact phrase first (longest), then the
    phrase most similar to a label (at least OBJECT_MIN_SCORE)."""
    words = _plain(question)
    if not labels or not words:
        return None, None, 0.0
    keys: dict[str, str] = {}
    for lab in labels:
        keys.setdefault(q.label_key(lab), lab)
    spans = _phrases(words)
    for i, j in spans:
        hit = keys.get(q.label_key(" ".join(words[i:j])))
        if hit is not None:
            return hit, (i, j), 1.0
    # "chair" of "white chair", or "white" alone, is not a phrase that names an object: the one with its colour is
    spans = [(i, j) for i, j in spans if not (i and words[i - 1] in COLOUR_WORDS) and set(words[i:j]) - COLOUR_WORDS]
    # "the robot" who recorded the sessions is the observer, not the robot dog it observed: a phrase with an
    # observer's word names an object only exactly (above) or by its words
    similar = [(i, j) for i, j in spans if not set(words[i:j]) & OBSERVERS]
    for i, j in spans:  # the words alone relate it to labels: "plant" / "plant with white pot", "chair" / "white chair"
        phrase = " ".join(words[i:j])
        named = sorted({lab for lab in labels if related_by_words(phrase, lab)})
        if named:  # one label: it; several: the phrase, which object resolution lists them for
            return (named[0] if len(named) == 1 else phrase), (i, j), 1.0
    spans = similar
    texts = [" ".join(words[i:j]) for i, j in spans]
    if not texts:
        return None, None, 0.0
    names = [q.normalise(lab) or lab for lab in labels]
    sims = embedder.encode(texts) @ embedder.encode(names).T
    bare: dict[tuple[int, int], tuple[str, str]] = {}
    for r, text in enumerate(texts):
        for c, name in enumerate(names):
            if colours_conflict(text, name):  # a "white chair" is not the green one, however close the phrases
                sims[r, c] = -1.0
            elif (pair := colourless(text, name)) != (text, name):  # nor a "white desk" the white board
                bare[(r, c)] = pair
    if bare:  # one model call for every same-colour pair, compared without the colour
        words_only = sorted({w for pair in bare.values() for w in pair})
        vec = dict(zip(words_only, embedder.encode(words_only), strict=True))
        for (r, c), (a, b) in bare.items():  # nouns of one colour must be synonyms, as labels are compatible
            sim = float(vec[a] @ vec[b])
            sims[r, c] = sim if sim >= ReidConfig.label_threshold else -1.0
    k = int(np.argmax(sims))
    row, col = divmod(k, sims.shape[1])
    best = float(sims[row, col])
    if best < OBJECT_MIN_SCORE:
        return None, None, best
    rivals = [
        float(v) for c, v in enumerate(sims[row]) if c != col and q.label_key(labels[c]) != q.label_key(labels[col])
    ]
    if rivals and max(rivals) >= best - SEMANTIC_MARGIN:
        # several labels fit the phrase about equally: leave the choice to object resolution, which lists them
        return texts[row], spans[row], best
    return labels[col], spans[row], best


@cache
def _prototype_matrix(embedder_id: int, embedder: TextEmbedder) -> tuple[list[str], np.ndarray]:
    types: list[str] = []
    texts: list[str] = []
    for t, protos in PROTOTYPES.items():
        for p in protos:
            types.append(t)
            texts.append(p)
    return types, embedder.encode(texts)


_SESSION_NOUN = re.compile(
    r"\b(each|every|which|what|all|the|a|this|that|per|any|one|first|last|latest|final|previous|next|earliest|newest"
    r"|recent|later|earlier|other|both|two|several|many|whose)(\s+)(?:visit|recording|run|round|survey|tour)(s?)\b",
    re.I,
)
"""A robot's visit, recording or run is a session: the prototypes and cue words say "session"."""


def session_words(text: str) -> str:
    """The question with its nouns for a session (after a determiner: "each visit", not "when should I visit")
    written as "session"."""
    return _SESSION_NOUN.sub(lambda m: f"{m.group(1)}{m.group(2)}session{m.group(3)}", text)


def _masked(question: str, span: tuple[int, int] | None) -> str:
    text = session_words(mask_sessions(question))
    words = re.findall(r"[A-Za-z0-9']+|[?.!,]", text.replace("'s ", " "))
    if span is not None:
        # re-find the object's words in the session-masked text
        plain = _plain(question)
        target = plain[span[0] : span[1]]
        lowered = [w.lower() for w in words]
        for i in range(len(lowered) - len(target) + 1):
            if lowered[i : i + len(target)] == target:
                words = [*words[:i], "the object", *words[i + len(target) :]]
                break
    out = " ".join(words)
    out = re.sub(r"\bthe the object\b", "the object", out, flags=re.I)
    return re.sub(r"\s+([?.!,])", r"\1", out)


def cue_score(question: str, qtype: str) -> float:
    text = f" {session_words(question).lower()} "
    return sum(w for cue, w in CUES.get(qtype, ()) if cue in text)


def classify(
    question: str,
    has_object: bool | None,
    n_sessions: int,
    embedder: TextEmbedder,
    span: tuple[int, int] | None = None,
) -> tuple[str, float, float]:
    """The query type, the confidence (see `Routed.score`) and the type's own score; `has_object` None when the
    question names a label shared by several tracks (a class of objects, e.g. "cars", fits both per-object and
    aggregate questions)."""
    types, matrix = _prototype_matrix(id(embedder), embedder)
    sims = matrix @ embedder.one(_masked(question, span))
    best: dict[str, float] = {}
    for t, s in zip(types, sims, strict=True):
        best[t] = max(best.get(t, -1.0), float(s))
    if has_object is None and span is not None:
        # A class of objects is also what the busiest / quietest session is counted in ("the most cars"): read those
        # types unmasked too.
        for t, s in zip(types, matrix @ embedder.one(_masked(question, None)), strict=True):
            if t in polarity.SESSION_PAIR:
                best[t] = max(best[t], float(s))
    scored: dict[str, float] = {}
    confidence = -1.0
    for t in ASK_TYPES:
        s = best.get(t, -1.0) + min(MAX_CUE_BONUS, CUE_BONUS * cue_score(question, t))
        fits = SESSIONS_NEEDED.get(t, 0) <= n_sessions <= MAX_SESSIONS.get(t, 0)
        if not fits:
            s -= 1.0
        # how well the question's form is understood, whether or not it names a known object
        confidence = max(confidence, s)
        if has_object is not None and (t in NEEDS_OBJECT) != has_object:
            s -= OBJECT_PENALTY
        scored[t] = s
    winner = max(scored, key=lambda t: scored[t])
    resolved = polarity.resolve(question, winner)
    return resolved, confidence, scored[resolved]


def route(
    question: str,
    labels: list[str],
    last_session: int | None,
    embedder: TextEmbedder,
    track_ids: set[str] | None = None,
    shared_labels: set[str] | None = None,
) -> Routed:
    """Classify a question and extract its object, sessions and narrowing phrase (`shared_labels`: labels of
    several tracks)."""
    question, narrow = split_narrowing(question, labels)
    sessions = session_refs(question, last_session)
    ids = _TRACK_ID.findall(question)
    obj: str | None
    span: tuple[int, int] | None
    if ids and track_ids and ids[0] in track_ids:
        obj, span = ids[0], None
        plain = re.findall(r"[a-z0-9]+", question.lower())
        if ids[0].lower() in plain:
            i = plain.index(ids[0].lower())
            span = (i, i + 1)
    else:
        obj, span, _ = find_object(mask_sessions(question), labels, embedder)
        if span is not None:
            # spans were found on the session-masked text; recompute on the original for masking
            masked_words = _plain(mask_sessions(question))
            target = masked_words[span[0] : span[1]]
            span = _span_in(question, target)
    # a track id names one object, known or not ("When did T0099 disappear?" is not about what is missing)
    has_object = None if obj is not None and obj in (shared_labels or set()) else obj is not None or bool(ids)
    qtype, score, own = classify(question, has_object, len(sessions), embedder, span)
    counted = obj is not None and _counts(question, span)
    if counted and len(sessions) <= 1:
        qtype = "inventory"  # "How many cars were parked in S3?" counts a label; "how many times ..." does not
    elif obj is None and not ids and len(sessions) <= 1 and (what := _counted_phrase(question)):
        return Routed("inventory", None, tuple(sessions), score, None, what)  # counts what the memory never saw
    unknown = ids[0] if ids and obj is None else None  # a track id the memory does not hold
    if obj is None and unknown is None and qtype not in NEEDS_OBJECT:
        unknown, qtype = _unknown_object(question, len(sessions), embedder, qtype, own)
    if qtype == "session_diff" and len(sessions) == 1 and _SINCE.search(question) and last_session is not None:
        sessions = [sessions[0], last_session]  # "since S3": what changed after S3, up to now
    per_object = qtype in NEEDS_OBJECT
    named = obj if per_object or (counted and qtype == "inventory") else None
    return Routed(qtype, named, tuple(sessions), score, narrow if per_object else None, unknown)


def _counted_phrase(question: str) -> str | None:
    """The thing a "how many X" question counts, unless X is objects in general or a count of events."""
    plain = _plain(question)
    for i in range(len(plain) - 2):
        if plain[i : i + 2] == ["how", "many"]:
            words = list(itertools.takewhile(lambda w: w not in STOP, plain[i + 2 : i + 5]))
            if not words or words[0] in NOT_COUNTED or _CHANGED.search(" ".join(plain[i + 2 :])):
                return None
            return " ".join(words)
    return None


def _counts(question: str, span: tuple[int, int] | None) -> bool:
    """Whether the question counts the objects its label names: "how many" right before the label (not "how many
    cars moved", which counts changes)."""
    plain = _plain(question)
    if span is None or span[0] < 2 or plain[span[0] - 2 : span[0]] != ["how", "many"]:
        return False
    return not _CHANGED.search(" ".join(plain[span[1] :]))


def _unknown_object(
    question: str, n_sessions: int, embedder: TextEmbedder, qtype: str, own: float
) -> tuple[str | None, str]:
    """A phrase in an object's place that names no known object ("Where is the backpack?" in a memory without
    one): the question is about that object, not an aggregate question. A phrase is in an object's place when
    masking it makes a per-object type beat the aggregate winner by UNKNOWN_OBJECT_MARGIN."""
    words = _plain(mask_sessions(question))
    best: tuple[float, str | None, str] = (own + UNKNOWN_OBJECT_MARGIN, None, qtype)
    for i, j in _phrases(words, max_len=3):
        if any(w in ENGLISH or w in ("n", "m") for w in words[i:j]):
            continue
        t, _, s = classify(question, True, n_sessions, embedder, _span_in(question, words[i:j]))
        if t in NEEDS_OBJECT and s > best[0]:
            best = (s, " ".join(words[i:j]), t)
    return best[1], best[2]


def _span_in(question: str, target: list[str]) -> tuple[int, int] | None:
    plain = _plain(question)
    return next(((i, i + len(target)) for i in range(len(plain)) if plain[i : i + len(target)] == target), None)
