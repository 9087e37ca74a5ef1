"""Every subcommand, given broken inputs, fails with one clear line (exit 1, or 2 for a bad option): no output
ever holds a traceback. A new command must add its cases here (checked)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ltmem.cli import COMMANDS, main

# {name} placeholders: damaged (ltmem.sqlite not a database), empty (a folder without a memory), user (a folder of
# the user's files), badjson (a truncated session file), missing (a path that does not exist), good (a memory).
CASES: dict[str, list[str]] = {
    "demo": ["--out {user}", "--out {badjson}", "--out .", "--seed x"],
    "ingest": [
        "--memory {good} {missing}",
        "--memory {good} {badjson}",
        "--memory {good} {user}",
        "--memory {damaged} {badjson}",
        "--memory {badjson} {badjson}",
    ],
    "export": [
        "--memory {missing}",
        "--memory {damaged}",
        "--memory {empty}",
        "--memory {good} --environment attic",
        "--memory {good} --out {user}",
        "--memory {good} --out {badjson}",
    ],
    "reindex": ["--memory {damaged}", "--memory {badjson}", "--memory {good} --environment attic"],
    "check": ["--memory {missing}", "--memory {damaged}", "--memory {badjson}"],
    "serve": [
        "--memory {missing}",
        "--memory {damaged}",
        "--memory {empty}",
        "--memory {good} --transport http --path mcp",
        "--memory {good} --transport http --path ''",
        "--memory {good} --transport http --port 99999",
        "--memory {good} --transport http --token-file {empty_file}",
        "--memory {good} --transport http --token-file {missing}",
        "--memory {good} --transport http --host 0.0.0.0",
    ],
    "tools": ["--bogus"],
    "tool": [
        "nope --memory {good}",
        "get_live --memory {good} --args '{{'",
        "get_live --memory {good} --args []",
        "get_live --memory {good} --args '{{\"as_of_session\": NaN}}'",
        "list_events --memory {good} --args '{{\"session_from\": 9223372036854775808}}'",
        "get_live --memory {good} --args '{{\"as_of_session\": true}}'",
        "get_live --memory {damaged}",
        "get_live --memory {missing}",
        'session_stats --memory {good} --args \'{{"label": "no such thing"}}\'',
    ],
    "ask": [
        "--memory {damaged} 'where is the chair?'",
        "--memory {missing} 'where is the chair?'",
        "--memory {good} ''",
        "--memory {good} --environment attic 'where is the chair?'",
    ],
    "simulate": [
        "--seed 1 --out {user}",
        "--seed 1 --out {missing} --sessions 0",
        "--seed 1 --out {missing} --noise -1",
        "--seed 1 --out {missing} --embedding-dim 0",
        "--seed x --out {missing}",
    ],
    "perceive": [
        "{missing} --out {missing}",
        "{badjson} --out {missing}",
        "{user} --out {missing}",
        "{user} --out {user}",
    ],
    "eval": [
        "",
        "{user}",
        "{missing}",
        "--simulate a-b",
        "--simulate 1 --workdir {user}",
        "--simulate 1 --plots {user}",
        "--ltmem-demo {missing}",
        "--ltmem-demo {missing} --look-alikes",
        "--simulate 1 --look-alikes",
    ],
    "migrate": [
        "--from {missing} --to {missing}",
        "--from {good} --to {good}",
        "--from {damaged} --to {missing}",
        "--from {good} --to {user}",
        "--from {good} --to {badjson}",
        "--from {good} --to postgresql://ltmem:secret@127.0.0.1:1/db",
        "--from {good} --to 'postgresql://a b'",
    ],
    "bench": ["--sizes abc", "--sizes 0", "--sizes -5", "--memory {good}"],
}


def test_every_command_has_broken_input_cases() -> None:
    assert set(CASES) == set(COMMANDS)


@pytest.fixture(scope="module")
def places(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    from support.memories import shared_memory

    root = tmp_path_factory.mktemp("broken")
    (root / "damaged").mkdir()
    (root / "damaged" / "ltmem.sqlite").write_bytes(b"this is not a database" * 100)
    (root / "empty").mkdir()
    (root / "user").mkdir()
    (root / "user" / "thesis.tex").write_text("months of work", encoding="utf-8")
    (root / "bad.json").write_text('{"schema": "ltmem.session/v1", "environ', encoding="utf-8")
    (root / "empty-token").write_text("", encoding="utf-8")
    return {
        "damaged": str(root / "damaged"),
        "empty": str(root / "empty"),
        "user": str(root / "user"),
        "badjson": str(root / "bad.json"),
        "missing": str(root / "missing"),
        "good": str(shared_memory(seed=7)[0]),
        "empty_file": str(root / "empty-token"),
    }


@pytest.mark.parametrize(
    ("command", "args"), [(c, a) for c in COMMANDS for a in CASES.get(c, [])], ids=lambda v: str(v)[:60]
)
def test_broken_input_is_one_line_never_a_traceback(
    command: str, args: str, places: dict[str, str], capsys: pytest.CaptureFixture[str]
) -> None:
    import shlex

    argv = [command, *shlex.split(args.format(**places))]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: a bad option
        code = exc.code
    out = capsys.readouterr()
    assert code in (1, 2), (argv, code, out.err)
    assert "Traceback" not in out.out + out.err
    errors = [line for line in out.err.splitlines() if "error" in line.lower()]
    assert len(errors) == 1, out.err
    assert (Path(places["user"]) / "thesis.tex").read_text(encoding="utf-8") == "months of work"
