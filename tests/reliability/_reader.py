"""A plain reader process for the concurrency test: `python _reader.py MEM REFERENCE STOP MODE`.

Reads the memory's export in a loop until the STOP file exists (at most 120 s) and checks each one against
the uninterrupted run's export after as many sessions (REFERENCE: a JSON list, element k for k sessions).
MODE `held` keeps one read-only store open for the whole loop; `reopen` opens a new one for every read.
Prints "ready" once the first read succeeded, then one JSON line: reads, mismatches, errors, sessions seen.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path


def main() -> int:
    mem, reference_file, stop, mode = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]), sys.argv[4]
    from ltmem.store.sqlite import SqliteStore

    reference = json.loads(reference_file.read_text(encoding="utf-8"))
    reads = mismatches = 0
    errors: list[str] = []
    seen: set[int] = set()
    held = SqliteStore(mem, read_only=True) if mode == "held" else None
    deadline = time.monotonic() + 120
    ready = False
    while time.monotonic() < deadline and not (ready and stop.exists()):
        try:
            store = held or SqliteStore(mem, read_only=True)
            try:
                export = store.export()
            finally:
                if held is None:
                    store.close()
            k = len(export.sessions)
            seen.add(k)
            reads += 1
            if export.model_dump_json(by_alias=True, indent=1) != reference[k]:
                mismatches += 1
        except Exception as exc:  # every error is a failure the test reports
            errors.append(f"{type(exc).__name__}: {exc}")
        if not ready:
            ready = True
            print("ready", flush=True)
        time.sleep(0.005)  # leave the writer a core (the test runs on two)
    if held is not None:
        held.close()
    print(json.dumps({"reads": reads, "mismatches": mismatches, "errors": errors[:20], "seen": sorted(seen)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
