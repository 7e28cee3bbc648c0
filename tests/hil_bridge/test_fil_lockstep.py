"""The lockstep firmware-in-the-loop run: ideal links reproduce the in-process loop; the
state machine reacts to lost inputs and commands as the C firmware would."""

from __future__ import annotations

from functools import cache

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware_py.stm32.app import State, failsafe_pulses
from hil_bridge import config
from hil_bridge.modes import inprocess, lockstep
from protocols.mavlink_codec import STM32_COMPONENT_ID, STM32_SYSTEM_ID, jetson_encoder
from protocols.mavlink_messages import CommandLong

pytestmark = pytest.mark.slow  # lockstep runs of every controller against in-process


def _scn(name: str, *overrides: str) -> config.Config:
    return config.load(name).with_overrides(("output.figures=false", *overrides))


@cache
def _fil(name: str, *overrides: str) -> lockstep.LockstepResult:
    return lockstep.run(_scn(name, *overrides), None, None)


# Every controller over ideal links, the paper's two trajectories at β = 1 and 5: 30 s hold
# the 1 % (measured ≤ 0.55 %, the settled window 20-30 s). BSC on the raster at β = 1 is the
# sensitive case — no observer, so the TAU_ACHIEVED frame's 2^-12 N rounding of τ and the
# first tick's reference (the Jetson sends one tick ahead) move its small settled errors by
# 1.5-2 % over 30-60 s — and is checked over the whole raster (220 s: 0.54 %).
IDEAL_CASES = [
    pytest.param(name, controller, beta, 30.0, id=f"{name}-{controller}-beta{beta}")
    for name in ("spiral", "raster")
    for controller in ("tds-leso-bsc", "leso-bsc", "bsc")
    for beta in (1, 5)
    if (name, controller, beta) != ("raster", "bsc", 1)
]
IDEAL_CASES.append(
    pytest.param("raster", "bsc", 1, 220.0, id="raster-bsc-beta1-220s", marks=pytest.mark.slow)
)


@pytest.mark.parametrize(("name", "controller", "beta", "duration_s"), IDEAL_CASES)
def test_ideal_links_reproduce_the_inprocess_loop_within_1_percent(
    name: str, controller: str, beta: int, duration_s: float
) -> None:
    common = (
        "firmware=fixed", f"controller={controller}", f"beta={beta}", f"duration_s={duration_s}",
    )  # fmt: skip
    ref = inprocess.run(_scn(name, *common)).summary.as_dict()
    got = _fil(name, *common, "link.ideal=true").run.summary.as_dict()
    for window in ("rms", "rms_settled"):
        for axis, value in ref[window].items():
            assert got[window][axis] == pytest.approx(value, rel=0.01), (window, axis)
    assert got["firmware_state"]["tracking_ticks"] == got["ticks"]


def test_default_links_track_and_pass_every_timing_check() -> None:
    r = _fil("spiral", "firmware=fixed", "duration_s=30").run.summary.as_dict()
    assert r["mode"] == "lockstep"
    assert r["timing"]["violations"] == {"freshness": 0, "budget": 0, "deadline": 0}
    for axis, value in r["rms_settled"].items():
        assert value < 0.02, axis  # the position fix is one tick old over the UART
    uart = r["timing"]["uart"]["jetson_to_stm32"]
    assert 0 < uart["max_bytes_per_tick"] <= uart["budget_bytes_per_tick"] == 230
    links = r["links"]
    assert links["uart_jetson_to_stm32"]["frames_ok"] > 2 * r["ticks"]
    assert links["uart_jetson_to_stm32"]["errors"] == {}
    assert links["can"]["stm32_rx_errors"] == {}
    assert 0.0 < links["can"]["utilization"] < 0.2


def test_uart_outage_sends_the_firmware_to_failsafe_and_it_stays_there() -> None:
    res = _fil("spiral", "firmware=fixed", "duration_s=4", "faults.uart_outage=[1.0, 2.0]")
    states = [r.state for r in res.rig.reports]
    assert states[10] is State.TRACKING
    first_fs = states.index(State.FAILSAFE)
    # the position fix (500 ms limit) or the reference (200 ms) ages out after t = 1 s
    assert 1.0 < res.rig.reports[first_fs].t_us / 1e6 < 1.6
    assert all(s is State.FAILSAFE for s in states[first_fs:])  # latched until disarm
    assert all(r.pulses_us == failsafe_pulses() for r in res.rig.reports[first_fs:])
    summary = res.run.summary.as_dict()
    assert summary["firmware_state"]["failsafe_entries"] == 1
    assert summary["timing"]["violations"]["freshness"] > 0


def test_can_faults_are_dropped_and_counted_and_the_run_survives() -> None:
    res = _fil(
        "spiral", "firmware=fixed", "duration_s=25", "faults.can_corrupt_probability=0.05", "seed=3"
    )
    s = res.run.summary.as_dict()
    errors = s["links"]["can"]["stm32_rx_errors"]
    assert errors.get("crc_error", 0) > 0
    assert s["firmware_state"]["final"] == "TRACKING"
    assert s["rms_settled"]["z"] < 0.01


def test_unsigned_command_is_refused_and_counted_signed_one_accepted() -> None:
    f = lockstep.build(_scn("spiral", "firmware=float", "duration_s=2"))
    unsigned = jetson_encoder(signing=None, signed_messages=())
    disarm = CommandLong.arm_disarm(False, STM32_SYSTEM_ID, STM32_COMPONENT_ID)

    def inject_unsigned(now: int) -> None:
        f.uart.a.write(unsigned.encode(disarm, now))

    def inject_signed(now: int) -> None:
        f.uart.a.write(f.jetson.tx.encode(disarm, now))

    f.sched.every(20_000, f.plant_node.sample, priority=0)
    f.sched.every(20_000, lambda now: f.jetson.tick(), priority=1)
    f.sched.every(20_000, lambda now: f.reports.append(f.app.tick()), phase_us=1000, priority=2)
    f.sched.at(500_000, inject_unsigned, priority=1)
    f.sched.at(1_000_000, inject_signed, priority=1)
    f.jetson.arm_pending = True
    f.sched.run_until(1_500_000)
    by_t = {r.t_us: r.state for r in f.reports}
    assert by_t[481_000] is State.TRACKING
    assert by_t[521_000] is State.TRACKING  # the unsigned disarm changed nothing
    assert f.app.rx.counters.unsigned == 1
    assert by_t[1_021_000] is State.BOOT  # the signed disarm took effect
    acks = f.jetson.stats.acks
    assert acks.get(f"{mavlink2.MAV_CMD_COMPONENT_ARM_DISARM}:{mavlink2.MAV_RESULT_ACCEPTED}")
