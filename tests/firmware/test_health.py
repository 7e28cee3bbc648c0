"""The firmware's health checks: pure integer step functions, one verdict per sample."""

from __future__ import annotations

import ast
import inspect

import pytest

from firmware_py.stm32 import health
from firmware_py.stm32.health import (
    CHECKS,
    SUBJECTS,
    AgreeLimits,
    AgreeState,
    HealthParams,
    HeartbeatState,
    SampleLimits,
    SampleState,
    StuckLimits,
    StuckState,
    TimingLimits,
    TimingState,
    agree_step,
    heartbeat_faulty,
    heartbeat_received,
    heartbeat_silent,
    missed_step,
    refused_step,
    sample_step,
    stuck_step,
    tick_end_step,
    tick_start_step,
    wrap_raw,
)
from protocols.can_codec import load_database

LIM = SampleLimits(raw_min=-1000, raw_max=1000, rate_per_s=10_000, noise=5, gate=20)
YAW = HealthParams().yaw


def _step(
    lim: SampleLimits,
    s: SampleState,
    value: tuple[int, ...] | None,
    t_us: int,
    predicted: tuple[int, ...] | None = None,
    *,
    now_us: int | None = None,
) -> tuple[SampleState, str | None]:
    now = t_us if now_us is None else now_us
    return sample_step(lim, s, value, t_us=t_us, now_us=now, predicted=predicted)


def test_the_module_is_integer_only_as_the_c_firmware_would_be() -> None:
    tree = ast.parse(inspect.getsource(health))
    problems = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, float):
            problems.append(f"float literal {node.value!r} at line {node.lineno}")
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div):
            problems.append(f"true division at line {node.lineno}")
        elif isinstance(node, ast.Name) and node.id in {"float", "round", "math", "abs"}:
            problems.append(f"{node.id} at line {node.lineno}")
        elif isinstance(node, ast.ImportFrom) and node.module not in {
            "__future__",
            "dataclasses",
        }:
            problems.append(f"import from {node.module}")
    assert problems == []


def test_the_check_and_subject_names_of_the_contract() -> None:
    for name in (
        "nan", "range", "rate", "innovation", "stuck", "future", "cross_check", "stale",
        "heartbeat", "overrun", "watchdog", "auth", "replay", "counter", "filter",
    ):  # fmt: skip
        assert name in CHECKS
    assert SUBJECTS == (
        "fix", "yaw", "depth", "reference", "act", "imu", "depth_node", "jetson", "stm32",
        "velocity", "dvl_node",
    )  # fmt: skip
    assert len(set(CHECKS)) == len(CHECKS)


def test_a_sample_is_accepted_and_becomes_the_last_one() -> None:
    s, verdict = _step(LIM, SampleState(), (10,), 1_000)
    assert verdict is None
    assert (s.last, s.last_us, s.accepted_run, s.refused_run) == ((10,), 1_000, 1, 0)


@pytest.mark.parametrize(
    ("value", "t_us", "now_us", "predicted", "check"),
    [
        (None, 20_000, 20_000, None, "nan"),
        ((10,), 30_000, 20_000, None, "future"),  # 10 ms ahead, no tolerance
        ((1001,), 20_000, 20_000, None, "range"),
        ((-1001,), 20_000, 20_000, None, "range"),
        ((10 + 200 + 5 + 1,), 20_000, 20_000, None, "rate"),  # 10 000/s · 20 ms + 5 noise
        ((10 + 30,), 20_000, 20_000, (10,), "innovation"),  # 30 > gate 20 from ŷ
    ],
)
def test_each_check_refuses_what_it_should(
    value: tuple[int, ...] | None,
    t_us: int,
    now_us: int,
    predicted: tuple[int, ...] | None,
    check: str,
) -> None:
    s, _ = _step(LIM, SampleState(), (10,), 0)
    s2, verdict = _step(LIM, s, value, t_us, predicted, now_us=now_us)
    assert verdict == check
    assert s2.last == (10,)  # the last accepted sample is kept
    assert (s2.refused_run, s2.refused, s2.accepted_run) == (1, 1, 0)


def test_the_rate_limit_grows_with_the_time_since_the_last_accepted_sample() -> None:
    s, _ = _step(LIM, SampleState(), (0,), 0)
    assert _step(LIM, s, (300,), 20_000)[1] == "rate"  # 300 > 205
    assert _step(LIM, s, (300,), 40_000)[1] is None  # 300 ≤ 405


def test_the_innovation_gate_applies_only_with_a_prediction() -> None:
    s, _ = _step(LIM, SampleState(), (0,), 0)
    assert _step(LIM, s, (100,), 20_000)[1] is None
    assert _step(LIM, s, (100,), 20_000, predicted=(79,))[1] == "innovation"
    assert _step(LIM, s, (100,), 20_000, predicted=(80,))[1] is None


def test_the_fix_is_judged_as_a_vector() -> None:
    lim = HealthParams().fix
    s, _ = _step(lim, SampleState(), (0, 0), 0)
    # 300 mm on each axis is 424 mm: more than the 325 mm the robot can move in one tick
    # with the noise allowance, though each axis alone is under it
    assert _step(lim, s, (300, 300), 20_000, predicted=(0, 0))[1] == "rate"
    assert _step(lim, s, (250, 250), 200_000, predicted=(0, 0))[1] is None  # 354 mm
    assert _step(lim, s, (290, 290), 200_000, predicted=(0, 0))[1] == "innovation"


def test_the_yaw_wraps_at_pi() -> None:
    s, _ = _step(YAW, SampleState(), (31_400,), 0)
    # from +3.1400 rad to −3.1400 rad is 0.0032 rad the short way round
    assert _step(YAW, s, (-31_400,), 20_000, predicted=(-31_390,))[1] is None
    assert wrap_raw(-31_400 - 31_400, YAW.modulus) == 32


def test_a_run_of_refusals_is_counted_and_broken_by_an_accepted_sample() -> None:
    s, _ = _step(LIM, SampleState(), (0,), 0)
    for k in range(1, 4):
        s = refused_step(s) if k == 1 else _step(LIM, s, None, k * 20_000)[0]
    assert (s.refused_run, s.refused) == (3, 3)
    s = missed_step(s)  # no sample: the run neither grows nor ends
    assert s.refused_run == 3
    s, _ = _step(LIM, s, (1,), 100_000)
    assert (s.refused_run, s.refused, s.accepted_run) == (0, 3, 1)


def test_stuck_needs_repeats_while_the_reference_moves() -> None:
    p = StuckLimits(repeats=3, expected=10)
    s = StuckState()
    s, stuck = stuck_step(p, s, (5,), 4)
    assert not stuck and s.repeats == 0
    for _ in range(2):
        s, stuck = stuck_step(p, s, (5,), 4)
        assert not stuck
    s, stuck = stuck_step(p, s, (5,), -4)  # |expected| adds up: 12 ≥ 10 after 3 repeats
    assert stuck and (s.repeats, s.expected) == (3, 12)
    s, stuck = stuck_step(p, s, (6,), 4)  # the value moved: not stuck
    assert not stuck and s.repeats == 0


def test_a_value_at_rest_while_the_reference_rests_is_not_stuck() -> None:
    p = StuckLimits(repeats=3, expected=10)
    s = StuckState()
    for _ in range(100):
        s, stuck = stuck_step(p, s, (5,), 0)
        assert not stuck


def test_two_sources_disagree_only_for_a_run_of_samples() -> None:
    p = AgreeLimits(tolerance=300, samples=3)
    s = AgreeState()
    s, bad = agree_step(p, s, 1000, 1299)
    assert not bad and s.run == 0
    for _ in range(2):
        s, bad = agree_step(p, s, 1000, 1301)
        assert not bad
    s, bad = agree_step(p, s, 1000, 1301)
    assert bad
    s, bad = agree_step(p, s, 1000, 1000)
    assert not bad and s.run == 0


def test_heartbeats_silent_faulty_and_safe() -> None:
    hb = HeartbeatState()
    assert not heartbeat_silent(hb, 300_000, 300_000, 0)
    assert heartbeat_silent(hb, 300_001, 300_000, 0)  # never heard since boot
    assert not heartbeat_faulty(hb)
    hb = heartbeat_received(hb, 100_000, 1, 0)
    assert not heartbeat_silent(hb, 400_000, 300_000, 0)
    assert heartbeat_silent(hb, 400_001, 300_000, 0)
    assert heartbeat_faulty(heartbeat_received(hb, 200_000, 3, 0))  # State 3: fault
    assert heartbeat_faulty(heartbeat_received(hb, 200_000, 1, 0x08))  # sensor fault bit
    safe = hb
    for k in range(1, 4):
        safe = heartbeat_received(safe, 100_000 * (k + 1), 2, 0)
        assert heartbeat_faulty(safe, 3) is (k == 3)  # outputs neutral 3 heartbeats in a row
        assert not heartbeat_faulty(safe)  # a sensor node's State 2 is no fault
    assert heartbeat_received(safe, 600_000, 1, 0).safe_run == 0


def test_a_missed_tick_an_overrun_and_the_watchdog() -> None:
    p = TimingLimits(budget_us=10_000, gap_us=40_000, watchdog_us=100_000)
    s, missed, expired = tick_start_step(p, TimingState(), 1_000)
    assert not missed and not expired
    s, over = tick_end_step(p, s, 1_000, 1_000)
    assert not over
    s, missed, expired = tick_start_step(p, s, 41_000)  # one tick skipped: 40 ms, allowed
    assert not missed and not expired
    s, over = tick_end_step(p, s, 41_000, 52_000)  # 11 ms > 10 ms budget
    assert over
    s, missed, expired = tick_start_step(p, s, 112_000)  # 71 ms after the last start
    assert missed and not expired
    s, _ = tick_end_step(p, s, 112_000, 112_000)
    _, missed, expired = tick_start_step(p, s, 212_001)  # 100 ms + 1 µs after the kick
    assert missed and expired


def test_an_input_is_lost_sooner_than_it_is_cleared_and_a_gap_is_not_a_reset() -> None:
    p = HealthParams()
    assert p.refused_run_lost < p.accepted_run_cleared
    assert p.timing.gap_us < p.timing.watchdog_us


def test_the_can_inputs_limits_follow_the_dbc_and_keep_their_physical_meaning() -> None:
    db, p = load_database(), HealthParams()
    for limits, message, signal in (
        (p.yaw, "IMU_YAW", "Yaw"),
        (p.depth, "DEPTH", "Depth"),
        (p.velocity, "DVL_VEL", "Surge"),
        (p.velocity, "DVL_VEL", "Heave"),
    ):
        sig = db.message(message).signal(signal)
        if message != "IMU_YAW":  # the node saturates at the DBC's ends: they are refused
            assert (limits.raw_min, limits.raw_max) == (sig.raw_min + 1, sig.raw_max - 1)
        assert limits.future_us == health.CAN_STAMP_AHEAD_US
    lsb = db.message("DEPTH").signal("Depth").scale  # [m] 0.1 mm
    # the depth checks in metres, as they were when the frame's LSB was 1 mm
    assert p.depth.rate_per_s * lsb == pytest.approx(2.0)  # [m/s]
    assert p.depth.noise * lsb == pytest.approx(0.114)  # [m] 8·√2·10 mm
    assert p.depth.gate * lsb == pytest.approx(0.180)  # [m]
    assert p.depth_stuck.expected * lsb == pytest.approx(0.020)  # [m]
    assert p.depth_fix.tolerance * lsb == pytest.approx(0.300)  # [m]
    v = db.message("DVL_VEL").signal("Surge").scale  # [m/s] 0.1 mm/s
    assert p.velocity.noise * v == pytest.approx(8 * 2**0.5 * 0.005, rel=1e-3)  # σ = 5 mm/s
    assert p.velocity.gate == 0  # no observer predicts the DVL
