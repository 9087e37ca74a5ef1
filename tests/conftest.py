"""Shared fixtures. The `support.*` helpers import because pyproject puts `tests/` on the path (`pythonpath`)."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from support.backends import Backend
from support.postgres import PostgresServer

TESTS = Path(__file__).resolve().parent

# Nothing may reach a model hub or phone home during tests.
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("ANONYMIZED_TELEMETRY", "False")
# The sentence-vector cache of this run (subprocesses share it), never the user's ~/.cache/ltmem.
if "LTMEM_CACHE_DIR" not in os.environ:
    os.environ["LTMEM_CACHE_DIR"] = tempfile.mkdtemp(prefix="ltmem-test-cache-")
    atexit.register(shutil.rmtree, os.environ["LTMEM_CACHE_DIR"], True)

DEMO_DATA = Path(os.environ.get("LTMEM_DEMO_DATA", TESTS.parent.parent / "shared" / "data" / "ltmem-demo"))


@pytest.fixture
def demo_data() -> Path:
    if not (DEMO_DATA / "lab-l-memory.json").is_file():
        pytest.skip(f"the LT-Mem demo data is not at {DEMO_DATA} (set LTMEM_DEMO_DATA to its folder)")
    return DEMO_DATA


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[PostgresServer]:
    """One throwaway PostgreSQL server for the whole run, started on first use and stopped at the end. It must
    start: a missing installation is an error (`make test` installs it), never a skip."""
    server = PostgresServer()
    try:
        server.start()
        yield server
    finally:
        server.stop()


@pytest.fixture
def pg_url(postgres_server: PostgresServer) -> str:
    """A fresh, empty database on the test server (its URL carries the password)."""
    return postgres_server.new_database()


@pytest.fixture(params=["sqlite", "postgresql"])
def backend(request: pytest.FixtureRequest, tmp_path: Path) -> Backend:
    """The store tests that hold for both backends: a memory folder, or a fresh PostgreSQL database."""
    if request.param == "sqlite":
        return Backend("sqlite", tmp_path / "mem")
    return Backend("postgresql", request.getfixturevalue("pg_url"))
