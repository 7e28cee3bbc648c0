"""Small campaign files and the processes the cluster tests start."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

# four short in-process runs: the cheapest campaign that has two axes and a failure
TINY = """
[campaign]
name = "tiny"
base = "spiral"

[set]
duration_s = 2.0
mode = "inprocess"

[[axis]]
key = "controller"
values = ["tds-leso-bsc", "bsc"]

[[axis]]
key = "beta"
values = [0, 5]

[criteria]
heave = "rms.z < 0.02"
sway = "rms.y < 10"
"""

# firmware in the loop, one axis of seeds: each run about a second of wall time
SEEDS = """
[campaign]
name = "seeds"
base = "spiral"

[set]
duration_s = {duration_s}

[[axis]]
key = "seed"
range = [0, {runs}]

[criteria]
tracking = 'firmware_state.final == "TRACKING"'
"""


def write(folder: Path, text: str, name: str = "campaign.toml") -> Path:
    """The campaign text as a file in ``folder``."""
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def stop(proc: subprocess.Popen[bytes], timeout_s: float = 10.0) -> None:
    """SIGTERM, then SIGKILL after ``timeout_s``, a process this test started."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=timeout_s)


def wait_for(predicate: object, timeout_s: float, what: str) -> None:
    """Poll ``predicate()`` until it is true; fail naming ``what`` after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():  # type: ignore[operator]
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")


def alive(pid: int) -> bool:
    """Whether a process of this id exists (and is not a zombie)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return True


def raising_task(cfg: object) -> dict[str, object]:
    """A task that raises for β = 5 and otherwise runs the real task (importable by workers)."""
    from hil_bridge.commands import campaign_task

    if getattr(cfg, "beta", None) == 5.0:
        raise RuntimeError("β = 5 is not for this task")
    return campaign_task.run_row(cfg)  # type: ignore[arg-type]
