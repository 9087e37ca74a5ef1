"""Where a memory lives: a folder (SQLite, the default) or a PostgreSQL URL (`ltmem.store.opening` opens it).

`--memory` and `$LTMEM_MEMORY` take either. A URL may carry a password (or take it from $PGPASSWORD, ~/.pgpass
or a PG service file, as libpq does); it is shown only without it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError

SCHEMES = ("postgresql://", "postgres://")


@dataclass(frozen=True)
class PgLocation:
    """A PostgreSQL memory. `str()` is its URL without the password: safe for messages and logs."""

    url: str = field(repr=False)
    shown: str = ""

    def __str__(self) -> str:
        return self.shown

    def __repr__(self) -> str:
        return f"PgLocation({self.shown!r})"

    @property
    def password(self) -> str | None:
        from psycopg.conninfo import conninfo_to_dict

        value = conninfo_to_dict(self.url).get("password")
        return None if value is None else str(value)


Location = Path | PgLocation


def _shown(params: dict[str, Any]) -> str:
    """postgresql://user@host:port/db (and ?service=NAME): what a URL names, without any secret."""
    user = f"{params['user']}@" if params.get("user") else ""
    host = str(params.get("host") or "")
    netloc = f"{user}{host}" + (f":{params['port']}" if params.get("port") else "")
    query = f"?service={params['service']}" if params.get("service") else ""
    return f"postgresql://{netloc}/{params.get('dbname') or ''}{query}"


def parse_location(text: str | Location) -> Location:
    """A folder path, or a postgresql:// URL (checked for syntax only; nothing is opened)."""
    if isinstance(text, PgLocation):
        return text
    if isinstance(text, Path) or not text.startswith(SCHEMES):
        return Path(text)
    from psycopg import ProgrammingError
    from psycopg.conninfo import conninfo_to_dict

    try:
        params = conninfo_to_dict(text)
    except ProgrammingError:
        # libpq's message may quote the URL, password included: say what is wrong without it
        raise InputError("not a valid PostgreSQL URL (postgresql://USER@HOST:PORT/DATABASE)") from None
    return PgLocation(text, _shown(params))
