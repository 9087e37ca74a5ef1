"""Output folders and files: a command removes or overwrites only what an LT-Mem command wrote itself."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ltmem.cli import main
from ltmem.commands._outputs import MARKER

# Each command with an output folder, as (arguments before the folder, option); the folder comes last.
FOLDER_COMMANDS = {
    "demo --out": (["demo", "--no-render", "--out"]),
    "simulate --out": (["simulate", "--seed", "1", "--sessions", "3", "--misaligned", "0", "--out"]),
    "perceive --out": (["perceive", "no-such-recording", "--out"]),
    "eval --workdir": (["eval", "--simulate", "1", "--method", "geometric", "--workdir"]),
    "eval --plots": (["eval", "--simulate", "1", "--method", "geometric", "--plots"]),
}


@pytest.fixture
def users_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("months of work", encoding="utf-8")
    (folder / "sub").mkdir()
    (folder / "sub" / "data.bin").write_bytes(b"\x00\x01")
    return folder


def _untouched(folder: Path) -> bool:
    return (folder / "notes.txt").read_text(encoding="utf-8") == "months of work" and (
        folder / "sub" / "data.bin"
    ).read_bytes() == b"\x00\x01"


@pytest.mark.parametrize("force", [False, True], ids=["plain", "force"])
@pytest.mark.parametrize("command", list(FOLDER_COMMANDS))
def test_a_folder_holding_user_files_is_refused_and_left_intact(
    command: str, force: bool, users_folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [*FOLDER_COMMANDS[command], str(users_folder), *(["--force"] if force else [])]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert f"{users_folder} holds files that LT-Mem did not write" in err and "Traceback" not in err
    assert _untouched(users_folder) and not (users_folder / MARKER).exists()


@pytest.mark.parametrize("where", [".", "home", "/", "parent of the working folder"])
@pytest.mark.parametrize("command", ["demo --out", "simulate --out", "eval --workdir"])
def test_the_working_folder_home_and_root_are_always_refused(
    command: str, where: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    home = tmp_path / "home"
    work = home / "project"
    work.mkdir(parents=True)
    (work / "keep.txt").write_text("x", encoding="utf-8")
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(work)
    target = {"home": str(home), "parent of the working folder": ".."}.get(where, where)
    assert main([*FOLDER_COMMANDS[command], target, "--force"]) == 1
    assert "refusing to write there" in capsys.readouterr().err
    assert sorted(p.name for p in work.iterdir()) == ["keep.txt"]
    assert sorted(p.name for p in home.iterdir()) == ["project"]


def test_force_replaces_a_folder_that_an_earlier_run_marked(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    argv = FOLDER_COMMANDS["simulate --out"]
    assert main([*argv, str(out)]) == 0
    assert (out / MARKER).is_file() and (out / "ground_truth.json").is_file()
    assert main([*argv, str(out)]) == 1  # an earlier run's output: only with --force
    assert "pass --force to replace it" in capsys.readouterr().err
    (out / "stale.txt").write_text("old output", encoding="utf-8")
    assert main([*argv, str(out), "--force"]) == 0
    assert not (out / "stale.txt").exists() and (out / MARKER).is_file()


def test_an_empty_folder_is_claimed(tmp_path: Path) -> None:
    out = tmp_path / "empty"
    out.mkdir()
    assert main([*FOLDER_COMMANDS["simulate --out"], str(out)]) == 0
    assert json.loads((out / MARKER).read_text(encoding="utf-8"))["written_by"] == "ltmem simulate"


def test_perceive_with_a_bad_recording_leaves_no_folder_behind(tmp_path: Path) -> None:
    out = tmp_path / "new"
    assert main([*FOLDER_COMMANDS["perceive --out"], str(out)]) == 1
    assert not out.exists()


def test_export_out_replaces_an_earlier_export_but_never_another_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from support.memories import shared_memory

    mem, _ = shared_memory()
    precious = tmp_path / "thesis.json"
    precious.write_text('{"chapter": 1}', encoding="utf-8")
    assert main(["export", "--memory", str(mem), "--out", str(precious)]) == 1
    assert f"{precious} exists and is not an earlier ltmem.export/v1 document" in capsys.readouterr().err
    assert precious.read_text(encoding="utf-8") == '{"chapter": 1}'
    out = tmp_path / "export.json"
    assert main(["export", "--memory", str(mem), "--out", str(out)]) == 0
    first = out.read_bytes()
    assert main(["export", "--memory", str(mem), "--out", str(out)]) == 0  # its own earlier output
    assert out.read_bytes() == first
    assert main(["export", "--memory", str(mem), "--out", str(tmp_path)]) == 1


def test_ltmem_tools_json_prints_the_schemas_the_mcp_server_publishes(capsys: pytest.CaptureFixture[str]) -> None:
    from ltmem.tools.registry import TOOLS

    assert main(["tools", "--json"]) == 0
    printed = {t["name"]: t["output_schema"] for t in json.loads(capsys.readouterr().out)}
    assert printed == {t.name: t.output_schema for t in TOOLS}
