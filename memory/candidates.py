"""Telling apart several tracks that one description fits (pure: no store, no text model).

A phrase narrows them: a track id, "the other" (the ones after the first, in track-id order), "the one that
moved" (those with a move), "near <anchor>" (the one nearest the anchor). Each candidate is described by the
nearest static object, the way a person tells two backpacks apart ("the one by the sofa").
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ..errors import InputError
from . import queries as q

_NEAR = re.compile(r"\b(?:near|next to|beside|by|close to)\s+(?:the\s+)?([a-z][a-z ]{1,40}?)\s*[?.!,]?$", re.I)
_TRACK = re.compile(r"\bT\d{3,}\b")


@dataclass(frozen=True)
class Narrowing:
    """Which of several candidates a phrase picks."""

    kind: str
    """track, other, near or moved."""
    phrase: str
    anchor: str | None = None
    """The track id (track) or the anchor's description (near)."""


def parse_narrowing(phrase: str | None) -> Narrowing | None:
    """The narrowing a phrase states, None for no phrase; InputError for a phrase that states none."""
    if not phrase or not phrase.strip():
        return None
    text = phrase.strip()
    if m := _TRACK.search(text):
        return Narrowing("track", text, m.group(0))
    if re.search(r"\bother\b", text, re.I):
        return Narrowing("other", text)
    if re.search(r"\b(?:moved|has moved|was moved|got moved|moves)\b", text, re.I):
        return Narrowing("moved", text)
    if m := _NEAR.search(text):
        return Narrowing("near", text, m.group(1).strip())
    raise InputError(
        f"cannot narrow by {text!r}: use a track id, 'the other', 'near <object>' or 'the one that moved'",
        field="narrow",
    )


def position(track: Any) -> Sequence[float] | None:
    return q.best_position(track.position, getattr(track, "hypotheses", None))


def narrowed(tracks: Sequence[Any], narrow: Narrowing, anchors: Sequence[Any] = ()) -> list[Any]:
    """The candidates (in track-id order) a narrowing keeps; `anchors`: the tracks "near" names."""
    if narrow.kind == "track":
        return [t for t in tracks if t.track_id == narrow.anchor]
    if narrow.kind == "other":
        return list(tracks[1:])
    if narrow.kind == "moved":
        return [t for t in tracks if t.move_count > 0]
    placed = [p for a in anchors if (p := position(a)) is not None]
    if not placed:
        return []

    def distance(t: Any) -> float:
        here = position(t)
        return math.inf if here is None else min(q.distance_m(here, p) for p in placed)

    return [min(tracks, key=distance)]


def nearest_static(track: Any, others: Sequence[Any], is_static: Callable[[Any], bool]) -> str | None:
    """The label of the static object (of another label) nearest to a track; None when it is not placed."""
    here = position(track)
    if here is None:
        return None
    key = q.label_key(track.label)
    near = q.nearest(here, [t for t in others if q.label_key(t.label) != key and is_static(t)], position)
    return None if near is None else str(near.label)
