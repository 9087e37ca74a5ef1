"""Open-vocabulary label variants for the simulator's `label_variants` option: how a detector might name each
catalog object instead of its canonical label. Pure data, plus the one function that draws a variant.

Four kinds, as open-vocabulary detectors produce them:
- `synonym`: another name for the same thing ("sofa" / "couch", "trash bin" / "trash can" / "garbage bin");
- `plural`: the plural form ("shelves", "boxes", "mugs");
- `case`: upper or title case ("FRIDGE", "Office Chair");
- `spacing`: words run together, split or doubled spaces ("whiteboard", "back pack", "trash  bin").
"""

from __future__ import annotations

from typing import Literal

import numpy as np

VariantKind = Literal["synonym", "plural", "case", "spacing"]

SYNONYMS: dict[str, tuple[str, ...]] = {
    "fridge": ("refrigerator",),
    "sofa": ("couch", "settee"),
    "printer": ("laser printer",),
    "white board": ("whiteboard", "dry erase board"),
    "shelf": ("bookshelf", "shelving unit"),
    "fire extinguisher": ("extinguisher",),
    "desk": ("office desk", "work desk"),
    "green chair": ("chair",),
    "trash bin": ("trash can", "garbage bin", "waste bin"),
    "vacuum": ("vacuum cleaner",),
    "plant": ("potted plant", "houseplant"),
    "robot dog": ("robotic dog", "quadruped robot"),
    "floor lamp": ("lamp", "standing lamp"),
    "brown basket": ("basket", "wicker basket"),
    "scissors": ("pair of scissors", "scissor"),
    "backpack": ("rucksack", "knapsack"),
    "laptop": ("notebook computer", "laptop computer"),
    "tote bag": ("tote", "bag"),
    "headphones": ("headset", "headphone"),
    "cardboard box": ("box", "carton"),
    "mug": ("cup", "coffee mug"),
    "office chair": ("desk chair", "swivel chair"),
    "stool": ("bar stool",),
    "folding chair": ("chair", "fold-up chair"),
    "monitor": ("computer monitor", "screen", "display"),
}
"""Other names per canonical catalog label. Some are shared ("chair") or broader ("box", "bag"), as real
detectors' are."""

PLURALS: dict[str, str] = {
    "shelf": "shelves",
    "scissors": "scissors",
    "headphones": "headphones",
}
"""Irregular plurals (the rest add -s, or -es after s, x, ch, sh)."""

SPACINGS: dict[str, tuple[str, ...]] = {
    "backpack": ("back pack",),
    "white board": ("whiteboard",),
    "trash bin": ("trashbin", "trash-bin"),
    "headphones": ("head phones",),
    "cardboard box": ("card board box",),
    "tote bag": ("totebag",),
    "floor lamp": ("floor-lamp",),
    "robot dog": ("robot-dog",),
}
"""Compound words run together, split or hyphenated; any label may also get a doubled space or padding."""

KIND_WEIGHTS: dict[VariantKind, float] = {"synonym": 0.5, "plural": 0.2, "case": 0.15, "spacing": 0.15}
"""How often each kind of variant is drawn."""


def plural(label: str) -> str:
    """The plural of a label's last word ("trash bin" -> "trash bins", "shelf" -> "shelves")."""
    if label in PLURALS:
        return PLURALS[label]
    head, _, last = label.rpartition(" ")
    if last.endswith(("s", "x", "ch", "sh")):
        last += "es"
    elif last.endswith("y") and last[-2:-1] not in "aeiou":
        last = last[:-1] + "ies"
    else:
        last += "s"
    return f"{head} {last}" if head else last


def variants(label: str, kind: VariantKind) -> tuple[str, ...]:
    """Every variant of one kind for a canonical label (never the label itself)."""
    if kind == "synonym":
        out: tuple[str, ...] = SYNONYMS.get(label, ())
    elif kind == "plural":
        out = (plural(label),)
    elif kind == "case":
        out = (label.upper(), label.title())
    else:
        out = (*SPACINGS.get(label, ()), label.replace(" ", "  ") if " " in label else f" {label} ")
    return tuple(v for v in out if v != label)


def draw_variant(rng: np.random.Generator, label: str) -> str:
    """One variant of `label`: a kind by KIND_WEIGHTS (among kinds that have one), then a variant of it."""
    kinds = [k for k in KIND_WEIGHTS if variants(label, k)]
    weights = np.array([KIND_WEIGHTS[k] for k in kinds])
    kind = kinds[int(rng.choice(len(kinds), p=weights / weights.sum()))]
    options = variants(label, kind)
    return options[int(rng.integers(len(options)))]
