"""The README and docs/ lead somewhere: every relative link and `#anchor` resolves (anchors as GitHub makes them
from headings), and every command in the README's command table answers `ltmem COMMAND --help`."""

from __future__ import annotations

import re
import unicodedata
from pathlib import Path

import pytest

from ltmem.cli import COMMANDS, main

ROOT = Path(__file__).resolve().parents[2]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^ {0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
FENCE = re.compile(r"^ {0,3}(```|~~~)")


def _prose(text: str) -> list[str]:
    """The lines outside fenced code blocks, with inline code spans blanked (links in code are not links)."""
    out, fenced = [], False
    for line in text.splitlines():
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            out.append(line)
    return out


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: the rendered text lower-cased, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link's text stays, its target goes
    text = re.sub(r"<[^>]+>", "", text).replace("`", "")
    kept = "".join(c for c in text.lower() if c in " -_" or unicodedata.category(c)[0] in "LNM")
    return kept.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """Every anchor a document's headings give it, repeats numbered as GitHub numbers them ("x", "x-1", ...)."""
    seen: dict[str, int] = {}
    out: set[str] = set()
    for line in _prose(path.read_text(encoding="utf-8")):
        m = HEADING.match(line)
        if not m:
            continue
        base = slug(m.group(2))
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def links(path: Path) -> list[str]:
    targets = []
    for line in _prose(path.read_text(encoding="utf-8")):
        targets += LINK.findall(re.sub(r"`[^`]*`", "", line))
    return targets


def test_slugs_are_githubs() -> None:
    assert slug("Scaling benchmark (`ltmem bench`)") == "scaling-benchmark-ltmem-bench"
    assert slug("Running a fleet: PostgreSQL") == "running-a-fleet-postgresql"
    assert slug("Re-identification (E1–E5)") == "re-identification-e1e5"
    assert slug("The [session file](formats.md) & *its* `index`") == "the-session-file--its-index"


def test_the_link_reader_finds_links_and_skips_code(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text("See [a](a.md#x) and ![b](b.png).\n`[c](c.md)`\n```\n[d](d.md)\n# Y\n```\n# X\n# X\n")
    assert links(page) == ["a.md#x", "b.png"]
    assert anchors(page) == {"x", "x-1"}


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_and_anchor_resolves(document: Path) -> None:
    broken = []
    for target in links(document):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # https:, mailto:, ...: not ours to check
            continue
        file, _, anchor = target.partition("#")
        where = (document.parent / file).resolve() if file else document
        if not where.exists():
            broken.append(f"{target}: no {where.relative_to(ROOT) if where.is_relative_to(ROOT) else where}")
        elif anchor and (where.suffix != ".md" or anchor not in anchors(where)):
            broken.append(f"{target}: no heading gives #{anchor}")
    assert broken == []


def table_commands() -> list[str]:
    """The commands of the README's `## Commands` table, by their first word after `ltmem`."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("\n## Commands\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^\| `ltmem ([a-z][a-z-]*)\b", section, flags=re.M)


def test_the_command_table_lists_every_command_once() -> None:
    assert sorted(table_commands()) == sorted(COMMANDS)


@pytest.mark.parametrize("command", table_commands())
def test_every_command_in_the_table_answers_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0
    assert f"usage: ltmem {command}" in capsys.readouterr().out
