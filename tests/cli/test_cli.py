"""The console script: every subcommand has --help and is documented in the README."""

from __future__ import annotations

from pathlib import Path

import pytest

from ltmem.cli import COMMANDS, build_parser, main

README = Path(__file__).resolve().parents[2] / "README.md"


def test_every_command_is_registered() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert list(sub.choices) == list(COMMANDS)  # type: ignore[union-attr]


@pytest.mark.parametrize("name", COMMANDS)
def test_every_command_has_help(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0
    assert f"usage: ltmem {name}" in capsys.readouterr().out


@pytest.mark.parametrize("name", COMMANDS)
def test_every_command_is_documented_in_the_readme(name: str) -> None:
    assert f"`ltmem {name}" in README.read_text(encoding="utf-8")


def test_no_command_prints_help_and_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_the_demo_runs_end_to_end_on_its_default_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # What `make demo` runs: render, perceive, ingest, score, answer, plot (about a minute of the suite).
    assert main(["demo", "--out", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    assert "[2/6] rendering RGB-D recordings" in out and "[3/6] perceiving" in out
    assert "against the simulator's truth: event F1" in out and "answers match the simulator's truth" in out
    assert len(list((tmp_path / "demo" / "recordings").glob("session-*"))) == 10
    assert (tmp_path / "demo" / "memory" / "ltmem.sqlite").is_file()


def test_the_demo_runs_end_to_end_on_the_quick_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--no-render", "--out", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    assert "against the simulator's truth: event F1" in out
    assert "answers match the simulator's truth" in out
    assert (tmp_path / "demo" / "plots" / "volatility.png").stat().st_size > 10_000
    assert (tmp_path / "demo" / "memory" / "ltmem.sqlite").is_file()
