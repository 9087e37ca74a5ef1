"""One memory under test on either backend: a SQLite folder (embedded Chroma beside it) or a PostgreSQL database
(no vector index: exact search, what `ltmem ingest --memory URL` does without a Chroma server)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ltmem.commands.shipped import Ingestor
from ltmem.ingestion.ingestor import load_all
from ltmem.store.base import SqlStore
from ltmem.store.opening import open_store
from ltmem.store.vectors import ChromaIndex


@dataclass
class Backend:
    name: str
    memory: Path | str
    """What `--memory` takes: the folder, or the URL."""

    @property
    def arg(self) -> str:
        return str(self.memory)

    def open(self, *, read_only: bool = False) -> SqlStore:
        return open_store(self.memory, read_only=read_only)

    def index(self) -> ChromaIndex | None:
        return ChromaIndex(self.memory) if isinstance(self.memory, Path) else None

    def ingest(self, paths: list[Path], **kw: Any) -> list[Any]:
        with self.open() as store:
            return Ingestor(store, index=self.index()).ingest(load_all(paths), **kw)

    def export(self) -> str:
        with self.open(read_only=True) as store:
            return store.export().model_dump_json(by_alias=True, indent=1)
