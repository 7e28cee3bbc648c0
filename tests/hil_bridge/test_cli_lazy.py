"""The command line imports only what a command needs: ``--help``, ``--version`` and
``params`` load no command module and none of the run machinery; ``--version`` names the
installed distribution's version."""

from __future__ import annotations

import importlib.metadata
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from hil_bridge import cli

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("matplotlib", "multiprocessing", "numpy", "hil_bridge.modes", "hil_bridge.assembly")
RUN_MACHINERY = ("firmware_py.stm32", "sim_plant", "mcap", "hil_bridge.recording")


def loaded_after(*argv: str) -> tuple[int, list[str], str]:
    """Exit status, modules loaded and stdout of ``main(argv)`` in a fresh interpreter."""
    code = (
        "import contextlib, io, json, sys\n"
        "from hil_bridge.cli import main\n"
        "out = io.StringIO()\n"
        "with contextlib.redirect_stdout(out):\n"
        f"    status = main({list(argv)!r})\n"
        "print(json.dumps([status, sorted(sys.modules), out.getvalue()]))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code],
        check=False,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    status, modules, out = json.loads(res.stdout)
    return status, modules, out


def _present(modules: list[str], prefixes: tuple[str, ...]) -> list[str]:
    return [m for m in modules if any(m == p or m.startswith(p + ".") for p in prefixes)]


@pytest.mark.parametrize("argv", [("--help",), ("--version",), ("params",)])
def test_help_version_and_params_import_no_run_machinery(argv: tuple[str, ...]) -> None:
    status, modules, out = loaded_after(*argv)
    assert status == 0 and out
    assert _present(modules, (*HEAVY, *RUN_MACHINERY)) == []
    commands = [m for m in modules if m.startswith("hil_bridge.commands.")]
    assert commands == (["hil_bridge.commands.params"] if argv == ("params",) else [])


def test_help_lists_every_command_with_its_help_line() -> None:
    _, _, out = loaded_after("--help")
    for name, (_, help_text) in cli.COMMANDS.items():
        assert any(line.split() == [name, *help_text.split()] for line in out.splitlines()), name


def test_icd_imports_no_run_machinery() -> None:
    status, modules, out = loaded_after("icd")
    assert status == 0 and out.startswith("# ")
    assert _present(modules, (*HEAVY, "firmware_py.stm32", "sim_plant")) == []
    assert [m for m in modules if m.startswith("hil_bridge.commands.")] == [
        "hil_bridge.commands.icd"
    ]


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_a_command_imports_only_its_own_module(name: str) -> None:
    status, modules, out = loaded_after(name, "--help")
    assert status == 0 and f"usage: tasr-fil {name}" in out
    own = cli.COMMANDS[name][0]
    others = [m for m, _ in cli.COMMANDS.values() if m != own]
    assert own in modules
    assert [m for m in others if m in modules] == []
    if name in ("run", "params", "icd", "inspect", "replay"):
        assert _present(modules, ("matplotlib", "multiprocessing")) == []


def test_version_is_the_installed_distribution_s(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out == f"tasr-fil {importlib.metadata.version('tasr-fil')}\n"


def test_version_falls_back_to_pyproject(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str) -> str:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", missing)
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert cli.package_version() == pyproject["project"]["version"]


def test_console_script_version_and_help() -> None:
    for argv, expected in ((["--version"], "tasr-fil "), (["--help"], "usage: tasr-fil")):
        res = subprocess.run(
            [sys.executable, "-m", "hil_bridge", *argv],
            check=False,
            capture_output=True,
            text=True,
            cwd=ROOT,
            timeout=120,
        )
        assert res.returncode == 0 and res.stdout.startswith(expected) and res.stderr == ""


def test_an_inprocess_run_without_figures_loads_only_its_mode(tmp_path: Path) -> None:
    argv = ["run", "spiral", "--set", "duration_s=0.2", "--set", "mode=inprocess"]
    argv += ["--set", "output.figures=false", "--quiet", "--out", str(tmp_path)]
    status, modules, out = loaded_after(*argv)
    assert status == 0 and "wrote 3 files" in out
    assert "hil_bridge.modes.inprocess" in modules
    unwanted = ("matplotlib", "multiprocessing", "hil_bridge.modes.lockstep")
    assert _present(modules, (*unwanted, "hil_bridge.modes.realtime")) == []
