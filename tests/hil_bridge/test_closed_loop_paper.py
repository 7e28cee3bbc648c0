"""The paper's shapes, closed loop with the float golden model and ideal actuators (SPEC §8)."""

from __future__ import annotations

from functools import cache

import pytest

from hil_bridge import config
from hil_bridge.commands.reproduce import IDEAL_SENSORS
from hil_bridge.modes import inprocess
from hil_bridge.summary import RunResult


@cache
def _run(name: str, *overrides: str) -> RunResult:
    return inprocess.run(
        config.load(name).with_overrides(
            ("firmware=float", "output.figures=false", *IDEAL_SENSORS, *overrides)
        )
    )


@pytest.mark.parametrize("beta", [1, 3, 5])
def test_spiral_tds_leso_bsc_settled_rms_within_1cm_for_every_beta(beta: int) -> None:
    rms = _run("spiral", f"beta={beta}").summary.rms_settled
    assert set(rms) == {"x", "y", "z", "theta"}
    for axis, value in rms.items():
        assert value <= 0.01, f"settled RMS {axis} = {value} at beta = {beta}"


def test_tds_leso_bsc_is_insensitive_to_beta() -> None:
    z1 = _run("spiral", "beta=1").summary.rms_settled["z"]
    z5 = _run("spiral", "beta=5").summary.rms_settled["z"]
    bsc5 = _run("spiral", "beta=5", "controller=bsc").summary.rms_settled["z"]
    assert z5 - z1 < 0.01 * (bsc5 - z1)


def test_spiral_beta5_bsc_heave_at_least_ten_times_worse() -> None:
    ours = _run("spiral", "beta=5").summary.rms_settled["z"]
    bsc = _run("spiral", "beta=5", "controller=bsc").summary.rms_settled["z"]
    assert bsc >= 10.0 * ours


def test_raster_beta5_bsc_whole_run_heave_worse() -> None:
    ours = _run("raster", "beta=5").summary.rms["z"]
    bsc = _run("raster", "beta=5", "controller=bsc").summary.rms["z"]
    assert bsc > ours


@pytest.mark.parametrize("beta", [1, 5])
def test_leso_tracks_true_velocities_and_lumped_disturbance_after_10s(beta: int) -> None:
    """Bounds reached on the spiral (README states them): z2 within 1e-3, z3 within 0.05."""
    leso = _run("spiral", f"beta={beta}").summary.leso_after_10s
    for ch in ("u", "r", "w"):
        assert leso[ch]["max_abs_error"] < 1e-3, (ch, leso[ch])
    for ch in ("f_u", "f_r", "f_w"):
        assert leso[ch]["max_abs_error"] < 0.05, (ch, leso[ch])
        assert leso[ch]["rms_error"] < 0.02 * max(leso[ch]["rms_truth"], 1.0)


def test_td_tracks_the_derivatives_of_u_d_and_r_d() -> None:
    td = _run("spiral", "beta=1").summary.td_rms_settled
    assert td["u_d"] < 1.5e-3  # the paper reports 0.0015 m/s²
    assert td["r_d"] < 1e-4


def test_summary_reports_saturation_per_channel() -> None:
    tau = _run("spiral", "beta=5").summary.tau
    for ch, limit in (("u", 4.0), ("w", 4.0), ("r", 0.5)):
        assert tau[ch]["limit"] == limit
        assert 0.0 <= tau[ch]["saturated_fraction"] <= 1.0
        assert tau[ch]["peak_abs"] <= limit
    # the spiral's start (1.5 m behind, 45° off) saturates surge in the first ticks
    assert tau["u"]["saturated_fraction"] > 0.0
