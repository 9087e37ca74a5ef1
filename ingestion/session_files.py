"""Reading `ltmem.session/v1` files: parse strictly, validate against the shipped schema, check what a
schema cannot (finite numbers, unique ids, one embedding dimension, image paths inside the folder)."""

from __future__ import annotations

import hashlib
import json
import math
import re
import unicodedata
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import pydantic

from ..errors import InputError
from ..models import Coverage, Observation, SessionFile, SessionInfo
from ..schemas import load_schema

MAX_FILE_BYTES = 512 * 1024 * 1024
MAX_COORDINATE_M = 1.0e6
"""Largest magnitude of a coordinate, extent or volume: beyond it distances overflow (and no room is that big)."""
MAX_EMBEDDING_VALUE = 1.0e15
"""Largest magnitude of an embedding component: vectors are normalised in float32, where larger squares overflow."""
MAX_METADATA_BYTES = 16 * 1024
"""Largest `session.metadata` as compact UTF-8 JSON: tools return it with every session, so it must stay small."""
_RFC3339 = re.compile(r"^\d{4}-\d{2}-\d{2}[Tt]\d{2}:\d{2}:\d{2}(\.\d+)?([Zz]|[+-]\d{2}:\d{2})$")


@dataclass(frozen=True)
class LoadedSession:
    """A validated session with where it came from and a digest of its canonical content."""

    session: SessionFile
    path: Path | None
    digest: str
    document: dict[str, Any]
    name: str = ""
    """The file as the user named it (messages use it; `path` is resolved)."""

    @property
    def shown(self) -> str:
        return self.name or (str(self.path) if self.path else "<document>")


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-finite number {name} is not allowed")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number {text} overflows to infinity")
    return value


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """Refuse an object with a repeated key: parsers disagree on which value wins."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"key {key!r} appears twice in one object")
        out[key] = value
    return out


def parse_json_strict(text: str, file: str) -> Any:
    try:
        return json.loads(
            text, parse_constant=_reject_constant, parse_float=_finite_float, object_pairs_hook=_unique_keys
        )
    except json.JSONDecodeError as exc:
        raise InputError(f"invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}", file=file) from None
    except ValueError as exc:
        raise InputError(f"invalid JSON: {exc}", file=file) from None
    except RecursionError:
        raise InputError("invalid JSON: nested too deeply", file=file) from None


def _check_unicode(document: Any, file: str) -> None:
    """Lone surrogates (e.g. an escaped "\\ud800") parse in Python but are not Unicode: SQLite and UTF-8 refuse them."""
    try:
        json.dumps(document, ensure_ascii=False).encode("utf-8")
    except UnicodeEncodeError as exc:
        bad = exc.object[exc.start : exc.end]
        raise InputError(f"invalid Unicode: lone surrogate {bad!r} is not a character", file=file) from None
    except (RecursionError, ValueError):
        raise InputError("invalid JSON: nested too deeply", file=file) from None


def _json_path(path: Any) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(document)"


def canonical_digest(document: dict[str, Any]) -> str:
    text = json.dumps(document, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _has_control(text: str) -> bool:
    return any(unicodedata.category(ch) in ("Cc", "Cf") for ch in text)


def _check_size(document: Any, file: str, schema: dict[str, Any]) -> None:
    """Refuse an over-long observation list before full validation, which would spend minutes on it."""
    limit = int(schema["properties"]["observations"]["maxItems"])
    observations = document.get("observations") if isinstance(document, dict) else None
    if isinstance(observations, list) and len(observations) > limit:
        raise InputError(
            f"{len(observations)} observations, more than the {limit} allowed", file=file, field="observations"
        )


def _model_input(document: dict[str, Any]) -> dict[str, Any]:
    """The document without unknown fields, which the schema allows (they stay in the stored document) and the
    models do not keep."""
    known = set(Observation.model_fields)
    out = {**document, "observations": [{k: v for k, v in o.items() if k in known} for o in document["observations"]]}
    out["session"] = {k: v for k, v in document["session"].items() if k in SessionInfo.model_fields}
    if isinstance(document.get("coverage"), dict):
        out["coverage"] = {k: v for k, v in document["coverage"].items() if k in Coverage.model_fields}
    return out


def _check_session_info(session: dict[str, Any], file: str) -> None:
    """What the schema cannot say about `session`: an RFC 3339 time and a bounded metadata size."""
    session_id = session.get("id")
    if session_id is not None and _has_control(session_id):
        raise InputError("control characters are not allowed", file=file, field="session.id")
    when = session.get("recorded_at")
    if when is not None:
        try:
            valid = bool(_RFC3339.match(when)) and datetime.fromisoformat(when.upper()) is not None
        except ValueError:
            valid = False
        if not valid:
            raise InputError(
                f"{when[:64]!r} is not an RFC 3339 time stamp (e.g. 2026-03-04T10:00:00Z)",
                file=file,
                field="session.recorded_at",
            )
    size = len(json.dumps(session.get("metadata", {}), separators=(",", ":"), ensure_ascii=False).encode("utf-8"))
    if size > MAX_METADATA_BYTES:
        raise InputError(
            f"metadata is {size} bytes as JSON, more than the {MAX_METADATA_BYTES} allowed",
            file=file,
            field="session.metadata",
        )


def validate_document(document: Any, file: str, base_dir: Path | None = None) -> SessionFile:
    """Validate a parsed document; raises InputError naming the file and field."""
    import jsonschema  # here, not at the top: `ltmem tool` reads its --args with this module and never a session

    schema = load_schema("session.v1")
    _check_size(document, file, schema)
    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(document), key=lambda e: (len(e.absolute_path), list(e.absolute_path)))
    if errors:
        err = errors[0]
        message = err.message if len(err.message) <= 200 else err.message[:200] + "..."
        raise InputError(message, file=file, field=_json_path(err.absolute_path))
    _check_unicode(document, file)
    _check_session_info(document["session"], file)
    seen: set[str] = set()
    dim: int | None = None
    for i, obs in enumerate(document["observations"]):
        where = f"observations[{i}]"
        if obs["id"] in seen:
            raise InputError(f"duplicate observation id {obs['id']!r}", file=file, field=f"{where}.id")
        seen.add(obs["id"])
        for key in ("id", "label"):
            if _has_control(obs[key]):
                raise InputError("control characters are not allowed", file=file, field=f"{where}.{key}")
        if not obs["label"].strip():
            raise InputError("label is blank", file=file, field=f"{where}.label")
        emb = obs.get("embedding")
        if emb is not None:
            if dim is None:
                dim = len(emb)
            elif len(emb) != dim:
                raise InputError(
                    f"embedding has {len(emb)} dimensions, earlier observations have {dim}",
                    file=file,
                    field=f"{where}.embedding",
                )
            if any(abs(x) > MAX_EMBEDDING_VALUE for x in emb):
                raise InputError(
                    f"embedding values must lie within +-{MAX_EMBEDDING_VALUE:g}", file=file, field=f"{where}.embedding"
                )
            if not np.any(np.asarray(emb, dtype=np.float64).astype(np.float32)):
                raise InputError("embedding is all zeros (in float32)", file=file, field=f"{where}.embedding")
        for key in ("centroid", "extent", "volume"):
            value = obs.get(key)
            values = value if isinstance(value, list) else [] if value is None else [value]
            if any(abs(x) > MAX_COORDINATE_M for x in values):
                raise InputError(f"{key} must lie within +-{MAX_COORDINATE_M:g} m", file=file, field=f"{where}.{key}")
        image = obs.get("image")
        if image is not None:
            p = Path(image)
            if p.is_absolute() or ".." in p.parts:
                raise InputError("image path must stay inside the session's folder", file=file, field=f"{where}.image")
    for j, box in enumerate((document.get("coverage") or {}).get("boxes", [])):
        if any(abs(x) > MAX_COORDINATE_M for x in box):
            raise InputError(f"box must lie within +-{MAX_COORDINATE_M:g} m", file=file, field=f"coverage.boxes[{j}]")
        if any(box[k] > box[k + 3] for k in range(3)):
            raise InputError("box min exceeds max", file=file, field=f"coverage.boxes[{j}]")
    try:
        return SessionFile.model_validate(_model_input(document))
    except pydantic.ValidationError as exc:  # the checks above should leave nothing; never a traceback
        err = exc.errors()[0]
        raise InputError(err["msg"], file=file, field=_json_path(err["loc"])) from None


def load_session(path: str | Path) -> LoadedSession:
    path = Path(path)
    name = str(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise InputError("no such file", file=name) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", file=name) from None
    if path.is_dir():
        raise InputError("is a folder, not a session file", file=name)
    if size > MAX_FILE_BYTES:
        raise InputError(f"file is {size} bytes, larger than the {MAX_FILE_BYTES} allowed", file=name)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text", file=name) from None
    document = parse_json_strict(text, name)
    session = validate_document(document, name, path.parent)
    digest = canonical_digest(document)
    return LoadedSession(session=session, path=path.resolve(), digest=digest, document=document, name=name)


def session_from_document(document: dict[str, Any], name: str = "<document>") -> LoadedSession:
    session = validate_document(document, name)
    return LoadedSession(session=session, path=None, digest=canonical_digest(document), document=document)
