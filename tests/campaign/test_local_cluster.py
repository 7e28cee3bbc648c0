"""A small campaign through the command line on a real local Dask cluster (no mock).

Its rows are summary.json value for value: the same config run by ``tasr-fil run`` gives
the row's bytes, and ``campaign rerun`` gives them again with the recording on. Run again,
the campaign skips every row it has; ``--fresh`` starts over.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil_bridge.campaign import rows, table
from hil_bridge.cli import main
from tests.campaign.helpers import write

pytestmark = pytest.mark.slow

LOCKSTEP = """
[campaign]
name = "small"
base = "spiral"

[set]
duration_s = 2.0
sensors.depth_noise_m = 0.002

[[axis]]
key = "controller"
values = ["tds-leso-bsc", "bsc"]

[[axis]]
key = "beta"
values = [0, 5]

[criteria]
ours = 'controller == "tds-leso-bsc"'
deadline = "timing.violations.deadline == 0"
tracking = 'firmware_state.final == "TRACKING"'
heave = "rms.z < 1.0"

[keep]
recordings = "failed"
figures = "failed"
limit = 1
"""
OPTIONS = ["--workers", "2", "--dashboard", "none", "--quiet"]


def test_a_small_campaign_on_a_local_cluster(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, LOCKSTEP)
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), *OPTIONS]) == 0
    printed = capsys.readouterr().out
    assert "campaign small: 4 runs of spiral in lockstep mode" in printed
    assert "cluster: a local cluster, 2 worker processes" in printed
    assert "4 rows: 2 passed, 2 failed, 0 errors, 0 lost; ran 4" in printed

    got = table.read(out)
    assert [(r["row"], r["axis.controller"], r["axis.beta"]) for r in got] == [
        (0, "tds-leso-bsc", 0.0),
        (1, "tds-leso-bsc", 5.0),
        (2, "bsc", 0.0),
        (3, "bsc", 5.0),
    ]
    assert {r["status"] for r in got} == {"ok"}
    assert len({r["worker"] for r in got}) == 2  # both workers ran rows
    assert [r["passed"] for r in got] == [True, True, False, False]
    assert [r["pass.ours"] for r in got] == [True, True, False, False]
    assert {r["pass.deadline"] for r in got} == {True}
    assert {r["pass.tracking"] for r in got} == {True}
    # a 2 s run has no settled window: null in the row, as in summary.json
    assert all(r["rms_settled.z"] is None and 0 < r["rms.z"] < 1.0 for r in got)
    # the recording of the failed run that finished first is kept (limit 1: which of the
    # two failed rows that is depends on the workers' order), and it repeats its row
    runs_dir = out / "runs"
    kept_dirs = sorted(runs_dir.iterdir()) if runs_dir.exists() else []
    assert len(kept_dirs) == 1, (kept_dirs, printed)  # limit 1, and a failed row's
    (kept,) = kept_dirs
    row = {"row-000002": 2, "row-000003": 3}[kept.name]
    assert {"run.mcap", "summary.json", "fig_errors.png"} <= {p.name for p in kept.iterdir()}
    assert (kept / "summary.json").read_text() == got[row]["summary_json"]
    assert sorted(p.name for p in (out / "runs").iterdir()) == [kept.name]
    report = (out / "report.md").read_text()
    for heading in ("## Criteria", "## Pass/fail over pairs of axes", "## Controllers side by side",
                    "## Metric distributions", "## Worst runs"):  # fmt: skip
        assert heading in report
    assert f"tasr-fil campaign rerun {out} 3" in report
    assert (out / "fig_pass_controller__beta.png").stat().st_size > 0
    assert (out / "campaign.toml").read_text() == LOCKSTEP

    # a row is summary.json of `tasr-fil run` with the same config, value for value
    run_out = tmp_path / "run"
    argv = ["run", "spiral", "--out", str(run_out), "--quiet", "--set", "duration_s=2"]
    argv += ["--set", "sensors.depth_noise_m=0.002", "--set", "controller=bsc", "--set", "beta=5"]
    assert main(argv) == 0
    text = (run_out / "summary.json").read_text()
    assert text == got[3]["summary_json"]
    flat = rows.flatten_summary(json.loads(text))
    assert flat == {k: got[3][k] for k in flat}
    assert {k: v for k, v in rows.metric_columns(got[3]).items() if v is not None} == {
        k: v for k, v in flat.items() if v is not None
    }

    # rerun: recording and figures on, summary.json byte-identical to the row
    capsys.readouterr()
    assert main(["campaign", "rerun", str(out), "2"]) == 0
    assert "summary.json is byte-identical to row 2 of the table" in capsys.readouterr().out
    again = out / "rerun" / "row-000002"
    assert (again / "summary.json").read_text() == got[2]["summary_json"]
    assert (again / "run.mcap").stat().st_size > 0 and (again / "fig_trajectory.png").exists()

    # run again: every row is there already, no cluster is started
    assert main(["campaign", str(path), "--out", str(out), *OPTIONS]) == 0
    assert "every row is in the table already (4): no run" in capsys.readouterr().out
    # --max-runs and --fresh: the first two rows only, run again
    assert (
        main(["campaign", str(path), "--out", str(out), "--fresh", "--max-runs", "2", *OPTIONS])
        == 0
    )
    assert "2 rows: 2 passed, 0 failed, 0 errors, 0 lost; ran 2" in capsys.readouterr().out
    assert [r["row"] for r in table.read(out)] == [0, 1]
    # the report can be drawn again from the table alone
    assert main(["campaign", "report", str(out)]) == 0
    assert "report:" in capsys.readouterr().out


def test_command_line_refusals(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, LOCKSTEP)
    assert main(["campaign", str(path), "--scheduler", "localhost:8786"]) == 2
    assert "a Dask scheduler address such as tcp://HOST:8786" in capsys.readouterr().err
    assert main(["campaign", str(path), "--max-runs", "0"]) == 2
    assert "--max-runs = 0 is not allowed" in capsys.readouterr().err
    assert main(["campaign", "rerun", str(tmp_path)]) == 2
    assert "rerun DIR ROW" in capsys.readouterr().err
    assert main(["campaign", "rerun", str(tmp_path), "0"]) == 2
    assert "holds no results table" in capsys.readouterr().err
    assert main(["campaign", "--list"]) == 0
    assert "paper-robustness" in capsys.readouterr().out
