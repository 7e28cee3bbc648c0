"""Every error path of the command line ends in one line on stderr and a non-zero exit
status (2 for bad input), never a traceback: output directories, scenario files, usage
errors, OS errors, internal errors, Ctrl-C and SIGTERM."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
import types
from collections.abc import Iterator
from pathlib import Path

import pytest

from hil_bridge import cli, outputs
from hil_bridge.commands import run as run_cmd

ROOT = Path(__file__).resolve().parents[2]
SHORT = ("--set", "duration_s=0.2", "--set", "output.figures=false", "--quiet")


def one_line(err: str) -> str:
    """The single stderr line of an error path (asserting it is one and no traceback)."""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture
def no_compute(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[str]]:
    """Every mode's runner replaced by one that records that it was called."""
    called: list[str] = []

    def runner(mode: str) -> run_cmd.ModeRunner:
        def fake(*_args: object) -> run_cmd.ModeOutcome:
            called.append(mode)
            raise AssertionError("the run was computed before the output directory was checked")

        return fake

    for mode in list(run_cmd.MODES):
        monkeypatch.setitem(run_cmd.MODES, mode, runner(mode))
    yield called


def writable(directory: Path) -> bool:
    """Whether a file can be created in ``directory`` (root writes into a mode-555 one)."""
    probe = directory / "probe"
    try:
        probe.write_bytes(b"")
    except OSError:
        return False
    probe.unlink()
    return True


# --- the output directory ----------------------------------------------------------------


@pytest.mark.parametrize("mode", ["inprocess", "lockstep"])
def test_out_under_a_regular_file_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_compute: list[str], mode: str
) -> None:
    (tmp_path / "file").write_text("x")
    out = tmp_path / "file" / "run"
    assert cli.main(["run", "spiral", *SHORT, f"--set=mode={mode}", "--out", str(out)]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith("tasr-fil run: error: ") and str(out) in line
    assert f"lies under {tmp_path / 'file'}, which is not a directory" in line
    assert no_compute == []


def test_out_that_is_a_regular_file_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_compute: list[str]
) -> None:
    (tmp_path / "file").write_text("x")
    assert cli.main(["run", "spiral", *SHORT, "--out", str(tmp_path / "file")]) == 2
    assert "is not a directory" in one_line(capsys.readouterr().err)
    assert no_compute == []


def test_out_in_proc_is_refused(capsys: pytest.CaptureFixture[str], no_compute: list[str]) -> None:
    assert cli.main(["run", "spiral", *SHORT, "--out", "/proc/x"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "cannot create output directory /proc/x" in line
    assert no_compute == []


def test_out_on_a_read_only_directory_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_compute: list[str]
) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if writable(ro):
            # the user's rights: root ignores the mode bits (issue 8 made the check)
            pytest.skip(
                "this user writes into a mode-555 directory anyway (root): the user's rights: "
                "no issue removes this skip"
            )
        argv = ["run", "spiral", *SHORT, "--set", "output.mcap=false", "--out", str(ro)]
        assert cli.main(argv) == 2
        line = one_line(capsys.readouterr().err)
        assert f"cannot write into output directory {ro}" in line
        assert cli.main(["run", "spiral", *SHORT, "--out", str(ro / "sub")]) == 2
        assert f"cannot create output directory {ro / 'sub'}" in capsys.readouterr().err
        assert no_compute == []
    finally:
        ro.chmod(0o755)


def test_unwritable_directory_is_refused_before_the_run_without_a_recording(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    no_compute: list[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The OS refuses to create a file (EACCES, as for a non-root user in a mode-555 dir)."""

    def refuse(*_args: object, **_kwargs: object) -> tuple[int, str]:
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(tmp_path))

    monkeypatch.setattr(outputs.tempfile, "mkstemp", refuse)
    argv = ["run", "spiral", *SHORT, "--set", "output.mcap=false", "--out", str(tmp_path)]
    assert cli.main(argv) == 2
    line = one_line(capsys.readouterr().err)
    assert line == (
        f"tasr-fil run: error: cannot write into output directory {tmp_path}: Permission denied"
    )
    assert no_compute == [] and list(tmp_path.iterdir()) == []


def test_vectors_and_reproduce_check_the_output_directory_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "file").write_text("x")
    out = str(tmp_path / "file" / "out")
    started = time.perf_counter()
    assert cli.main(["vectors", "spiral", "--out", out]) == 2
    assert "is not a directory" in one_line(capsys.readouterr().err)
    assert cli.main(["reproduce", "--out", out]) == 2
    assert "is not a directory" in one_line(capsys.readouterr().err)
    assert time.perf_counter() - started < 30.0  # refused, not computed (reproduce: minutes)


def test_default_output_directory_is_runs_slash_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    argv = ["run", "spiral", *SHORT, "--set", "mode=inprocess", "--set", "name=short_one"]
    assert cli.main(argv) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]
    written = sorted(p.name for p in (tmp_path / "runs" / "short_one").iterdir())
    assert written == ["run_info.json", "summary.json", "timeseries.npz"]
    assert cli.main([*argv[:-1], "name=../escape"]) == 2
    assert "name = '../escape'" in one_line(capsys.readouterr().err)


# --- the scenario file ---------------------------------------------------------------------


def _deep_tables(n: int) -> str:
    return "".join("[" + ".".join(["a"] * k) + "]\n" for k in range(1, n + 1))


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "an existing .toml file"),
        ("directory", "an existing .toml file"),
        (b"\xff\xfe beta = 1\n", "a UTF-8 text file (byte 0 is not UTF-8)"),
        (b"beta = [\n", "valid TOML"),
        (b"beta = 1\nbeta = 2\n", "valid TOML"),
        (_deep_tables(1000).encode(), "at most 8 levels of tables"),
        (b"a = " + b"{b = " * 1000 + b"1" + b"}" * 1000 + b"\n", "nested less deeply"),
        (b"a = " + b"[" * 1000 + b"1" + b"]" * 1000 + b"\n", "nested less deeply"),
        (b"betta = 1\n", "did you mean beta?"),
    ],
    ids=[
        "missing",
        "directory",
        "not-utf8",
        "invalid-toml",
        "duplicate-key",
        "1000-tables",
        "1000-inline-tables",
        "1000-arrays",
        "unknown-key",
    ],
)
def test_bad_scenario_file_is_one_line_exit_2(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    no_compute: list[str],
    content: bytes | str | None,
    message: str,
) -> None:
    path = tmp_path / "mission.toml"
    if content == "directory":
        path.mkdir()
    elif isinstance(content, bytes):
        path.write_bytes(content)
    for command in ("run", "vectors"):
        assert cli.main([command, str(path), "--out", str(tmp_path / "out")]) == 2
        line = one_line(capsys.readouterr().err)
        assert line.startswith(f"tasr-fil {command}: error: ") and "mission.toml" in line
        assert message in line
    assert no_compute == []


# --- usage errors, OS errors, internal errors ------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        ([], "tasr-fil: error: the following arguments are required: COMMAND"),
        (["rn"], "tasr-fil: error: argument COMMAND: invalid choice: 'rn'"),
        (["run"], "tasr-fil run: error: the following arguments are required: scenario"),
        (["params", "extra"], "tasr-fil params: error: unrecognized arguments: extra"),
        (["inspect", "x.mcap", "--bogus"], "tasr-fil inspect: error: unrecognized arguments"),
        (["icd", "--out", "a", "--check", "b"], "tasr-fil icd: error: argument --check"),
        (["vectors", "spiral"], "tasr-fil vectors: error: the following arguments are required"),
    ],
)
def test_usage_error_is_one_line_exit_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], expected: str
) -> None:
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    assert one_line(captured.err).startswith(expected) and captured.out == ""


def _fake_command(monkeypatch: pytest.MonkeyPatch, exc: BaseException) -> None:
    module = types.ModuleType("fake_command")

    def add_arguments(parser: object) -> None:
        """No options."""

    def run(args: object) -> int:
        raise exc

    module.add_arguments = add_arguments  # type: ignore[attr-defined]
    module.run = run  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "fake_command", module)
    monkeypatch.setitem(cli.COMMANDS, "fake", ("fake_command", "raises"))


@pytest.mark.parametrize(
    ("exc", "status", "expected"),
    [
        (
            FileNotFoundError(errno.ENOENT, "No such file or directory", "/x/y.json"),
            2,
            "tasr-fil fake: error: /x/y.json: No such file or directory",
        ),
        (
            PermissionError(errno.EACCES, "Permission denied", "a", None, "b"),
            2,
            "tasr-fil fake: error: a → b: Permission denied",
        ),
        (OSError("disk on fire"), 2, "tasr-fil fake: error: disk on fire"),
        (
            RuntimeError("a bug\nover two lines"),
            1,
            "tasr-fil fake: internal error: RuntimeError: a bug over two lines",
        ),
        (KeyError("k"), 1, "tasr-fil fake: internal error: KeyError: 'k'"),
        (RecursionError(), 1, "tasr-fil fake: internal error: RecursionError"),
        (KeyboardInterrupt(), 130, "tasr-fil fake: interrupted"),
    ],
)
def test_os_internal_and_interrupt_errors_are_one_line(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    exc: BaseException,
    status: int,
    expected: str,
) -> None:
    _fake_command(monkeypatch, exc)
    assert cli.main(["fake"]) == status
    assert one_line(capsys.readouterr().err) == expected


def test_other_packages_errors_are_bad_input(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from firmware_py.errors import ParameterError
    from sim_plant.errors import PlantInputError

    for exc in (ParameterError("k_1", -1, ">= 0"), PlantInputError("dt_us", 0, "> 0")):
        _fake_command(monkeypatch, exc)
        assert cli.main(["fake"]) == 2
        line = one_line(capsys.readouterr().err)
        assert line.startswith("tasr-fil fake: error: ") and "is not allowed" in line


# --- signals, as a user sends them ------------------------------------------------------------


def recording_ticks(out: Path) -> bool:
    """Whether the lockstep run's recording holds ticks (its first chunks are written)."""
    path = out / "run.mcap"
    return path.exists() and path.stat().st_size > 100_000


def catches_sigterm(pid: int) -> bool:
    """Whether the process has a SIGTERM handler (its command is running), from /proc."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return True  # no /proc: rely on the wait after it
    caught = next(line for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(int(caught.split()[1], 16) >> (signal.SIGTERM - 1) & 1)


@pytest.mark.parametrize(
    ("mode", "sig", "status", "message"),
    [
        ("inprocess", signal.SIGINT, 130, "tasr-fil run: interrupted"),
        ("inprocess", signal.SIGTERM, 143, "tasr-fil run: terminated by signal 15"),
        ("lockstep", signal.SIGINT, 130, "tasr-fil run: interrupted"),
        ("lockstep", signal.SIGTERM, 143, "tasr-fil run: recording interrupted by signal 15"),
    ],
)
def test_ctrl_c_and_sigterm_end_in_one_line(
    tmp_path: Path, mode: str, sig: signal.Signals, status: int, message: str
) -> None:
    argv = ["run", "spiral", "--set", f"mode={mode}", "--set", "duration_s=3000"]
    argv += ["--set", "output.figures=false", "--quiet", "--out", str(tmp_path)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil_bridge", *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        start_new_session=True,  # its own process group, as a terminal's Ctrl-C reaches it
    )
    assert proc.stderr is not None
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and not (
        catches_sigterm(proc.pid) and (mode != "lockstep" or recording_ticks(tmp_path))
    ):
        time.sleep(0.05)
    time.sleep(0.5)  # into the run (3000 s of simulated time take well over 10 s)
    os.killpg(proc.pid, sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == status
    assert one_line(err).startswith(message)


SIGINT_IN_EXEC = """
import os, signal, sys
from {module} import {handler} as handler
signal.signal(signal.SIGINT, lambda signum, frame: handler(signum{extra}))
try:  # Ctrl-C landing in code that exec() runs from a string, as a dataclass is built
    exec("import os, signal; os.kill(os.getpid(), signal.SIGINT); x = 1")
except KeyboardInterrupt:
    pass
sys.exit(130)
"""


@pytest.mark.parametrize(
    ("module", "handler", "extra"),
    [
        ("hil_bridge.cli", "_raise_interrupt", ", frame"),
        ("hil_bridge.recording.recorder", "_raise_for_signal", ""),
    ],
)
def test_ctrl_c_inside_exec_keeps_the_exit_status(
    tmp_path: Path, module: str, handler: str, extra: str
) -> None:
    # CPython 3.11 dies by SIGINT at exit (status -2) when a bare KeyboardInterrupt left a
    # string's exec(), even once caught: the handlers raise a subclass, which it ignores
    (tmp_path / "ctrl_c_in_exec.py").write_text(
        SIGINT_IN_EXEC.format(module=module, handler=handler, extra=extra)
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(tmp_path)])}
    proc = subprocess.run(
        [sys.executable, "-m", "ctrl_c_in_exec"],
        check=False,
        cwd=tmp_path,
        env=env,
        capture_output=True,
    )
    assert proc.returncode == 130, proc.stderr


@pytest.mark.parametrize("mode", ["lockstep", "inprocess"])
def test_the_shortest_run_allowed_ends_with_its_outputs(mode: str, tmp_path: Path) -> None:
    """duration_s at its minimum, one tick: no derivative for the TD metrics and figures
    (NaN, null in the summary), and no internal error."""
    argv = ["run", "spiral", "--set", "duration_s=0.02", "--set", f"mode={mode}", "--quiet"]
    assert cli.main([*argv, "--out", str(tmp_path)]) == 0
    summary = (tmp_path / "summary.json").read_text(encoding="utf-8")
    assert '"td_rms_settled": {' in summary and (tmp_path / "fig_td.png").exists()
