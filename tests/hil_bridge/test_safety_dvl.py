"""The DVL and the IMU's yaw rate in the loop: the BSC baseline gets the measured, quantized
velocities over CAN; a lost DVL is counted and flagged under the LESO laws (which never read
it) and sends BSC to FAILSAFE, which never runs on frozen or zero velocities."""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
import pytest

from firmware_py.stm32.app import FAULT_FLAG_FAULT, FAULT_FLAG_STALE, State, failsafe_pulses
from hil_bridge import config
from hil_bridge.modes import inprocess, lockstep
from protocols.can_codec import CanReceiver

FAULT_S = 1.0  # [s] the DVL fault's start
LOST_S = 0.2  # [s] the DVL's lost limit (as the other CAN inputs')
TICK_S = 0.02  # [s]


def _cfg(*overrides: str, fault: dict[str, Any] | None = None) -> config.Config:
    cfg = config.load("spiral").with_overrides(
        ("duration_s=3", "output.mcap=false", "output.figures=false", *overrides)
    )
    return cfg if fault is None else config.replace_values(cfg, fault=[fault])


@cache
def _run(controller: str, kind: str | None) -> lockstep.LockstepResult:
    fault = None if kind is None else {"target": "dvl", "kind": kind, "start_s": FAULT_S}
    return lockstep.run(_cfg("firmware=fixed", f"controller={controller}", fault=fault))


def test_bsc_gets_the_dvl_and_imu_rate_as_measured_and_quantized() -> None:
    res = _run("bsc", None)
    ts, idx = res.run.series, res.run.series.index
    checked = 0
    for k, rep in enumerate(res.rig.reports):
        m = rep.measurement
        if m is None or k == 0:
            continue
        # the sensors sample at the tick's sensor instant t_k: the truth row k, on the LSB grid
        row = ts.data[k]
        for got, truth in ((m.u, row[idx["u"]]), (m.w, row[idx["w"]]), (m.r, row[idx["r"]])):
            assert got == pytest.approx(truth, abs=0.5e-4 + 1e-12)
            assert abs(got / 1e-4 - round(got / 1e-4)) < 1e-6
        checked += 1
    assert checked == ts.rows - 1
    assert max(abs(r.measurement.u) for r in res.rig.reports if r.measurement) > 0.1


@pytest.mark.parametrize("kind", ["off", "nan"])
def test_a_lost_dvl_is_counted_and_flagged_and_the_leso_law_tracks_on(kind: str) -> None:
    clean, res = _run("tds-leso-bsc", None), _run("tds-leso-bsc", kind)
    app = res.rig.app
    velocity = [d for d in app.detections if d.subject in ("velocity", "dvl_node")]
    expected = "stale" if kind == "off" else "nan"
    assert velocity and velocity[0].check == expected
    assert FAULT_S <= velocity[0].t_us / 1e6 <= FAULT_S + 2 * TICK_S
    lost = [d for d in velocity if d.check == "lost"]
    assert lost and lost[0].t_us / 1e6 <= FAULT_S + LOST_S + 2 * TICK_S
    assert all(d.state is State.TRACKING for d in velocity)
    assert {r.state for r in res.rig.reports[60:]} == {State.TRACKING}
    assert app.lost["velocity"] and app._fault_flags() & FAULT_FLAG_FAULT
    assert kind == "nan" or app._fault_flags() & FAULT_FLAG_STALE
    assert app.counters.stale["velocity"] > 0 or kind == "nan"
    # the LESO law never reads the velocities: its commands are bit for bit the clean run's
    a, b = clean.run.series, res.run.series
    assert np.array_equal(a.col("tau_u")[: a.rows], b.col("tau_u")[: b.rows])
    assert np.array_equal(a.col("tau_w")[: a.rows], b.col("tau_w")[: b.rows])


@pytest.mark.parametrize("kind", ["off", "nan"])
def test_bsc_without_its_dvl_fails_safe(kind: str) -> None:
    res = _run("bsc", kind)
    reports = res.rig.reports
    first_fs = next(k for k, r in enumerate(reports) if r.state is State.FAILSAFE)
    assert all(r.state is State.TRACKING for r in reports[5:first_fs])
    t_fs = reports[first_fs].t_us / 1e6
    assert FAULT_S < t_fs <= FAULT_S + LOST_S + 2 * TICK_S  # lost at its 200 ms limit or sooner
    assert all(r.state is State.FAILSAFE for r in reports[first_fs:])  # latched
    assert all(r.pulses_us == failsafe_pulses() for r in reports[first_fs:])
    assert all(r.measurement is None for r in reports[first_fs:])  # the law no longer runs
    assert any(d.check == "lost" and d.subject == "velocity" for d in res.rig.app.detections)


def test_bsc_without_its_imu_fails_safe_instead_of_degrading() -> None:
    cfg = _cfg(
        "firmware=fixed", "controller=bsc",
        fault={"target": "imu.yaw", "kind": "off", "start_s": FAULT_S},
    )  # fmt: skip
    states = [r.state for r in lockstep.run(cfg).rig.reports]
    assert State.FAILSAFE in states and State.DEGRADED not in states


@pytest.mark.parametrize(("controller", "armed"), [("tds-leso-bsc", True), ("bsc", False)])
def test_arming_needs_the_dvl_only_for_bsc(controller: str, armed: bool) -> None:
    fault = {"target": "dvl", "kind": "off", "start_s": 0.0}
    res = lockstep.run(_cfg("firmware=fixed", f"controller={controller}", fault=fault))
    states = {r.state for r in res.rig.reports}
    assert (State.TRACKING in states) is armed
    assert armed or (states == {State.BOOT} and res.rig.app.counters.arm_refused > 0)


def test_the_dvl_node_sends_its_frame_and_heartbeat_every_period() -> None:
    node = lockstep.build(_cfg("link.ideal=true")).plant_node
    rx = CanReceiver(accept=("DVL_VEL", "DVL_HB"))
    sent: list[tuple[int, bytes]] = []
    original = node.dvl_port.send

    def spy(arbitration_id: int, data: bytes) -> bool:
        sent.append((arbitration_id, data))
        return bool(original(arbitration_id, data))

    node.dvl_port.send = spy  # type: ignore[method-assign]
    for k in range(10):
        node.sample(k * 20_000)
    decoded = [rx.feed_raw(fid, data, 20_000 * i) for i, (fid, data) in enumerate(sent)]
    names = [d.name for d in decoded if d is not None]
    assert names.count("DVL_VEL") == 10 and names.count("DVL_HB") == 2  # 50 Hz; 10 Hz (0, 0.1 s)
    assert rx.totals().dropped == 0
    s = node.plant.state  # at rest on the grid: what the frame carries is the plant's
    last = [d for d in decoded if d is not None and d.name == "DVL_VEL"][-1]
    assert (last.raw["Surge"], last.raw["Heave"]) == (round(s.u / 1e-4), round(s.w / 1e-4))


def test_inprocess_bsc_uses_the_measured_velocities() -> None:
    """A coarse DVL changes the in-process BSC run, and the lockstep one alike."""
    common = ("firmware=fixed", "controller=bsc", "duration_s=3", "output.figures=false")
    coarse = (*common, "sensors.dvl_quantization_m_s=0.05")
    fine_run = inprocess.run(config.load("spiral").with_overrides(common))
    coarse_run = inprocess.run(config.load("spiral").with_overrides(coarse))
    fil = lockstep.run(config.load("spiral").with_overrides((*coarse, "link.ideal=true")))
    a, b = fine_run.series, coarse_run.series
    assert np.abs(a.col("tau_u")[: a.rows] - b.col("tau_u")[: b.rows]).max() > 0.05  # [N]
    got = fil.run.summary.as_dict()
    for axis, value in coarse_run.summary.as_dict()["rms"].items():
        assert got["rms"][axis] == pytest.approx(value, rel=0.01), axis
