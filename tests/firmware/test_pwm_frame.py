"""The 18-channel frame: channel order, "H" pose, shells, failsafe, timers, HAL write."""

from __future__ import annotations

import math

import pytest

from firmware_py.errors import ParameterError, QFormatError
from firmware_py.stm32.allocation import FORCE_FRAC_BITS, GAMMA_FRAC_BITS
from firmware_py.stm32.hal import PwmOutput
from firmware_py.stm32.pwm import (
    CH_ANKLE,
    CH_ESC,
    CH_HIP,
    CH_KNEE,
    CH_SHELL,
    N_CHANNELS,
    N_PWM_COUNTERS,
    PWM_PERIOD_US,
    PWM_SAT_ANKLE,
    PWM_SAT_ESC,
    TIMERS,
    PwmMode,
    PwmParams,
    esc_pulse,
    failsafe_frame,
    pwm_frame,
    timer_registers,
    write_frame,
)
from firmware_py.stm32.qmath import new_sat_counters, to_q
from sim_plant import actuators as plant_act

PP = PwmParams()
F_FULL = to_q(0.95, FORCE_FRAC_BITS)


def test_channel_map_matches_the_plant() -> None:
    assert N_CHANNELS == plant_act.N_PWM_CHANNELS
    assert (CH_ESC, CH_ANKLE, CH_HIP, CH_KNEE, CH_SHELL) == (
        plant_act.CH_ESC,
        plant_act.CH_ANKLE,
        plant_act.CH_HIP,
        plant_act.CH_KNEE,
        plant_act.CH_SHELL,
    )


def test_run_frame_order_and_pose() -> None:
    F = (F_FULL, -F_FULL, 0, to_q(0.2, FORCE_FRAC_BITS))
    g = (to_q(math.pi / 6, GAMMA_FRAC_BITS), to_q(-0.1, GAMMA_FRAC_BITS), 0, 0)
    fr = pwm_frame(F, g, PwmMode.RUN)
    assert len(fr) == N_CHANNELS and all(type(p) is int for p in fr)
    assert fr[0:4] == (1900, 1100, 1500, esc_pulse(PP, F[3]))
    assert fr[4:8] == (1833, 1500 - round(0.1 * 2000 / math.pi), 1500, 1500)
    assert fr[8:16] == (1500,) * 8  # hips and knees: the "H" pose (0 rad)
    assert fr[16:18] == (2500, 2500)  # shells open, +90°


def test_failsafe_frame() -> None:
    fs = failsafe_frame(PP)
    assert fs == (1500,) * 4 + (1500,) * 4 + PP.pose_us
    # inputs are ignored, even absurd ones
    assert pwm_frame((F_FULL,) * 4, (2**31 - 1,) * 4, PwmMode.FAILSAFE) == fs
    assert fs[0:4] == (PP.esc_neutral_us,) * 4


def test_pose_and_shell_parameters() -> None:
    p = PwmParams(
        hip_pose_rad=(0.1, -0.1, 0.2, -0.2),
        knee_pose_rad=(math.pi / 4,) * 4,
        shell_open=False,
    )
    fr = pwm_frame((0,) * 4, (0,) * 4, PwmMode.RUN, p)
    assert fr[8:12] == tuple(1500 + round(a * 2000 / math.pi) for a in (0.1, -0.1, 0.2, -0.2))
    assert fr[12:16] == (2000,) * 4
    assert fr[16:18] == (1500, 1500)  # closed
    assert failsafe_frame(p)[8:] == fr[8:]  # failsafe holds the same pose


def test_frame_counts_clamps() -> None:
    c = new_sat_counters(1 + N_PWM_COUNTERS)
    pwm_frame((F_FULL + 10, 0, 0, 0), (PP.ankle_max_q + 1, 0, 0, 0), PwmMode.RUN,
              counters=c, index=1)  # fmt: skip
    assert c[1 + PWM_SAT_ESC] == 1 and c[1 + PWM_SAT_ANKLE] == 1 and c[0] == 0
    with pytest.raises(QFormatError):
        pwm_frame((0,) * 4, (0,) * 4, PwmMode.RUN, counters=c, index=2)


@pytest.mark.parametrize(
    ("F", "g", "mode", "match"),
    [
        ((0, 0, 0), (0,) * 4, PwmMode.RUN, "F_q"),
        ((0,) * 4, (0.5, 0, 0, 0), PwmMode.RUN, "gamma_q"),
        ((0, 0, 2**31, 0), (0,) * 4, PwmMode.RUN, "F_q"),
        ((0,) * 4, (0,) * 4, "run", "mode"),
    ],
)
def test_bad_frame_inputs(F: tuple[int, ...], g: tuple[int, ...], mode: object, match: str) -> None:
    with pytest.raises((ParameterError, QFormatError), match=match):
        pwm_frame(F, g, mode)  # type: ignore[arg-type]


def test_timer_registers() -> None:
    assert timer_registers(168_000_000) == (167, 19_999)
    assert timer_registers(84_000_000) == (83, 19_999)
    for t in TIMERS:
        assert (t.clock_hz // (t.psc + 1)) == 1_000_000  # 1 µs per count
        assert t.arr + 1 == PWM_PERIOD_US  # 50 Hz
        assert t.clock_hz == (168_000_000 if t.bus == "APB2" else 84_000_000)
        assert len(t.channels) <= (2 if t.name in ("TIM9", "TIM12") else 4)
    channels = sorted(ch for t in TIMERS for ch in t.channels)
    assert channels == list(range(N_CHANNELS))  # every channel on exactly one timer
    for bad in (0, 84_500_000, 1.68e8):
        with pytest.raises(ParameterError, match="clock_hz"):
            timer_registers(bad)  # type: ignore[arg-type]


class _RecordingPwm(PwmOutput):
    def __init__(self) -> None:
        self.staged: dict[int, int] = {}
        self.pushed: list[dict[int, int]] = []

    def write(self, channel: int, pulse_us: int) -> None:
        self.staged[channel] = pulse_us

    def push(self) -> None:
        self.pushed.append(dict(self.staged))


def test_write_frame_stages_all_and_pushes_once() -> None:
    out = _RecordingPwm()
    fr = pwm_frame((F_FULL, 0, 0, 0), (0,) * 4, PwmMode.RUN)
    write_frame(out, fr)
    assert out.pushed == [dict(enumerate(fr))]
    with pytest.raises(ParameterError, match="frame"):
        write_frame(out, fr[:17])
