"""What the README, docs/ and `--help` say matches what the code does (file names, where a token comes from)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ltmem.cli import main

ROOT = Path(__file__).resolve().parents[2]
README = "\n".join(p.read_text(encoding="utf-8") for p in [ROOT / "README.md", *sorted(ROOT.glob("docs/*.md"))])


def test_the_readme_names_perceives_files_as_they_are_written() -> None:
    from ltmem.perception.pipeline import session_file_name

    name = session_file_name("lab-sim", 1)
    assert name == "lab-sim.s001.json"
    perception = (ROOT / "docs" / "perception.md").read_text(encoding="utf-8")
    perceive_section = perception.split("## `ltmem perceive`", 1)[1].split("\n## ", 1)[0]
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
