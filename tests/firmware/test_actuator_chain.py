"""Open-loop actuator chain: τ command → allocate_q → pwm_frame → the plant's ESC and servo
models at steady state → τ = B(γ)F, compared with the allocator's achieved τ.

Tolerance, per jet i (docs/actuators.md, "Actuator chain"): the 1 µs ESC step gives
|δF_i| ≤ Fm (x_i/375 + 1/(4·375²)), x_i = sqrt(|F_i|/Fm) (2.54 mN at full thrust, the
absolute worst case; near the dead band the error is small in newtons but 100 % of a
command below 1.7 µN, which maps to neutral); the 1 µs servo step gives |δγ_i| ≤ π/4000 rad.
A jet's force vector then moves by ≤ δF_i + (|F_i| + δF_i) δγ_i, and τ by the sum over
the jets (× l for τr), plus the fixed-point bound of achieved τ vs its own F, γ.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.stm32.allocation import (
    ATAN_MAX_ERROR_LSB,
    FORCE_FRAC_BITS,
    GAMMA_FRAC_BITS,
    AllocationQ,
    allocate_q,
    quantize_params,
)
from firmware_py.stm32.pwm import PwmMode, PwmParams, pwm_frame
from firmware_py.stm32.qmath import from_q, to_q
from sim_plant.actuators import ActuatorParams, ActuatorState, actuator_step, actuator_wrench

Q = quantize_params()
FF, MF = Q.force_frac_bits, Q.moment_frac_bits
PP = PwmParams()
AP = ActuatorParams()
FM = 0.95  # [N]
SPAN = 375  # [µs] ESC pulse span beyond the dead band
D_GAMMA_PWM = math.pi / 4000  # [rad] half of a 1 µs servo step (2000 µs per π rad)
SETTLE_US = 2_000_000  # [µs] 40 thrust time constants; servos slew 21 rad
L = AP.lever_arm_m
LSB = 2.0**-FORCE_FRAC_BITS
# fixed-point achieved τ vs B(γ_q)F_q (derived in test_allocation_fixed.py)
_JET_Q = 0.5 * LSB + FM * (ATAN_MAX_ERROR_LSB * 2.0**-31 + 0.5 * 2.0**-GAMMA_FRAC_BITS) + 1e-9
Q_BOUND = (4 * _JET_Q + 0.5 * 2.0**-FF, 4 * (_JET_Q + 0.5 * LSB) + 0.5 * 2.0**-FF)


def _chain(tu: float, tw: float, tr: float) -> tuple[AllocationQ, tuple[float, float, float]]:
    a = allocate_q(Q, to_q(tu, FF), to_q(tw, FF), to_q(tr, MF))
    pulses = pwm_frame(a.F_q, a.gamma_q, PwmMode.RUN, PP)
    state = actuator_step(AP, ActuatorState(), pulses, SETTLE_US)
    return a, actuator_wrench(AP, state)


def _bound(a: AllocationQ) -> np.ndarray:
    e = 0.0
    for f_q in a.F_q:
        f = abs(from_q(f_q, FORCE_FRAC_BITS))
        d_f = FM * (math.sqrt(f / FM) / SPAN + 0.25 / SPAN**2)
        e += d_f + (f + d_f) * D_GAMMA_PWM
    return np.array([e + Q_BOUND[0], e + Q_BOUND[1], L * e + 0.5 * 2.0**-MF + 1e-9])


def _achieved(a: AllocationQ) -> np.ndarray:
    return np.array([from_q(a.tau_u_q, FF), from_q(a.tau_w_q, FF), from_q(a.tau_r_q, MF)])


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(-0.5, 0.5, allow_nan=False),
)
def test_chain_recovers_the_achieved_tau(tu: float, tw: float, tr: float) -> None:
    a, tau = _chain(tu, tw, tr)
    assert np.all(np.abs(np.subtract(tau, _achieved(a))) <= _bound(a))


def test_chain_worst_case_bound_and_what_it_means() -> None:
    # The bound at four full jets: 4 (2.535 mN + 0.953 N · 0.785 mrad) = 13.1 mN for τu, τw.
    rng = np.random.default_rng(21)
    worst_ratio = 0.0
    worst = np.zeros(3)
    for tu, tw, tr in rng.uniform([-4, -2.5, -0.5], [4, 2.5, 0.5], size=(400, 3)):
        a, tau = _chain(float(tu), float(tw), float(tr))
        err = np.abs(np.subtract(tau, _achieved(a)))
        worst = np.maximum(worst, err)
        worst_ratio = max(worst_ratio, float(np.max(err / _bound(a))))
    assert worst_ratio <= 1.0
    assert worst_ratio > 0.3  # the bound is derived, not padded
    assert np.all(worst <= [0.0132, 0.0132, 0.00165])


def test_hover_at_full_heave_through_the_chain() -> None:
    # τw = -1.9 N: all jets at 1900 µs, ankles at 1833 µs = 333 µs · π/2000 = 0.52308 rad,
    # 0.52 mrad short of π/6, so the plant delivers 4 · 0.95 · sin(0.52308) = 1.8983 N.
    a, tau = _chain(0.0, -1.9, 0.0)
    pulses = pwm_frame(a.F_q, a.gamma_q, PwmMode.RUN, PP)
    assert pulses[0:8] == (1900,) * 4 + (1833,) * 4
    assert abs(tau[1] + 4 * 0.95 * math.sin(333 * math.pi / 2000)) < 1e-15
    assert abs(tau[0]) < 1e-12 and abs(tau[2]) < 1e-12


def test_zero_command_is_neutral_through_the_chain() -> None:
    a, tau = _chain(0.0, 0.0, 0.0)
    assert pwm_frame(a.F_q, a.gamma_q, PwmMode.RUN, PP)[0:8] == (1500,) * 8
    assert tau == (0.0, 0.0, 0.0)
