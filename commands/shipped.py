"""The composition root of ingestion: the shipped models, handed to the ingestion layer.

`ltmem.ingestion` imports neither perception nor the query side; its `Ingestor` is given an image embedder and a
label-similarity function. `Ingestor` here passes the shipped ones unless others are given, and is what
`ltmem ingest`, `ltmem demo`, the evaluations and the tests ingest with:

- `embed_image_file`: the classical visual embedder of `ltmem.perception.embedding`, for observations that carry
  an `image` and no `embedding`;
- `text_label_similarity`: the sentence model of `ltmem.tools.embedding`, behind label compatibility.

Each is imported on its first call, so an ingest whose sessions carry their embeddings, and labels the memory
has already compared, loads neither module nor the libraries behind them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..ingestion import ingestor
from ..ingestion.ingestor import ImageEmbedder
from ..memory.labels import LabelSimilarity
from ..store.base import SqlStore


def embed_image_file(path: Path) -> np.ndarray:
    """The embedding of an image file by the classical embedder (`ltmem.perception.embedding.embed_image_file`)."""
    from ..perception.embedding import embed_image_file as embed

    return embed(path)


def text_label_similarity(left: Sequence[str], right: Sequence[str]) -> np.ndarray:
    """Cosines between label phrases by the shipped sentence model (`ltmem.tools.embedding.label_similarity`)."""
    from ..tools.embedding import label_similarity

    return label_similarity(left, right)


class Ingestor(ingestor.Ingestor):
    """`ltmem.ingestion.ingestor.Ingestor` with the shipped image embedder and label model unless others are
    given; every other option is the layer's."""

    def __init__(
        self,
        store: SqlStore,
        *,
        image_embedder: ImageEmbedder | None = embed_image_file,
        label_similarity: LabelSimilarity | None = text_label_similarity,
        **options: Any,
    ) -> None:
        super().__init__(store, image_embedder=image_embedder, label_similarity=label_similarity, **options)
