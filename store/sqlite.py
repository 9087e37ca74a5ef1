"""The SQLite Tri-Memory store: the default source of truth (Live, Delta, Meta and the observation history).

One file `ltmem.sqlite` in the memory folder, WAL mode so that readers never block the writer. A
session's outcome is written in one transaction (`apply`), so after a crash the memory holds a session
wholly or not at all. The SQL itself is shared with PostgreSQL (`ltmem.store.sql`, `.readers`, `.writer`).
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from ..errors import DamagedStoreError, NotFoundError, StoreError
from ..models import SessionRecord
from .base import SqlStore
from .schema import SCHEMA_VERSION, migrate
from .sql import to_json

__all__ = ["DB_NAME", "SqliteStore", "damaged", "is_damage"]

DB_NAME = "ltmem.sqlite"


def is_damage(exc: BaseException) -> bool:
    """SQLite's corrupt-file errors (SQLITE_CORRUPT, SQLITE_NOTADB) are plain DatabaseErrors; its subclasses
    (locked, read-only, constraint) mean something else."""
    return type(exc) is sqlite3.DatabaseError


def damaged(path: Path, exc: BaseException) -> DamagedStoreError:
    """The one line a user sees for a damaged memory file, naming it as they gave it."""
    return DamagedStoreError(path, str(exc))


def _read_only_file_system(folder: Path) -> bool:
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def _read_only(folder: Path) -> bool:
    """The folder cannot be written: a read-only file system, or no write permission."""
    return _read_only_file_system(folder) or (folder.exists() and not os.access(folder, os.W_OK))


def _has_wal(path: Path) -> bool:
    wal = path.with_name(path.name + "-wal")
    return wal.exists() and wal.stat().st_size > 0


class SqliteStore(SqlStore):
    """Open (creating unless read_only) the memory in `memory_dir`.

    Read-only opening also works on a read-only file system (e.g. a memory mounted read-only) when the last
    writer closed cleanly."""

    conn: sqlite3.Connection
    dialect = "sqlite"

    def __init__(self, memory_dir: str | Path, *, read_only: bool = False, timeout_s: float = 60.0) -> None:
        self.memory_dir = Path(memory_dir)
        self.where = str(self.memory_dir)
        self.read_only = read_only
        self._sessions_memo: dict[str, tuple[int, list[SessionRecord]]] = {}
        path = self.db_path = self.memory_dir / DB_NAME
        if read_only and not path.exists():
            raise NotFoundError(f"no LT-Mem memory at {self.memory_dir} (expected {path}); run `ltmem ingest` first")
        try:
            if not read_only:
                self.memory_dir.mkdir(parents=True, exist_ok=True)
            uri = f"file:{path}?mode=ro" if read_only else f"file:{path}"
            self.conn = self._connect(uri, timeout_s)
            if not read_only:
                self.conn.execute("PRAGMA journal_mode = WAL")
                self.conn.execute("PRAGMA synchronous = FULL")
                migrate(self.conn)
            else:
                self.conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()  # opens the WAL index now
                self._check_readable_version()
        except sqlite3.OperationalError as exc:
            if not (read_only and _read_only_file_system(self.memory_dir) and not _has_wal(path)):
                why = " (the memory folder or its file system is read-only)" if _read_only(self.memory_dir) else ""
                raise StoreError(f"cannot open the memory at {path}{why}: {exc}") from None
            # A read-only file system: SQLite cannot create the WAL index (-shm) beside the file. With no
            # write-ahead log left, the file is the whole memory and nobody can change it: open it immutable.
            if getattr(self, "conn", None) is not None:
                self.conn.close()
            try:
                self.conn = self._connect(f"file:{path}?mode=ro&immutable=1", timeout_s)
                self.conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()
            except sqlite3.OperationalError as exc2:
                raise StoreError(f"cannot open the memory at {path} (read-only): {exc2}") from None
        except sqlite3.DatabaseError as exc:  # not a database, or a damaged one (e.g. truncated)
            if getattr(self, "conn", None) is not None:
                self.conn.close()
            raise damaged(path, exc) from None
        except OSError as exc:  # creating the folder: permission denied, read-only file system, disk full
            raise StoreError(f"cannot open the memory at {path}: {exc.strerror}") from None

    def _check_readable_version(self) -> None:
        """A reader cannot migrate: a memory written by an older ltmem is named, with the command that upgrades it
        in place (any writing command migrates it forward and keeps every session), instead of failing on a column
        it lacks."""
        try:
            (version,) = self.conn.execute("SELECT COALESCE(MAX(version), 0) FROM schema_migrations").fetchone()
        except sqlite3.OperationalError:
            return  # never migrated: it holds nothing yet, and readers see it empty
        if 0 < version < SCHEMA_VERSION:
            self.conn.close()
            raise StoreError(
                f"the memory at {self.db_path} has schema version {version} and this ltmem reads version"
                f" {SCHEMA_VERSION}: upgrade it in place with `ltmem reindex --memory {self.memory_dir}`"
                " (it keeps every session), then ask again"
            )
        if version > SCHEMA_VERSION:
            self.conn.close()
            raise StoreError(
                f"the memory has schema version {version}; this ltmem knows up to {SCHEMA_VERSION}: upgrade ltmem"
            )

    @staticmethod
    def _connect(uri: str, timeout_s: float) -> sqlite3.Connection:
        conn = sqlite3.connect(uri, uri=True, timeout=timeout_s, isolation_level=None, check_same_thread=False)
        conn.execute(f"PRAGMA busy_timeout = {int(timeout_s * 1000)}")
        return conn

    def close(self) -> None:
        if not self.read_only:
            # Keep the planner's statistics fresh (cheap with an analysis limit: it samples), so that
            # per-track event queries use the per-track index rather than the log-order one.
            try:
                self.conn.execute("PRAGMA analysis_limit = 1000")
                self.conn.execute("ANALYZE")
            except sqlite3.Error:
                pass
        self.conn.close()

    @contextmanager
    def transaction(self, environment: str | None = None) -> Iterator[sqlite3.Connection]:
        """BEGIN IMMEDIATE ... COMMIT; rolls back on any error, so nothing is half-written. SQLite has one
        writer per file: the transaction excludes every other writer, of any environment."""
        if self.read_only:
            raise StoreError("the memory was opened read-only")
        try:
            self.conn.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            raise StoreError(f"cannot write the memory: {exc}") from None
        try:
            yield self.conn
            self.conn.execute("COMMIT")
        except BaseException as exc:
            if self.conn.in_transaction:  # a failed COMMIT (disk full, I/O error) may have rolled back already
                try:
                    self.conn.execute("ROLLBACK")
                except sqlite3.Error:
                    pass
            if is_damage(exc):
                raise damaged(self.db_path, exc) from None
            if isinstance(exc, sqlite3.OperationalError | sqlite3.DatabaseError):
                raise StoreError(f"cannot write the memory (nothing was changed): {exc}") from None
            raise

    @contextmanager
    def snapshot(self) -> Iterator[sqlite3.Connection]:
        """A read transaction: every query inside sees the same committed sessions."""
        self.conn.execute("BEGIN")
        try:
            yield self.conn
        finally:
            self.conn.execute("COMMIT")

    # -- environments ----------------------------------------------------------------------------

    def environments(self) -> list[str]:
        try:
            return super().environments()
        except sqlite3.OperationalError as exc:
            if "no such table" in str(exc):  # a file that was never migrated holds nothing
                return []
            raise StoreError(f"cannot read the memory at {self.memory_dir}: {exc}") from None

    _id_list = "(SELECT value FROM json_each(?))"

    def sessions(self, env: str) -> list[SessionRecord]:
        """The sessions of `env` in index order. A read-only store reuses its last read until another
        connection commits (SQLite's data_version): every query-side call checks them, and parsing each
        session's metadata again was most of a small tool call's own time."""
        if not self.read_only or self.conn.in_transaction:
            return super().sessions(env)
        version = self.conn.execute("PRAGMA data_version").fetchone()[0]
        hit = self._sessions_memo.get(env)
        if hit is None or hit[0] != version:
            hit = (version, super().sessions(env))
            self._sessions_memo[env] = hit
        return list(hit[1])

    def _id_list_arg(self, ids: Sequence[str]) -> str:
        return to_json(list(ids))  # one JSON array: any number of ids in one parameter
