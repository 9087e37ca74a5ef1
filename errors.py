"""One exception tree: the CLI turns every LtMemError into one clear line and exit code 1."""

from __future__ import annotations


class LtMemError(Exception):
    """Base of every error LT-Mem raises on purpose."""


class InputError(LtMemError):
    """Bad input: names the file and the field so the user can fix it."""

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None) -> None:
        self.file = file
        self.field = field
        self.detail = message
        where = ""
        if file:
            where = f"{file}"
            if field:
                where += f": field '{field}'"
            where += ": "
        elif field:
            where = f"field '{field}': "
        super().__init__(f"{where}{message}")


class ConflictError(LtMemError):
    """The input contradicts what the memory already holds (e.g. a session index reused)."""


class NotFoundError(LtMemError):
    """An object, session or environment the caller named does not exist."""


class AmbiguousError(LtMemError):
    """A description matched several tracks; the message lists the candidates."""


class StoreError(LtMemError):
    """The store cannot be opened or written (read-only, disk full, newer schema)."""


class VectorIndexError(StoreError):
    """The vector index (Chroma) cannot be opened, read or written; SQLite still holds every vector."""


class DamagedStoreError(StoreError):
    """The memory's SQLite file is corrupt, truncated or not a database: restore it, or ingest again."""

    def __init__(self, path: object, reason: str, *, suggest_check: bool = True) -> None:
        self.path = path
        self.reason = reason
        check = f"; `ltmem check --memory {getattr(path, 'parent', '.')}` lists what is wrong" if suggest_check else ""
        super().__init__(
            f"{path} is damaged ({reason}): restore it from a backup, or ingest the session files again into a new"
            f" memory folder{check}"
        )
