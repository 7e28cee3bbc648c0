"""Faults of the engine itself: a run that raises, a task that raises, a worker killed."""

from __future__ import annotations

import os
import signal
import threading
from collections import Counter
from pathlib import Path

import pytest

from hil_bridge import config
from hil_bridge.campaign import cluster, design, engine, spec, table
from hil_bridge.commands import campaign_task
from tests.campaign.helpers import SEEDS, TINY, alive, raising_task, wait_for, write

pytestmark = pytest.mark.slow


def test_a_run_that_raises_is_a_row_with_its_error() -> None:
    cfg = config.load("spiral").with_overrides(["duration_s=2", "faults.stop_after_s=0.5"])
    result = campaign_task.run_row(cfg)
    assert result["status"] == "error" and result["summary_json"] is None
    error = str(result["error"])  # the tick it stops at follows the link schedule: not pinned
    assert error.startswith("RunAborted: run stopped at t = 0.5") and error.endswith(
        " s (faults.stop_after_s)"
    )


def test_a_task_that_raises_on_a_worker_is_a_row_not_a_dead_campaign(tmp_path: Path) -> None:
    d = design.build(spec.load(str(write(tmp_path, TINY))))
    with cluster.connect(workers=2, dashboard=None) as client:
        outcome = engine.run(d, client, tmp_path / "out", raising_task, progress=False)
    got = {(r["axis.controller"], r["axis.beta"]): r for r in outcome.rows}
    assert len(got) == 4
    for controller in ("tds-leso-bsc", "bsc"):
        assert got[controller, 0.0]["status"] == "ok"
        bad = got[controller, 5.0]
        assert bad["status"] == "error" and bad["passed"] is None
        assert bad["error"] == "RuntimeError: β = 5 is not for this task"
    assert engine.tally(outcome.rows)["error"] == 2
    # an error is deterministic: a resume does not run it again
    assert engine.todo(d, tmp_path / "out") == []


def test_a_worker_killed_mid_task_loses_no_row_and_repeats_none(tmp_path: Path) -> None:
    runs = 12
    # 60 s runs: the campaign outlasts the table's first flush (2 s) several times over, so
    # the killer finds a finished row and a busy worker before the last task ends
    text = SEEDS.format(duration_s=60.0, runs=runs).replace("[set]", '[set]\nmode = "inprocess"')
    d = design.build(spec.load(str(write(tmp_path, text))))
    killed: dict[str, object] = {}
    with cluster.connect(workers=2, dashboard=None) as client:
        pids: dict[str, int] = client.run(os.getpid)

        def kill_one_busy_worker() -> None:
            def busy() -> bool:
                processing = client.processing()
                addr = next((a for a, keys in processing.items() if keys and a in pids), None)
                if addr is not None:
                    killed.update(address=addr, pid=pids[addr], keys=list(processing[addr]))
                return addr is not None and len(table.read(tmp_path / "out")) >= 1

            wait_for(busy, 60.0, "a row in the table and a worker with a task")
            os.kill(int(killed["pid"]), signal.SIGKILL)  # type: ignore[call-overload]

        killer = threading.Thread(target=kill_one_busy_worker, daemon=True)
        killer.start()
        outcome = engine.run(d, client, tmp_path / "out", campaign_task.run_row, progress=False)
        killer.join(timeout=10)
        assert "pid" in killed and not alive(int(killed["pid"]))  # type: ignore[call-overload]
        assert len(client.scheduler_info()["workers"]) == 2  # the nanny started another
    got = table.read(tmp_path / "out")
    assert Counter(r["row"] for r in got) == Counter(range(runs))  # each row exactly once
    assert {r["status"] for r in got} == {"ok"} and outcome.ran == runs
    # the killed worker's tasks were run again elsewhere
    keys = [str(k) for k in killed["keys"]]  # type: ignore[attr-defined]
    redone = [r for r in got if any(k.startswith(f"tasr-run-{r['row']}-") for k in keys)]
    assert redone and all(r["worker"] != killed["address"] for r in redone)
