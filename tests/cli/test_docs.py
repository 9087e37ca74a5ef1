"""What the README and `--help` say matches what the code does (file names, where a token comes from)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ltmem.cli import main

README = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")


def test_the_readme_names_perceives_files_as_they_are_written() -> None:
    from ltmem.perception.pipeline import session_file_name

    name = session_file_name("lab-sim", 1)
    assert name == "lab-sim.s001.json"
    perceive_section = README.split("## Perception", 1)[1].split("\n## ", 1)[0]
    assert f"`{name}`" in perceive_section


def test_serve_help_says_ltmem_token_holds_the_token_itself(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["serve", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "$LTMEM_TOKEN holds the token itself (not a path)" in text
    assert "`$LTMEM_TOKEN` holds the token itself" in README


def test_the_readme_lists_the_limits() -> None:
    for limit in ("16 KiB", "256 KiB", "256; closed after 5 minutes idle", "failed authentications included"):
        assert limit in README, limit
