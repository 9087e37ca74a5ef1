"""The opening of a stdio connection, answered while the MCP SDK is still loading.

Importing the SDK and building the server takes most of a second on two busy cores, and an MCP client waits
for its `initialize` (or `server/discover`) answer and its `tools/list` before anything else. Those answers do
not depend on the memory, only on this code and the SDK: so each answer the SDK gives is kept (`Answers`, one
JSON file in the cache folder, keyed by the method and the request's exact params, and valid only for the
same source files of ltmem and the same installed SDK), and on a later start `front` sends the kept answer to
the same request straight away, while another thread imports and builds the server.

Every line read is handed to the SDK's own session afterwards, so the SDK still sees the whole conversation
(its protocol state, the client's capabilities) and answers each request itself; its answer to a request
answered early is dropped (`Replies`) after it is checked against the kept one (a differing answer replaces
the kept one, with a warning). Nothing but a kept answer of the SDK's is ever sent.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import select
import sys
import threading
from collections.abc import Callable
from importlib.util import find_spec
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

EARLY_METHODS = frozenset({"initialize", "server/discover", "tools/list"})
"""Requests whose answer depends on nothing but the code: kept, and answered early on a later start."""
MAX_KEPT = 32
"""Answers kept at most (different clients send different params); the oldest go first."""
FILE_NAME = "mcp-answers.json"
_SOURCE_DIRS = ("", "server", "tools", "memory", "store", "prompts")
"""Folders of the ltmem package whose files make the answers (their tool schemas, instructions, models)."""


def fingerprint() -> str:
    """What the kept answers are valid for: this Python, the name, size and modification time of ltmem's source
    files, and the installed SDK's distributions (their folder names carry the versions)."""
    from .. import __version__

    parts = [sys.version, __version__]
    root = Path(__file__).resolve().parent.parent
    for sub in _SOURCE_DIRS:
        with contextlib.suppress(OSError), os.scandir(root / sub) as entries:
            for e in sorted(entries, key=lambda e: e.name):
                if e.is_file() and e.name.endswith((".py", ".md", ".txt", ".json")):
                    st = e.stat()
                    parts.append(f"{sub}/{e.name}:{st.st_size}:{st.st_mtime_ns}")
    for package in ("mcp", "mcp_types"):
        spec = find_spec(package)
        origin = Path(spec.origin) if spec is not None and spec.origin else None
        if origin is None:
            parts.append(f"{package}:missing")
            continue
        site = origin.parent.parent
        with contextlib.suppress(OSError), os.scandir(site) as entries:
            parts.extend(sorted(e.name for e in entries if e.name.startswith(f"{package}-") and "-info" in e.name))
        st = origin.stat()
        parts.append(f"{origin}:{st.st_size}:{st.st_mtime_ns}")
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def request_key(message: Any) -> str | None:
    """The key an answer to `message` is kept under, or None when it is not a request of EARLY_METHODS."""
    if not isinstance(message, dict) or message.get("method") not in EARLY_METHODS or "id" not in message:
        return None
    return f"{message['method']}\n{json.dumps(message.get('params'), sort_keys=True, separators=(',', ':'))}"


class Answers:
    """The SDK's kept answers, as the `result` of each request key, for one fingerprint."""

    def __init__(self, path: Path, print_: str) -> None:
        self.path = path
        self.fingerprint = print_
        self.results: dict[str, Any] = {}
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return
        if isinstance(data, dict) and data.get("fingerprint") == print_ and isinstance(data.get("results"), dict):
            self.results = data["results"]

    @classmethod
    def default(cls) -> Answers:
        from ..tools.cachedir import cache_dir

        return cls(cache_dir() / FILE_NAME, fingerprint())

    def get(self, key: str) -> Any:
        return self.results.get(key)

    def keep(self, key: str, result: Any) -> None:
        if self.results.get(key) == result:
            return
        if key in self.results:
            log.warning("the kept MCP answer to %s was not the server's; replaced", key.split("\n", 1)[0])
        self.results.pop(key, None)
        self.results[key] = result
        while len(self.results) > MAX_KEPT:
            self.results.pop(next(iter(self.results)))
        text = json.dumps({"fingerprint": self.fingerprint, "results": self.results}, separators=(",", ":"))
        tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}.tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, self.path)
        except OSError as exc:  # an optimisation only: a folder that cannot be written is skipped
            log.info("cannot keep MCP answers in %s: %s", self.path, exc)
            with contextlib.suppress(OSError):
                tmp.unlink()


class Replies:
    """What the SDK's stdio writer sends: its answers to requests answered early are dropped (after being
    checked against the kept ones), and its answers to EARLY_METHODS requests are kept."""

    def __init__(self, answers: Answers, answered: dict[str, str]) -> None:
        self.answers = answers
        self.answered = answered
        """JSON of a request id -> its key, for requests already answered from `answers`."""
        self.learning: dict[str, str] = {}
        """JSON of a request id -> its key, for EARLY_METHODS requests the SDK has yet to answer."""

    def saw_request(self, line: str) -> None:
        """Note a line from the client (cheap unless it names one of EARLY_METHODS)."""
        if not any(m in line for m in EARLY_METHODS):
            return
        try:
            message = json.loads(line)
        except ValueError:
            return
        key = request_key(message)
        ident = json.dumps(message.get("id")) if key is not None else None
        if key is not None and ident is not None and ident not in self.answered:
            self.learning[ident] = key

    def passes(self, text: str) -> bool:
        """Whether the SDK's message `text` goes to the client."""
        if not (self.answered or self.learning):
            return True
        try:
            message = json.loads(text)
        except ValueError:
            return True
        if not isinstance(message, dict) or "id" not in message or "method" in message:
            return True
        ident = json.dumps(message["id"])
        key = self.answered.pop(ident, None)
        if key is not None:
            if "result" in message:
                self.answers.keep(key, message["result"])
            return False
        key = self.learning.pop(ident, None)
        if key is not None and "result" in message:
            self.answers.keep(key, message["result"])
        return True


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def front(wire_in: int, wire_out: int, answers: Answers, ready: threading.Event) -> tuple[bytes, dict[str, str]]:
    """Read the client's lines from `wire_in` until `ready` is set (or the client hangs up), answering each
    request that has a kept answer on `wire_out`. Returns every byte read (for the SDK) and the requests
    answered (JSON of the id -> key)."""
    received = bytearray()
    answered: dict[str, str] = {}
    scanned = 0
    opened = False
    while not ready.is_set():
        readable, _, _ = select.select([wire_in], [], [], 0.02)
        if not readable:
            continue
        chunk = os.read(wire_in, 65536)
        if not chunk:
            break
        received += chunk
        while (end := received.find(b"\n", scanned)) >= 0:
            line, scanned = bytes(received[scanned:end]), end + 1
            try:
                message = json.loads(line)
            except ValueError:
                continue
            key = request_key(message)
            result = answers.get(key) if key is not None else None
            ident = json.dumps(message.get("id")) if isinstance(message, dict) else "null"
            opening = key is not None and not key.startswith("tools/")
            if result is None or ident in answered or (opening and opened):
                continue  # a second opening request is the SDK's to answer (or refuse)
            opened = opened or opening
            reply = {"jsonrpc": "2.0", "id": message["id"], "result": result}
            _write_all(wire_out, json.dumps(reply, separators=(",", ":"), ensure_ascii=False).encode() + b"\n")
            answered[ident] = key  # type: ignore[assignment]
    return bytes(received), answered


def build_in_background(factory: Callable[[], Any]) -> tuple[threading.Event, list[Any]]:
    """Run `factory` in a thread; the event is set when it returned or raised (`[result]` or `[None, exc]`)."""
    ready = threading.Event()
    out: list[Any] = []

    def build() -> None:
        try:
            out.append(factory())
        except BaseException as exc:  # handed to the main thread, which raises it
            out[:] = [None, exc]
        finally:
            ready.set()

    threading.Thread(target=build, name="ltmem-mcp-build", daemon=True).start()
    return ready, out
