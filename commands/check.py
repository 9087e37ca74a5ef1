"""`ltmem check`: is the memory sound? SQLite's integrity check plus the store's own invariants."""

from __future__ import annotations

import argparse

from ._common import add_memory

HELP = "check a memory: SQLite's integrity check and the store's invariants (read-only; exit 1 on a problem)"


def configure(parser: argparse.ArgumentParser) -> None:
    add_memory(parser)


def run(args: argparse.Namespace) -> int:
    from ..errors import DamagedStoreError
    from ..store.check import check_store
    from ..store.opening import open_store

    try:
        with open_store(args.memory, read_only=True) as store:
            report = check_store(store)
            path = getattr(store, "db_path", store.where)
    except DamagedStoreError as exc:
        raise DamagedStoreError(exc.path, exc.reason, suggest_check=False) from None
    for note in report.notes:
        print(f"note: {note}")
    if report.problems:
        for problem in report.problems:
            print(f"problem: {problem}")
        raise DamagedStoreError(path, f"{len(report.problems)} problem(s) found", suggest_check=False)
    print(
        f"{path}: ok ({report.checks} checks passed; {report.environments} environment(s), "
        f"{report.sessions} session(s))"
    )
    return 0
