"""Runs with faults: the wrappers change nothing until a fault acts, fault runs repeat bit for
bit, the first fault keys behave as before, summary.json's ``faults`` records, and a
world-side fault in a real-time run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from firmware_py.stm32.app import State
from hil_bridge import config
from hil_bridge.config import Config
from hil_bridge.modes import lockstep, realtime
from hil_bridge.outputs import json_text
from hil_bridge.recording import summarize
from protocols.logformats import iter_tlog
from protocols.mavlink_codec import JETSON_COMPONENT_ID, STM32_COMPONENT_ID
from tests.hil_bridge.realtime_checks import skip_if_starved

BASE = ["duration_s=3", "output.mcap=false", "output.figures=false"]


def scn(*sets: str, faults: tuple[str, ...] = ()) -> Config:
    return config.load("spiral").with_overrides([*BASE, *sets]).with_faults(faults)


def test_the_wrappers_change_nothing_until_a_fault_acts() -> None:
    plain = lockstep.run(scn())
    # a ground station installs every pass-through wrapper; a late fault its own
    with_gcs = lockstep.run(scn("gcs.url=udpout:127.0.0.1:9"))
    assert np.array_equal(with_gcs.run.series.data, plain.run.series.data, equal_nan=True)
    late = lockstep.run(scn(faults=("imu.yaw:jump@2.5", "can.bus:drop@2.5", "act.node:off@2.5")))
    k = 2_500_000 // 20_000  # rows before t = 2.5 s
    assert np.array_equal(late.run.series.data[:k], plain.run.series.data[:k], equal_nan=True)
    assert not np.array_equal(late.run.series.data, plain.run.series.data, equal_nan=True)


def test_a_run_with_random_faults_repeats_bit_for_bit() -> None:
    faults = ("fix:noise@0.5", "depth:intermittent@0.5+1", "uart.jetson:loss@0.5,probability=0.01",
              "can.bus:corrupt@0.5,probability=0.05", "imu.yaw:noise@0.5,std=0.005")  # fmt: skip
    a, b = (lockstep.run(scn(faults=faults)) for _ in range(2))
    assert np.array_equal(a.run.series.data, b.run.series.data, equal_nan=True)
    assert json_text(a.run.summary.as_dict()) == json_text(b.run.summary.as_dict())
    # each fault its own stream: another seed moves every random fault
    c = lockstep.run(scn("seed=1", faults=faults))
    assert not np.array_equal(a.run.series.data, c.run.series.data, equal_nan=True)


def test_the_uart_outage_key_still_sends_the_firmware_to_failsafe() -> None:
    res = lockstep.run(scn("faults.uart_outage=[1.0, 2.0]"))
    states = [r.state for r in res.rig.reports]
    first = states.index(State.FAILSAFE)
    assert 1.0 < res.rig.reports[first].t_us / 1e6 < 1.6
    assert all(s is State.FAILSAFE for s in states[first:])  # latched until a disarm
    (rec,) = res.run.summary.faults
    assert (rec.origin, rec.target, rec.kind) == ("faults.uart_outage", "uart.jetson", "off")
    assert (rec.start_s, rec.end_s) == (1.0, 2.0)
    assert rec.as_expected, rec


def test_summary_has_one_record_per_fault_in_the_order_they_began() -> None:
    res = lockstep.run(scn(faults=("depth:stuck@1+1", "imu.yaw:bias@0.5+0.2")))
    d = res.run.summary.as_dict()
    recs = d["faults"]
    assert [(r["target"], r["kind"], r["origin"]) for r in recs] == [
        ("imu.yaw", "bias", "fault[1]"),
        ("depth", "stuck", "fault[0]"),
    ]
    yaw, depth = recs
    assert (yaw["start_s"], yaw["end_s"]) == (0.5, 0.7)
    assert (depth["start_s"], depth["end_s"]) == (1.0, 2.0)
    assert not yaw["detected"] and yaw["state_after"] == "TRACKING" and yaw["as_expected"]
    assert depth["detected_by"] == "stuck" and 0.0 < depth["detect_latency_s"] <= 0.5
    for rec in recs:
        assert set(rec) == {"target", "kind", "origin", "start_s", "end_s", "params",
                            "detected", "detected_by", "detect_latency_s", "state_after",
                            "expected", "as_expected"}  # fmt: skip


def test_a_run_without_faults_has_an_empty_record_list() -> None:
    d = lockstep.run(scn("duration_s=0.5")).run.summary.as_dict()
    assert d["faults"] == [] and d["parameters"]["fault"] == []


@pytest.mark.realtime
@pytest.mark.slow
def test_a_world_side_fault_acts_in_real_time(tmp_path: Path) -> None:
    cfg = (
        config.load("spiral")
        .with_overrides(
            ["mode=realtime", "duration_s=3", "output.figures=false", "output.mcap=false"]
        )
        .with_faults(["depth:off@1.5+0.5"])
    )
    res = realtime.run(cfg, None, tmp_path)
    skip_if_starved(res.run.summary.as_dict())  # the detection's latency is in ticks
    (rec,) = res.run.summary.faults
    assert (rec.target, rec.kind, rec.origin) == ("depth", "off", "fault[0]")
    assert rec.detected and rec.detected_by == "stale", rec
    assert rec.detect_latency_s is not None and rec.detect_latency_s < 0.2


def test_the_recording_follows_a_fresh_firmware_and_a_fresh_jetson(tmp_path: Path) -> None:
    cfg = config.load("spiral").with_overrides(["duration_s=3", "output.figures=false"])
    res = lockstep.run(cfg.with_faults(["stm32:brownout@1", "jetson:restart@1.5+0.5"]), None,
                       tmp_path)  # fmt: skip
    assert res.rig.faults is not None and len(res.rig.faults.retired_apps) == 1
    assert res.rig.app is not res.rig.faults.retired_apps[0]
    frames = list(iter_tlog((tmp_path / "run.tlog").read_bytes()))
    late = [f for t, f in frames if t >= 2_200_000]  # after the reset and the restart
    assert any(f[6] == JETSON_COMPONENT_ID for f in late)  # the fresh STM32 hears the Jetson
    assert any(f[6] == STM32_COMPONENT_ID for f in late)  # the fresh Jetson hears the STM32
    summary = summarize(tmp_path / "run.mcap")
    assert summary["topics"]["/tick"]["count"] == 150


@pytest.mark.slow
@pytest.mark.parametrize("sensor", ["fix", "imu.yaw", "depth"])
def test_half_the_samples_lost_for_a_second_leaves_a_noisy_sensor_tracking(sensor: str) -> None:
    """The catalogue's intermittent entries with the sensors' noise on: the firmware stays
    TRACKING (the observer's gap gains; with Gao's gains alone the fix's runs of missed
    samples made the surge observer diverge and the firmware DEGRADED, 6.7 m off)."""
    noise = ["sensors.position_noise_m=0.002", "sensors.yaw_noise_rad=0.002",
             "sensors.depth_noise_m=0.002"]  # fmt: skip
    res = lockstep.run(
        scn("duration_s=14", *noise, faults=(f"{sensor}:intermittent@10+1,probability=0.5",))
    )
    states = {r.state for r in res.rig.reports[1:]}
    assert states == {State.TRACKING}
    s = res.run.series
    late = s.col("t_s") >= 10.0
    worst = max(float(np.max(np.abs(s.col(c)[late]))) for c in ("x_e", "y_e", "z_e"))
    assert worst < 0.25  # [m] (0.07-0.09 measured for the fix; 6.7 m before)
