"""A campaign on an existing cluster: the stock ``dask scheduler`` and two ``dask worker``
processes on 127.0.0.1, started here as separate processes and always stopped."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from distributed import Client

from hil_bridge.campaign import table
from hil_bridge.cli import main
from tests.campaign.helpers import SEEDS, alive, stop, wait_for, write

pytestmark = pytest.mark.slow

DASK = Path(sys.executable).with_name("dask")  # the stock command line, installed with dask
START_TIMEOUT_S = 60.0


@pytest.fixture
def scheduler(tmp_path: Path) -> Iterator[str]:
    """A scheduler and two single-threaded workers; yields the scheduler's address."""
    assert DASK.exists(), f"{DASK} is missing: dask is a dependency of the package"
    info = tmp_path / "scheduler.json"
    home = tmp_path / "elsewhere"  # the workers need the installed package, not this tree
    home.mkdir()
    env = {**os.environ, "PYTHONPATH": ""}
    procs: list[subprocess.Popen[bytes]] = []
    try:
        procs.append(
            subprocess.Popen(
                [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0",
                 "--no-dashboard", "--scheduler-file", str(info)],
                cwd=home, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )
        )  # fmt: skip
        wait_for(
            lambda: info.exists() and info.stat().st_size > 0, START_TIMEOUT_S, "the scheduler"
        )
        address = str(json.loads(info.read_text())["address"])
        for n in range(2):
            procs.append(
                subprocess.Popen(
                    [str(DASK), "worker", address, "--nthreads", "1", "--name", f"w{n}",
                     "--host", "127.0.0.1", "--no-dashboard"],
                    cwd=home, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                )
            )  # fmt: skip
        with Client(address, timeout=START_TIMEOUT_S) as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT_S)
            worker_pids = list(client.run(os.getpid).values())
        yield address
    finally:
        for proc in reversed(procs):
            stop(proc)
    assert all(p.poll() is not None for p in procs)
    wait_for(lambda: not any(alive(pid) for pid in worker_pids), 30.0, "the workers to end")


def test_a_campaign_on_a_scheduler_and_two_workers(
    scheduler: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    runs = 6
    path = write(tmp_path, SEEDS.format(duration_s=4.0, runs=runs).replace(
        "[set]", '[set]\nmode = "inprocess"'
    ))  # fmt: skip
    out = tmp_path / "out"
    assert (
        main(["campaign", str(path), "--out", str(out), "--scheduler", scheduler, "--quiet"]) == 0
    )
    printed = capsys.readouterr().out
    assert f"cluster: scheduler {scheduler}, 2 worker processes" in printed
    got = table.read(out)
    assert [r["row"] for r in got] == list(range(runs))
    assert {r["status"] for r in got} == {"ok"}
    assert len({r["worker"] for r in got}) == 2
    assert (out / "report.md").exists()
