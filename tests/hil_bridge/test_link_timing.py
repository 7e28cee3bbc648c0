"""The default links keep the loop's timing: the fix of t_k is used at tick k.

The Jetson sends the position fix first and the STM32 ticks ``link.stm32_phase_us`` (5 ms)
after the sensor instant, so over 115200 baud and 1 Mbit/s CAN, with their latencies,
TDs-LESO-BSC's settled errors stay within 2× of the in-process loop's (or within
1 mm / 1 mrad of them), where a fix used one tick late made them 4-13×.
"""

from __future__ import annotations

import pytest

from hil_bridge import config
from hil_bridge.modes import inprocess, lockstep

SETTLED_FACTOR = 2.0  # the bound on settled RMS, default links against in-process
ABS_SLACK = {"x": 1e-3, "y": 1e-3, "z": 1e-3, "theta": 1e-3}  # [m, m, m, rad]


def _cfg(beta: int, mode: str) -> config.Config:
    return config.load("spiral").with_overrides(
        (f"beta={beta}", f"mode={mode}", "duration_s=40", "output.figures=false",
         "output.mcap=false")
    )  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("beta", [1, 5])
def test_default_links_settled_errors_within_twice_in_process(beta: int) -> None:
    ref = inprocess.run(_cfg(beta, "inprocess")).summary.rms_settled
    res = lockstep.run(_cfg(beta, "lockstep")).run.summary
    for axis, want in ref.items():
        got = res.rms_settled[axis]
        assert got <= SETTLED_FACTOR * want or got - want <= ABS_SLACK[axis], (axis, got, want)
    fix = res.timing.freshness["fix"] if res.timing else None
    assert fix is not None
    phase = _cfg(beta, "lockstep").link.stm32_phase_us
    assert fix.age_p50_us == fix.age_max_us == phase  # the fix of t_k, at tick k


def test_a_late_uart_that_misses_the_phase_shows_in_the_fix_age() -> None:
    """A 3 ms UART latency puts the fix at t_k + 6.9 ms: past the 5 ms phase, a tick late."""
    cfg = _cfg(1, "lockstep").with_overrides(("duration_s=5", "link.uart.latency_us=3000"))
    assert _fix_age_p50_us(cfg) >= 20_000
    assert _fix_age_p50_us(cfg.with_overrides(("link.stm32_phase_us=13000",))) == 13_000


def _fix_age_p50_us(cfg: config.Config) -> int:
    timing = lockstep.run(cfg).run.summary.timing
    assert timing is not None
    age = timing.freshness["fix"].age_p50_us
    assert age is not None  # the run reached TRACKING
    return int(age)
