"""Opening the store a location names: PostgreSQL for a URL, SQLite in a folder (each backend imported only when
it is the one asked for)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .location import Location, PgLocation, parse_location

if TYPE_CHECKING:
    from .base import SqlStore


def open_store(location: Location | str, *, read_only: bool = False) -> SqlStore:
    """The store at `location`: PostgreSQL for a URL, SQLite in a folder otherwise."""
    where = parse_location(location)
    if isinstance(where, PgLocation):
        from .postgres import PostgresStore

        return PostgresStore(where, read_only=read_only)
    from .sqlite import SqliteStore

    return SqliteStore(where, read_only=read_only)
