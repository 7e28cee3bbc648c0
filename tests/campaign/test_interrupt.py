"""Ctrl-C stops a campaign with every finished row kept; the same command resumes it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from hil_bridge.campaign import table
from tests.campaign.helpers import SEEDS, alive, stop, wait_for, write

pytestmark = pytest.mark.slow

RUNS = 16


def _command(path: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "hil_bridge", "campaign", str(path), "--out", str(out),
            "--workers", "2", "--dashboard", "none", "--quiet"]  # fmt: skip


def test_ctrl_c_keeps_the_finished_rows_and_the_campaign_resumes(tmp_path: Path) -> None:
    text = SEEDS.format(duration_s=20.0, runs=RUNS).replace("[set]", '[set]\nmode = "inprocess"')
    path = write(tmp_path, text)
    out = tmp_path / "out"
    # a session of its own, as a terminal's foreground job: Ctrl-C reaches the whole group
    proc = subprocess.Popen(
        _command(path, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        wait_for(lambda: len(table.read(out)) >= 2, 90.0, "two finished rows")
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 130, err.decode()
    lines = err.decode().strip().splitlines()
    assert lines[-1] == "tasr-fil campaign: interrupted"
    assert "rows kept in" in lines[-2] and "the same command resumes the campaign" in lines[-2]
    kept = table.read(out)
    assert 2 <= len(kept) < RUNS and {r["status"] for r in kept} == {"ok"}
    wait_for(lambda: not _group_alive(proc.pid), 30.0, "the campaign's processes to end")

    done = subprocess.run(_command(path, out), capture_output=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr.decode()
    assert f"skipped {len(kept)} already in the table" in done.stdout.decode()
    got = table.read(out)
    assert Counter(r["row"] for r in got) == Counter(range(RUNS))
    kept_by_row = {r["row"]: r["summary_json"] for r in kept}
    assert all(r["summary_json"] == kept_by_row[r["row"]] for r in got if r["row"] in kept_by_row)


def _group_alive(pgid: int) -> bool:
    """Any process of the process group ``pgid`` still running."""
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(stat[2]) == pgid and alive(int(entry.name)):
                return True
    return False
