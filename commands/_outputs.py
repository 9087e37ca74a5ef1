"""Output folders and files: a command removes or overwrites only what an LT-Mem command wrote itself.

A folder a command writes into carries a marker file. A new or empty folder is claimed (marker written); a
folder with the marker is replaced only with `--force`; a folder holding anything without the marker is refused,
`--force` or not. The working folder, the home folder, `/` and every folder above them are always refused.
"""

from __future__ import annotations

import argparse
import json
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError

MARKER = ".ltmem-output"
"""Left in every output folder: its presence is the only licence to replace the folder's contents."""


def add_force(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--force",
        action="store_true",
        help=f"replace {what} if an earlier LT-Mem run wrote it (a folder holding other files is always refused)",
    )


def _protected(real: Path) -> str | None:
    """Why `real` may never be an output folder, or None."""
    cwd, home = Path.cwd().resolve(), Path.home().resolve()
    if real == Path(real.anchor):
        return "is the file system root"
    if real == cwd or real in cwd.parents:
        return "is the working folder or holds it"
    if real == home or real in home.parents:
        return "is the home folder or holds it"
    return None


def claim_folder(path: Path, *, command: str, option: str, force: bool) -> bool:
    """Make `path` an output folder of `command`; True if it was created now. Refuses (InputError, naming
    `path` as given) anything that is not new, empty, or marked by an earlier run and `--force`d."""
    shown = str(path)
    if path.parts[:1] == ("~",):
        raise InputError(f"{shown}: refusing an unexpanded home path; give the folder itself", field=option)
    real = path.resolve()
    why = _protected(real)
    if why:
        raise InputError(f"{shown} {why}: refusing to write there; give a new folder", field=option)
    if path.exists() and not path.is_dir():
        raise InputError(f"{shown} is a file, not a folder", field=option)
    created = not path.exists()
    if not created:
        entries = [e for e in path.iterdir() if e.name != MARKER]
        if entries and not (path / MARKER).is_file():
            raise InputError(
                f"{shown} holds files that LT-Mem did not write; refusing to touch them: give a new or empty folder",
                field=option,
            )
        if entries and not force:
            raise InputError(
                f"{shown} holds the output of an earlier run; pass --force to replace it, or give a new folder",
                field=option,
            )
        for entry in entries:  # marked by an earlier run and --force given: all of it is ours
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
    try:
        path.mkdir(parents=True, exist_ok=True)
        (path / MARKER).write_text(
            json.dumps({"written_by": f"ltmem {command}", "note": "LT-Mem may replace this folder (--force)"}) + "\n",
            encoding="utf-8",
        )
    except OSError as exc:
        raise InputError(f"cannot write {shown}: {exc.strerror}", field=option) from None
    return created


@contextmanager
def output_folder(path: Path, *, command: str, option: str, force: bool) -> Iterator[Path]:
    """`claim_folder`, and if the command then fails, remove the folder again when this run created it."""
    created = claim_folder(path, command=command, option=option, force=force)
    try:
        yield path
    except BaseException:
        if created:
            shutil.rmtree(path, ignore_errors=True)
        raise


def check_export_target(path: Path, *, option: str, schema: str) -> None:
    """An existing file may be overwritten only when it is an earlier document of `schema` (our own output)."""
    shown = str(path)
    if path.is_dir():
        raise InputError(f"{shown} is a folder, not a file", field=option)
    if not path.exists():
        return
    try:
        with path.open("rb") as f:
            head = f.read(4096).decode("utf-8", errors="replace")
    except OSError as exc:
        raise InputError(f"cannot read {shown}: {exc.strerror}", field=option) from None
    if f'"schema": "{schema}"' not in head and f'"schema":"{schema}"' not in head:
        raise InputError(
            f"{shown} exists and is not an earlier {schema} document; refusing to overwrite it", field=option
        )
