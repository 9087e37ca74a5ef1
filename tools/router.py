"""The deterministic question router of `ltmem ask --llm none`: question -> (type, object, sessions).

Session references come from patterns ("Session 6", "S6", "sessions 1 and 10", "the first/last session").
The object is the known label the question names (exactly, or by sentence-embedding similarity of a phrase).
The type is the nearest prototype question by sentence embedding, after masking the object and the sessions,
nudged by cue words for the pairs that embeddings confuse (busiest / quietest, most moved / most stable),
and restricted to the types that fit the number of sessions and whether an object is named.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache

import numpy as np

from ltmem.memory import queries as q
from ltmem.tools.answers import NEEDS_OBJECT, QA_TYPES, SESSIONS_NEEDED
from ltmem.tools.embedding import TextEmbedder
from ltmem.tools.memory import SEMANTIC_MARGIN

PROTOTYPES: dict[str, tuple[str, ...]] = {
    "first_appearance": (
        "When did the object first appear?",
        "When was the object observed for the first time?",
        "In which session did the object appear first?",
        "When did we first see the object?",
        "What is the earliest session with the object?",
    ),
    "event_at": (
        "What happened to the object at session N?",
        "What event was recorded for the object in session N?",
        "What did the object do in session N?",
        "Describe the change of the object at session N.",
        "What was the status change of the object during session N?",
    ),
    "moved_at": (
        "Did the object move at session N?",
        "Was the object relocated in session N?",
        "Did the position of the object change at session N?",
        "Was the object displaced during session N?",
        "Did someone shift the object in session N?",
    ),
    "present_at": (
        "Was the object in the room at session N?",
        "Was the object there during session N?",
        "Was the object visible in session N?",
        "Did the robot see the object in session N?",
        "Did the object exist in the scene at session N?",
    ),
    "reappeared_at": (
        "Did the object come back at session N?",
        "Did the object reappear in session N?",
        "Was the object back in session N after being gone?",
        "Did the missing object show up again in session N?",
    ),
    "stayed_at": (
        "Did the object stay in place at session N?",
        "Did the object remain in the same position at session N?",
        "Was the object unchanged in session N?",
        "Did the object keep its location in session N?",
        "Did the object stay put in session N?",
    ),
    "same_location": (
        "Was the object in the same location in session N and session M?",
        "Was the object at the same position in session N as in session M?",
        "Did the object have the same place in session N and session M?",
    ),
    "landmark": (
        "Can I use the object as a navigation landmark?",
        "Is the object stable enough to navigate by?",
        "Could the object serve as a fixed reference for localization?",
        "Is the object a dependable anchor for the robot's map?",
    ),
    "move_count": (
        "How many times did the object move?",
        "What is the number of moves of the object?",
        "How many moves did the object make?",
        "How frequently was the object relocated in total?",
    ),
    "most_moved": (
        "Which object moved most frequently?",
        "What thing moves the most?",
        "Which object is the most volatile?",
        "Which item is relocated more than any other?",
    ),
    "most_stable": (
        "Which object is the most stable?",
        "Which thing never moves?",
        "Which object is the least volatile?",
        "What item is the most static?",
    ),
    "last_move": (
        "When was the last time the object moved?",
        "When did the object move most recently?",
        "What is the latest session in which the object was relocated?",
        "When was the object last displaced?",
    ),
    "current_location": (
        "Where is the object now?",
        "Where is the object currently?",
        "What is the present location of the object?",
        "Where can I find the object?",
        "Where was the object at session N?",
        "Where did the object end up?",
    ),
    "trajectory": (
        "Where has the object been across all sessions?",
        "Show the path of the object over time.",
        "List the positions of the object in every session.",
        "What is the location history of the object?",
    ),
    "busiest_session": (
        "When is it hardest to find a place to park?",
        "When is the parking lot busiest?",
        "Which session had the most cars?",
        "When is the car park full?",
    ),
    "quietest_session": (
        "When should I go if I want to find a parking spot?",
        "When is the parking lot emptiest?",
        "Which session had the fewest cars?",
        "When is parking easy?",
    ),
}

# fmt: off
CUES: dict[str, tuple[tuple[str, float], ...]] = {
    "first_appearance": (("first", 1), ("earliest", 1), ("show up", 0.5), ("initially", 1),),
    "event_at": (("what happened", 2), ("anything change", 2), ("what changed", 2), ("anything happen", 2),
        ("what event", 2),),
    "moved_at": (("move", 1), ("relocat", 1), ("changed position", 2), ("change position", 2), ("displac", 1),
        ("shift", 1), ("changed location", 2), ("change location", 2), ("changed place", 2),),
    "present_at": (("in the room", 2), ("present", 1.5), ("be found", 1.5), ("visible", 1.5), ("there", 0.5),
        ("seen", 1), ("see ", 1), ("around", 0.5), ("exist", 1),),
    "reappeared_at": (("come back", 2), ("came back", 2), ("reappear", 2), ("re-appear", 2), ("return", 2),
        ("back", 1), ("again", 1),),
    "stayed_at": (("stay", 2), ("remain", 2), ("same spot", 2), ("same place", 1.5), ("where it was", 2),
        ("in place", 2), ("put", 1), ("unchanged", 2), ("still", 0.5), ("left where", 2),),
    "same_location": (("same location", 1), ("same place", 1), ("same spot", 1), ("same position", 1),),
    "landmark": (("landmark", 2), ("reference", 1.5), ("navigat", 1.5), ("anchor", 1), ("reliable", 1),),
    "move_count": (("how many", 3), ("how often", 3), ("count", 4), ("number of", 2), ("moves", 1),),
    "most_moved": (("most frequent", 2), ("most often", 2), ("the most", 1), ("volatile", 1), ("moved most", 2),),
    "most_stable": (("stable", 2), ("static", 2), ("least", 2), ("never", 2), ("fewest", 2), ("rarely", 2),
        ("hardly", 2), ("seldom", 2), ("barely", 2), ("stay", 2), ("put", 1), ("steady", 2), ("unchanged", 2),),
    "last_move": (("last", 1.5), ("most recent", 2), ("latest", 1.5),),
    "current_location": (("now", 1.5), ("currently", 1.5), ("current", 1.5), ("end up", 4), ("ended up", 4),
        ("where is", 1), ("after all", 2), ("at present", 1.5), ("latest position", 3), ("latest location", 3),),
    "trajectory": (("across all", 2), ("every session", 2), ("each session", 2), ("history", 2), ("trace", 2),
        ("over time", 2), ("all sessions", 1.5), ("session by session", 2), ("been", 1), ("path", 1),),
    "busiest_session": (("hardest", 4), ("hard ", 4), ("difficult", 4), ("crowded", 2), ("busiest", 2), ("busy", 1),
        ("fullest", 2), ("full", 1), ("most cars", 2), ("peak", 1), ("packed", 2), ("avoid", 6),
        ("most vehicles", 2),),
    "quietest_session": (("easiest", 4), ("easy", 3), ("fewest", 3), ("emptiest", 3), ("empty", 1), ("free", 2),
        ("available", 2), ("quietest", 2), ("quiet", 1), ("find a", 1), ("least", 1), ("open spot", 2),),
}
# fmt: on
"""Cue phrases per type (weights): a word or two that embeddings underweight, e.g. "hardest" versus "easiest"."""

CUE_BONUS = 0.05
"""Score added per unit of cue weight (capped at MAX_CUE_BONUS)."""
MAX_CUE_BONUS = 0.3
OBJECT_MIN_SCORE = 0.6
"""A phrase names a label when their similarity reaches this."""

_ORDINALS = {
    "first": 1,
    "second": 2,
    "third": 3,
    "fourth": 4,
    "fifth": 5,
    "sixth": 6,
    "seventh": 7,
    "eighth": 8,
    "ninth": 9,
    "tenth": 10,
    "eleventh": 11,
    "twelfth": 12,
}
_NUM = r"(\d{1,6})"
_SESSION_LIST = re.compile(
    r"\bsessions?\s*#?\s*" + _NUM + r"((?:\s*(?:,|and|&|to|vs\.?|versus)\s*(?:s|session)?\s*#?\s*\d{1,6})*)", re.I
)
_S_SHORT = re.compile(r"\bS\s?" + _NUM + r"\b")
_ORDINAL_SESSION = re.compile(
    r"\b(" + "|".join(_ORDINALS) + r"|last|latest|final|previous)\s+(?:session|visit)\b", re.I
)
_TRACK_ID = re.compile(r"\b(T\d{3,})\b")

_STOP = {
    "the",
    "a",
    "an",
    "in",
    "at",
    "on",
    "of",
    "to",
    "for",
    "did",
    "does",
    "do",
    "was",
    "were",
    "is",
    "are",
    "be",
    "been",
    "has",
    "have",
    "had",
    "when",
    "where",
    "what",
    "which",
    "how",
    "many",
    "times",
    "time",
    "session",
    "sessions",
    "s",
    "and",
    "or",
    "it",
    "its",
    "i",
    "me",
    "my",
    "can",
    "could",
    "should",
    "would",
    "will",
    "as",
    "all",
    "across",
    "every",
    "by",
    "with",
    "from",
    "that",
    "this",
    "there",
    "first",
    "last",
    "move",
    "moved",
    "moves",
    "now",
    "same",
    "location",
    "place",
    "spot",
    "room",
    "object",
    "objects",
    "item",
    "thing",
    "still",
    "come",
    "back",
    "stay",
    "use",
    "any",
    "anything",
    "happened",
    "change",
    "changed",
    "position",
    "most",
    "least",
    "often",
    "frequently",
    "during",
    "again",
    "over",
    "than",
    "before",
    "after",
    "appear",
    "seen",
    "present",
    "around",
    "left",
    "ever",
    "between",
    "versus",
    "vs",
}


@dataclass(frozen=True)
class Routed:
    type: str
    object: str | None
    """The label (or track id) the question names, as the memory spells it."""
    sessions: tuple[int, ...]
    score: float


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
        word = m.group(1).lower()
        if word in _ORDINALS:
            found.append((m.start(), _ORDINALS[word]))
        elif last_session is not None and word in ("last", "latest", "final"):
            found.append((m.start(), last_session))
    out: list[int] = []
    for _, n in sorted(found):
        if n not in out:
            out.append(n)
    return out


def mask_sessions(question: str) -> str:
    text = _SESSION_LIST.sub(lambda m: "session N" + (" and session M" if m.group(2) else ""), question)
    text = _S_SHORT.sub("session N", text)
    return _ORDINAL_SESSION.sub("session N", text)


def _phrases(words: list[str], max_len: int = 4) -> list[tuple[int, int]]:
    spans = []
    for n in range(max_len, 0, -1):
        for i in range(len(words) - n + 1):
            span = words[i : i + n]
            if span[0] in _STOP or span[-1] in _STOP:
                continue
            spans.append((i, i + n))
    return spans


def find_object(
    question: str, labels: list[str], embedder: TextEmbedder
) -> tuple[str | None, tuple[int, int] | None, float]:
    """The label a question names and the word span naming it: exact phrase first (longest), then the
    phrase most similar to a label (at least OBJECT_MIN_SCORE)."""
    words = re.findall(r"[a-z0-9]+", question.lower().replace("'s ", " "))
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
    texts = [" ".join(words[i:j]) for i, j in spans]
    if not texts:
        return None, None, 0.0
    sims = embedder.encode(texts) @ embedder.encode([q.normalise(lab) or lab for lab in labels]).T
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


def _masked(question: str, span: tuple[int, int] | None) -> str:
    text = mask_sessions(question)
    words = re.findall(r"[A-Za-z0-9']+|[?.!,]", text.replace("'s ", " "))
    if span is not None:
        # re-find the object's words in the session-masked text
        plain = re.findall(r"[a-z0-9]+", question.lower().replace("'s ", " "))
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
    text = f" {question.lower()} "
    return sum(w for cue, w in CUES.get(qtype, ()) if cue in text)


def classify(
    question: str,
    has_object: bool | None,
    n_sessions: int,
    embedder: TextEmbedder,
    span: tuple[int, int] | None = None,
) -> tuple[str, float]:
    """The query type; `has_object` None when the question names a label shared by several tracks (a class of
    objects, e.g. "cars", fits both per-object and aggregate questions)."""
    types, matrix = _prototype_matrix(id(embedder), embedder)
    masked = _masked(question, span)
    sims = matrix @ embedder.one(masked)
    best: dict[str, float] = {}
    for t, s in zip(types, sims, strict=True):
        best[t] = max(best.get(t, -1.0), float(s))
    scored: dict[str, float] = {}
    for t in QA_TYPES:
        s = best.get(t, -1.0) + min(MAX_CUE_BONUS, CUE_BONUS * cue_score(question, t))
        need = SESSIONS_NEEDED.get(t, 0)
        fits = n_sessions <= 1 if t == "current_location" else n_sessions == need
        if not fits:
            s -= 1.0
        if has_object is not None and (t in NEEDS_OBJECT) != has_object:
            s -= 0.3
        scored[t] = s
    winner = max(scored, key=lambda t: scored[t])
    return winner, scored[winner]


def route(
    question: str,
    labels: list[str],
    last_session: int | None,
    embedder: TextEmbedder,
    track_ids: set[str] | None = None,
    shared_labels: set[str] | None = None,
) -> Routed:
    """Classify a question and extract its object and sessions (`shared_labels`: labels of several tracks)."""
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
            masked_words = re.findall(r"[a-z0-9]+", mask_sessions(question).lower().replace("'s ", " "))
            target = masked_words[span[0] : span[1]]
            plain = re.findall(r"[a-z0-9]+", question.lower().replace("'s ", " "))
            span = next(((i, i + len(target)) for i in range(len(plain)) if plain[i : i + len(target)] == target), None)
    has_object = None if obj is not None and obj in (shared_labels or set()) else obj is not None
    qtype, score = classify(question, has_object, len(sessions), embedder, span)
    return Routed(qtype, obj if qtype in NEEDS_OBJECT else None, tuple(sessions), score)
