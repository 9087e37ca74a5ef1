"""The Tri-Memory store's API, shared by both backends: SQLite (the default, `ltmem.store.sqlite`) and PostgreSQL
(`ltmem.store.postgres`).

`SqlStore` is the readers (`ltmem.store.readers`) and the writer (`ltmem.store.writer`) over a backend's
connection (`ltmem.store.sql`), and the export (`ltmem.store.export`).
"""

from __future__ import annotations

from ..models import Export
from .export import export_memory
from .readers import Readers
from .writer import Writer


class SqlStore(Readers, Writer):
    """The store's read and write API over a backend's connection (see the module docstring)."""

    def export(self, env: str | None = None) -> Export:
        """The whole memory (or one environment) as one `ltmem.export/v1` document."""
        return export_memory(self, env)
