"""Shared fixtures. `tests/` is put on sys.path so that `support.*` helpers import (importlib mode)."""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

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
