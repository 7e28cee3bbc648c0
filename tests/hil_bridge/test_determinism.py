"""Same scenario and seed → bit-identical summary and time series."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hil_bridge import config, outputs
from hil_bridge.modes import inprocess


def _write(tmp: Path, *overrides: str) -> Path:
    scn = config.load("spiral").with_overrides(
        ("duration_s=20", "output.figures=false", *overrides)
    )
    outputs.write_run(inprocess.run(scn), tmp)
    return tmp


def test_same_seed_bit_identical(tmp_path: Path) -> None:
    noisy = ("sensors.position_noise_m=0.002", "disturbance.gm_sigma=[0.1, 0.01, 0.1]", "seed=7")
    a = _write(tmp_path / "a", *noisy)
    b = _write(tmp_path / "b", *noisy)
    assert (a / "summary.json").read_bytes() == (b / "summary.json").read_bytes()
    with np.load(a / "timeseries.npz") as za, np.load(b / "timeseries.npz") as zb:
        assert za.files == zb.files
        for name in za.files:
            assert za[name].tobytes() == zb[name].tobytes(), name


def test_other_seed_differs(tmp_path: Path) -> None:
    noisy = ("sensors.position_noise_m=0.002", "disturbance.gm_sigma=[0.1, 0.01, 0.1]")
    a = json.loads((_write(tmp_path / "a", *noisy, "seed=1") / "summary.json").read_text())
    b = json.loads((_write(tmp_path / "b", *noisy, "seed=2") / "summary.json").read_text())
    assert a["rms"] != b["rms"]
