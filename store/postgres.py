"""The PostgreSQL Tri-Memory store: the same schema, migrations and SQL as SQLite (`ltmem.store.sql`), for a
fleet whose robots and agents share one source of truth.

- A session's ingest is one transaction (READ COMMITTED) holding `pg_advisory_xact_lock` on its environment:
  writers of one environment take turns, writers of different environments run in parallel.
- Readers run in autocommit (each statement sees what is committed) or, in `snapshot()`, in one REPEATABLE READ
  READ ONLY transaction; PostgreSQL's MVCC never makes a reader wait for a writer.
- Errors are StoreErrors naming the database without its password.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from functools import lru_cache
from typing import Any

import psycopg
from psycopg.conninfo import conninfo_to_dict

from ..errors import NotFoundError, StoreError
from .base import SqlStore
from .location import PgLocation
from .schema import check_version, migrate_postgres

CONNECT_TIMEOUT_S = 10
"""Unless the URL says otherwise: a server that does not answer is an error, not a hang."""


MIN_SCRUBBED = 4
"""A password this long or longer is cut out of any message quoting it (shorter ones would mangle words; servers
do not quote passwords anyway)."""


@lru_cache(maxsize=256)
def _dialect(sql: str) -> str:
    """The shared SQL's `?` placeholders as psycopg's `%s` (the shared SQL holds no literal `?` or `%`)."""
    return sql.replace("?", "%s")


def environment_lock_key(env: str) -> int:
    """The advisory lock of one environment: a stable signed 64-bit hash of its name (a collision would only
    make two environments take turns)."""
    digest = hashlib.blake2b(f"ltmem-environment:{env}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big", signed=True)


class PgConnection:
    """A psycopg connection behind the shared SQL's interface; psycopg errors become one-line StoreErrors.

    With `reopen` (a read-only store: an MCP server may run for months), a connection the server dropped (a restart,
    an idle timeout) is opened again once, outside a transaction, and the statement retried."""

    def __init__(
        self,
        raw: psycopg.Connection[Any],
        location: PgLocation,
        reopen: Callable[[], psycopg.Connection[Any]] | None = None,
    ) -> None:
        self.raw = raw
        self.location = location
        self.reopen = reopen
        self.in_transaction = False

    def error(self, exc: BaseException, doing: str = "") -> StoreError:
        return pg_error(self.location, exc, doing)

    def execute(self, sql: str, args: Sequence[Any] = (), /) -> Any:
        query, params = _dialect(sql), (args if args else None)
        try:
            return self.raw.execute(query, params)  # type: ignore[arg-type]
        except psycopg.OperationalError as exc:
            if self.reopen is None or self.in_transaction or not self.raw.broken:
                raise self.error(exc) from None
        except psycopg.Error as exc:
            raise self.error(exc) from None
        self.raw.close()
        self.raw = self.reopen()
        try:
            return self.raw.execute(query, params)  # type: ignore[arg-type]
        except psycopg.Error as exc:
            raise self.error(exc) from None

    def executemany(self, sql: str, rows: Any, /) -> None:
        rows = list(rows)
        if not rows:
            return
        try:
            with self.raw.cursor() as cur:
                cur.executemany(_dialect(sql), rows)
        except psycopg.Error as exc:
            raise self.error(exc) from None


def pg_error(location: PgLocation, exc: BaseException, doing: str = "") -> StoreError:
    """One line naming the database (never its password, even if a server message were to quote it)."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    secret = location.password
    if secret and len(secret) >= MIN_SCRUBBED:
        text = text.replace(secret, "***")
    return StoreError(f"PostgreSQL memory {location}{doing}: {text}")


class PostgresStore(SqlStore):
    """Open (migrating unless read_only) the memory in the PostgreSQL database at `location`; the database
    must exist (`createdb`), its tables are created on the first write."""

    conn: PgConnection
    dialect = "postgresql"

    def __init__(self, location: PgLocation, *, read_only: bool = False) -> None:
        self.location = location
        self.where = str(location)
        self.read_only = read_only
        raw = self._connect()
        self.conn = PgConnection(raw, location, self._connect if read_only else None)
        try:
            if read_only:
                self._check_readable()
            else:
                try:
                    migrate_postgres(raw)
                except psycopg.Error as exc:
                    raise pg_error(location, exc, ": cannot create or upgrade the tables") from None
        except BaseException:
            raw.close()
            raise

    def _connect(self) -> psycopg.Connection[Any]:
        options: dict[str, Any] = {"autocommit": True, "application_name": "ltmem"}
        if "connect_timeout" not in conninfo_to_dict(self.location.url):
            options["connect_timeout"] = CONNECT_TIMEOUT_S
        try:
            raw = psycopg.connect(self.location.url, **options)
            if self.read_only:
                raw.execute("SET default_transaction_read_only = on")
            return raw
        except psycopg.Error as exc:
            raise pg_error(self.location, exc, ": cannot connect") from None

    def _check_readable(self) -> None:
        if self.conn.execute("SELECT to_regclass('schema_migrations')").fetchone()[0] is None:
            raise NotFoundError(
                f"no LT-Mem memory in {self.where} (it holds no ltmem tables); run `ltmem ingest` first"
            )
        check_version(self.conn.execute("SELECT COALESCE(MAX(version), 0) FROM schema_migrations").fetchone()[0])

    def close(self) -> None:
        self.conn.raw.close()

    @contextmanager
    def _begin(self, begin: str, doing: str) -> Iterator[PgConnection]:
        conn = self.conn
        if conn.in_transaction:
            raise StoreError(f"{self.where}: nested transaction")  # a bug, not a user error
        conn.execute(begin)  # (a reader whose connection was dropped reconnects here)
        conn.in_transaction = True
        try:
            yield conn
            conn.raw.execute("COMMIT")
        except BaseException as exc:
            try:
                conn.raw.execute("ROLLBACK")
            except psycopg.Error:
                pass  # the connection is gone: the server rolls back by itself
            if isinstance(exc, psycopg.Error):
                raise pg_error(self.location, exc, f"{doing} (nothing was changed)") from None
            raise
        finally:
            conn.in_transaction = False

    @contextmanager
    def transaction(self, environment: str | None = None) -> Iterator[PgConnection]:
        """READ COMMITTED, so that what is read after the lock is what the previous writer committed."""
        if self.read_only:
            raise StoreError("the memory was opened read-only")
        with self._begin("BEGIN ISOLATION LEVEL READ COMMITTED", ": cannot write the memory") as conn:
            if environment is not None:
                conn.execute("SELECT pg_advisory_xact_lock(?)", (environment_lock_key(environment),))
            yield conn

    @contextmanager
    def snapshot(self) -> Iterator[PgConnection]:
        with self._begin("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY", ": cannot read the memory") as conn:
            yield conn

    _id_list = "(SELECT unnest(?::text[]))"

    def _id_list_arg(self, ids: Sequence[str]) -> list[str]:
        return list(ids)
