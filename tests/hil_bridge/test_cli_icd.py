"""``tasr-fil icd``: prints, writes and checks the interface control document."""

from __future__ import annotations

from pathlib import Path

import pytest

from hil_bridge import cli
from protocols.icd import render_icd


def test_prints_without_options(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["icd"]) == 0
    assert capsys.readouterr().out == render_icd()


def test_out_then_check(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "icd.md"
    assert cli.main(["icd", "--out", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == render_icd()
    assert cli.main(["icd", "--check", str(out)]) == 0
    assert capsys.readouterr().err == ""


def test_check_of_a_changed_file_exits_1_with_the_diff(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "icd.md"
    out.write_text(render_icd().replace("CAN bus", "CAN bux", 1), encoding="utf-8")
    assert cli.main(["icd", "--check", str(out)]) == 1
    captured = capsys.readouterr()
    assert "-" in captured.out and "CAN bux" in captured.out  # the unified diff
    (line,) = captured.err.splitlines()
    assert line.startswith(f"tasr-fil icd: {out} differs from the code")


@pytest.mark.parametrize(
    ("option", "kind", "message"),
    [
        ("--check", "missing", "No such file or directory"),
        ("--check", "directory", "is a directory"),
        ("--check", "not-utf8", "is not UTF-8 text"),
        ("--out", "directory", "is a directory"),
        ("--out", "under-a-file", "Not a directory"),
    ],
)
def test_bad_file_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str, kind: str, message: str
) -> None:
    path = tmp_path / "icd.md"
    if kind == "directory":
        path.mkdir()
    elif kind == "not-utf8":
        path.write_bytes(b"\xff\xfe")
    elif kind == "under-a-file":
        (tmp_path / "file").write_bytes(b"x")
        path = tmp_path / "file" / "icd.md"
    assert cli.main(["icd", option, str(path)]) == 2
    captured = capsys.readouterr()
    (line,) = captured.err.splitlines()
    assert line.startswith("tasr-fil icd: error: ") and str(path) in line and message in line
    assert captured.out == ""
