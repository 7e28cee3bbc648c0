"""The tasr-fil command line, end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hil_bridge.cli import main
from hil_bridge.timeseries import COLUMNS


def test_run_writes_summary_timeseries_and_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    code = main(
        [
            "run",
            "spiral",
            "--set",
            "duration_s=30",
            "--set",
            "beta=3",
            "--set",
            "firmware=float",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "settled (t ≥ 20 s)" in printed and "τu [N]" in printed
    summary = json.loads((out / "summary.json").read_text())
    for key in ("controller", "beta", "duration_s", "ticks", "seed", "rms", "rms_settled", "tau"):
        assert key in summary
    assert summary["beta"] == 3.0 and summary["ticks"] == 1500 and summary["duration_s"] == 30.0
    for window in ("rms", "rms_settled"):
        assert set(summary[window]) == {"x", "y", "z", "theta"}
    with np.load(out / "timeseries.npz") as ts:
        assert set(ts.files) == set(COLUMNS)
        assert ts["t_s"].shape == (1500,)
    for fig in ("trajectory", "errors", "controls", "leso", "td"):
        assert (out / f"fig_{fig}.png").stat().st_size > 10_000


def test_csv_time_series(tmp_path: Path) -> None:
    out = tmp_path / "csv"
    assert (
        main(
            [
                "run",
                "spiral",
                "--set",
                "duration_s=1",
                "--set",
                "output.timeseries=csv",
                "--set",
                "output.figures=false",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    header = (out / "timeseries.csv").read_text().split("\n", 1)[0].split(",")
    assert header == list(COLUMNS)


def test_bad_override_exits_nonzero_with_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["run", "spiral", "--set", "beta=-1", "--out", str(tmp_path), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert "beta = -1" in err and ">= 0" in err


def test_unknown_scenario_exits_nonzero(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "nowhere.toml"]) == 2
    assert "nowhere.toml" in capsys.readouterr().err


def test_params_lists_every_key(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["params"]) == 0
    out = capsys.readouterr().out
    assert "plant.substep_us" in out and "beta" in out
