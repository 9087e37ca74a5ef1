"""Tiny hand-made scenes for rule tests: session documents from a few lines of Python."""

from __future__ import annotations

from typing import Any

import numpy as np

from ltmem.models import SessionFile


def look(seed: int, dim: int = 16, like: list[float] | None = None, cos: float = 1.0) -> list[float]:
    """A unit appearance vector; with `like`, one at cosine ~`cos` to it."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=dim)
    v /= np.linalg.norm(v)
    if like is not None:
        base = np.asarray(like)
        v = v - base * float(v @ base)
        v /= np.linalg.norm(v)
        v = cos * base + np.sqrt(max(0.0, 1 - cos * cos)) * v
    return [round(float(x), 6) for x in v]


def obs(oid: str, label: str, at: tuple[float, float, float], emb: list[float] | None = None) -> dict[str, Any]:
    o: dict[str, Any] = {"id": oid, "label": label, "centroid": list(at)}
    if emb is not None:
        o["embedding"] = emb
    return o


def session_doc(
    index: int,
    observations: list[dict[str, Any]],
    env: str = "room",
    coverage: list[list[float]] | None = None,
) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "schema": "ltmem.session/v1",
        "environment": env,
        "session": {"index": index, "id": f"S{index}"},
        "observations": observations,
    }
    if coverage is not None:
        doc["coverage"] = {"boxes": coverage}
    return doc


def session(index: int, observations: list[dict[str, Any]], **kw: Any) -> SessionFile:
    return SessionFile.model_validate(session_doc(index, observations, **kw))
