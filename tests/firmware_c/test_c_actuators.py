"""The C allocation and PWM map against allocation.allocate_q and pwm.pwm_frame, bit for bit.

Random commands inside and far outside the actuators' reach (every branch of the priority:
yaw clamped, horizontal budget, heave capacity with interpolation or bisection, the
alternative order, zero slack), every parameter variant the configuration allows, and the
PWM frames with their clamps, in RUN and FAILSAFE; the allocation with its reversal hold
(``allocate_step_q``: the branch state carried over sequences of commands that cross the
lower branch's end, from any state); and the C chain (law, allocation with the hold, PWM,
the LESO fed the achieved τ) against the same steps in Python.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

from firmware_py.reference.params import ControllerParams
from firmware_py.signals import Measurement, Reference
from firmware_py.stm32 import c_law
from firmware_py.stm32.allocation import (
    Q_TIE_LSB,
    AllocationQ,
    AllocParams,
    BranchState,
    allocate_q,
    allocate_step_q,
    atan_q31,
    quantize_params,
)
from firmware_py.stm32.binding import measurement_q, params_q, reference_q
from firmware_py.stm32.control_q import ControlStateQ, control_step_q, observer_step_q
from firmware_py.stm32.pwm import PwmMode, PwmParams, pwm_frame

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
RNG_SEED = 5107  # [-]

ALLOC_VARIANTS = {
    "default": (AllocParams(), 23, 28),
    "surge-first": (AllocParams(heave_over_surge=False), 23, 28),
    "no-slack": (AllocParams(heave_slack_n=0.0), 23, 28),
    "wide-tilt": (AllocParams(ankle_limit_rad=math.pi / 4, lever_arm_m=0.3), 20, 26),
    "strong-jets": (AllocParams(thrust_max_n=3.0, ankle_limit_rad=0.2), 16, 30),
}


def _c_allocate(
    lib: ctypes.CDLL, q: c_law.AllocParamsC, tau: tuple[int, int, int]
) -> tuple[AllocationQ, list[int]]:
    counters = (ctypes.c_uint32 * 3)()
    out = c_law.AllocationC()
    lib.tasr_allocate(ctypes.byref(q), *tau, counters, ctypes.byref(out))
    return _allocation(out), list(counters)


def _allocation(out: c_law.AllocationC) -> AllocationQ:
    return AllocationQ(
        F_q=tuple(out.F_q),
        gamma_q=tuple(out.gamma_q),
        tau_u_q=out.tau_u_q,
        tau_w_q=out.tau_w_q,
        tau_r_q=out.tau_r_q,
        sat_surge=bool(out.sat_surge),
        sat_heave=bool(out.sat_heave),
        sat_yaw=bool(out.sat_yaw),
    )


def _commands(
    rng: np.random.Generator, n: int, p: AllocParams, ff: int, mf: int
) -> list[tuple[int, int, int]]:
    """τ commands: inside the reach and beyond it (±1.6 times the reach of four jets on
    each axis), and anywhere in int32."""
    reach = 1.6 * 4 * p.thrust_max_n  # [N]
    u = rng.uniform(-reach, reach, n) * 2.0**ff
    w = rng.uniform(-reach, reach, n) * 2.0**ff
    r = rng.uniform(-reach, reach, n) * p.lever_arm_m * 2.0**mf
    near = np.clip(np.stack([u, w, r], axis=1), INT32_MIN, INT32_MAX).astype(np.int64)
    wide = rng.integers(INT32_MIN, INT32_MAX, size=(n // 4, 3), endpoint=True, dtype=np.int64)
    wide >>= rng.integers(0, 32, size=(n // 4, 3))
    small = rng.integers(-50, 50, size=(n // 8, 3))  # rounding ties near zero
    edges = [(0, 0, 0), (INT32_MAX, INT32_MAX, INT32_MAX), (INT32_MIN, INT32_MIN, INT32_MIN)]
    out = [tuple(int(x) for x in row) for row in [*near, *wide, *small]] + edges
    return out  # type: ignore[return-value]


@pytest.mark.parametrize("variant", sorted(ALLOC_VARIANTS))
def test_allocation_is_bit_exact(clib: ctypes.CDLL, variant: str) -> None:
    params, ff, mf = ALLOC_VARIANTS[variant]
    q = quantize_params(params, ff, mf)
    qc = c_law.alloc_params_c(q)
    rng = np.random.default_rng([RNG_SEED, sorted(ALLOC_VARIANTS).index(variant)])
    bad = []
    branches = {"surge": 0, "heave": 0, "yaw": 0}
    for tau in _commands(rng, 2000, params, ff, mf):
        counters = [0, 0, 0]
        want = allocate_q(q, *tau, counters=counters)
        got = _c_allocate(clib, qc, tau)
        if got != (want, counters):
            bad.append(tau)
        branches["surge"] += want.sat_surge
        branches["heave"] += want.sat_heave
        branches["yaw"] += want.sat_yaw
    assert bad[:5] == []
    assert min(branches.values()) > 20  # every priority stage was exercised


HOLD_VARIANTS = {
    **ALLOC_VARIANTS,
    "short-hold": (AllocParams(reversal_hold_ticks=3), 23, 28),
    "no-hold": (AllocParams(reversal_hold_ticks=0), 23, 28),
}


def _hold_sequence(
    rng: np.random.Generator, n: int, p: AllocParams, ff: int, mf: int
) -> list[tuple[int, int, int]]:
    """Commands that wander across the lower branch's end s_L = 2hc − |m| with heave asked
    beyond what that end gives: runs of contested ticks (long enough for the count to
    saturate), broken by runs up the upper branch and quiet ticks."""
    hc = p.thrust_max_n * math.cos(p.ankle_limit_rad)  # [N]
    v_max = 4 * p.thrust_max_n * math.sin(p.ankle_limit_rad)  # [N] heave at the tilt limit
    out: list[tuple[int, int, int]] = []
    while len(out) < n:
        m = rng.uniform(-1.2, 1.2) * hc  # [N] the run's yaw demand
        s_l = max(0.0, 2 * hc - abs(m))
        kind = rng.random()
        length = int(rng.integers(1, 120))
        su, sw = rng.choice([-1.0, 1.0]), rng.choice([-1.0, 1.0])
        u0, w0 = s_l + rng.uniform(0.1, 1.9) * hc, rng.uniform(0.5, 1.05) * v_max
        for _ in range(length):
            if kind < 0.6:  # up the upper branch with more heave than the lower's end gives
                u = u0 + rng.normal(0.0, 0.02) * hc
                w = w0 + rng.normal(0.0, 0.01) * v_max
            elif kind < 0.8:  # far up the upper branch
                u = rng.uniform(2.5, 4.0) * hc
                w = rng.uniform(0.0, 1.0) * p.thrust_max_n
            else:  # quiet
                u = rng.uniform(-0.5, 0.5) * hc
                w = rng.uniform(-0.3, 0.3) * p.thrust_max_n
            tau = (su * u * 2.0**ff, sw * w * 2.0**ff, m * p.lever_arm_m * 2.0**mf)
            out.append(tuple(int(np.clip(x, INT32_MIN, INT32_MAX)) for x in tau))  # type: ignore[arg-type]
    return out[:n]


def _c_step(
    lib: ctypes.CDLL, q: c_law.AllocParamsC, st: c_law.BranchStateC, tau: tuple[int, int, int]
) -> tuple[AllocationQ, list[int]]:
    counters = (ctypes.c_uint32 * 3)()
    out = c_law.AllocationC()
    lib.tasr_allocate_step(ctypes.byref(q), ctypes.byref(st), *tau, counters, ctypes.byref(out))
    return _allocation(out), list(counters)


@pytest.mark.parametrize("variant", sorted(HOLD_VARIANTS))
def test_reversal_hold_is_bit_exact(clib: ctypes.CDLL, variant: str) -> None:
    params, ff, mf = HOLD_VARIANTS[variant]
    q = quantize_params(params, ff, mf)
    qc = c_law.alloc_params_c(q)
    rng = np.random.default_rng([RNG_SEED, 70 + sorted(HOLD_VARIANTS).index(variant)])
    seen = {"held": 0, "expired": 0, "upper": 0, "restart": 0}
    bad = []
    state, cst = BranchState(), c_law.BranchStateC()
    for k, tau in enumerate(_hold_sequence(rng, 6000, params, ff, mf)):
        counters = [0, 0, 0]
        nxt, want = allocate_step_q(q, state, *tau, counters=counters)
        got = _c_step(clib, qc, cst, tau)
        if got != (want, counters) or BranchState(bool(cst.upper), cst.held_ticks) != nxt:
            bad.append((k, tau, state))
            cst.upper, cst.held_ticks = nxt.upper, nxt.held_ticks  # go on from Python's
        seen["held"] += nxt.held_ticks > state.held_ticks
        # the count reached the hold: the upper branch is allowed again
        seen["expired"] += 0 < q.reversal_hold_ticks == state.held_ticks and nxt.upper
        seen["upper"] += nxt.upper
        seen["restart"] += state.held_ticks > 0 and nxt.held_ticks == 0
        state = nxt
    assert bad[:5] == []
    if q.reversal_hold_ticks and params.heave_over_surge:
        assert min(seen.values()) > 0, seen  # every rule of the hold was exercised


def test_reversal_hold_from_any_state_and_command(clib: ctypes.CDLL) -> None:
    # every branch state (the count beyond the hold too) with commands anywhere in int32
    # and at the lower branch's end ± the tie LSBs
    params = AllocParams()
    q = quantize_params(params)
    qc = c_law.alloc_params_c(q)
    rng = np.random.default_rng([RNG_SEED, 80])
    taus = _commands(rng, 800, params, 23, 28)
    s_l = 2 * q.hc  # m = 0
    taus += [(s_l + d, w, 0) for d in (-2, -1, 0, 1, 2) for w in (q.fm * 3, -q.fm * 4)]
    taus += [(s_l + 5, -(q.fm * 3 + d * Q_TIE_LSB), 0) for d in range(-3, 4)]
    bad = []
    for tau in taus:
        states = [BranchState(False, n) for n in (0, 49, 50, 77)]
        for st in (*states, BranchState(True, 0), BranchState(True, 12)):
            counters = [0, 0, 0]
            nxt, want = allocate_step_q(q, st, *tau, counters=counters)
            cst = c_law.BranchStateC(st.upper, st.held_ticks)
            got = _c_step(clib, qc, cst, tau)
            if got != (want, counters) or BranchState(bool(cst.upper), cst.held_ticks) != nxt:
                bad.append((tau, st))
    assert bad[:5] == []


def test_atan_is_bit_exact(clib: ctypes.CDLL) -> None:
    fn = clib.tasr_atan_q31
    fn.restype, fn.argtypes = ctypes.c_int32, [ctypes.c_int32]
    rng = np.random.default_rng([RNG_SEED, 50])
    xs = rng.integers(INT32_MIN, INT32_MAX, size=5000, endpoint=True).tolist()
    xs += [INT32_MIN, INT32_MAX, 0, 1, -1]
    assert [x for x in xs if fn(x) != atan_q31(x)] == []


PWM_VARIANTS = {
    "default": PwmParams(),
    "closed-shells": PwmParams(
        shell_open=False, esc_deadband_us=0, hip_pose_rad=(0.1, -0.2, 0.3, -0.4)
    ),
    "asymmetric-esc": PwmParams(
        esc_min_us=1000,
        esc_neutral_us=1480,
        esc_max_us=2000,
        thrust_max_n=2.0,
        servo_us_per_half_turn=1800,
        ankle_limit_rad=0.4,
    ),
}


@pytest.mark.parametrize("variant", sorted(PWM_VARIANTS))
def test_pwm_frames_are_bit_exact(clib: ctypes.CDLL, variant: str) -> None:
    p = PWM_VARIANTS[variant]
    pc = c_law.pwm_params_c(p)
    rng = np.random.default_rng([RNG_SEED, 60 + sorted(PWM_VARIANTS).index(variant)])
    bad = []
    for k in range(1500):
        if k % 3:  # around the calibration's range
            F_q = [int(x) for x in rng.uniform(-1.2, 1.2, 4) * p.thrust_max_n * 2**23]
            g_q = [int(x) for x in rng.uniform(-1.0, 1.0, 4) * 2**22]
        else:  # anywhere in int32
            F_q = [int(x) for x in rng.integers(INT32_MIN, INT32_MAX, size=4, endpoint=True)]
            g_q = [int(x) for x in rng.integers(INT32_MIN, INT32_MAX, size=4, endpoint=True)]
        mode = PwmMode.FAILSAFE if k % 17 == 0 else PwmMode.RUN
        counters = [0, 0, 0]
        want = pwm_frame(F_q, g_q, mode, p, counters=counters)
        c_counters = (ctypes.c_uint32 * 3)()
        pulses = (ctypes.c_uint16 * 18)()
        clib.tasr_pwm_frame(
            ctypes.byref(pc), (ctypes.c_int32 * 4)(*F_q), (ctypes.c_int32 * 4)(*g_q),
            0 if mode is PwmMode.RUN else 1, c_counters, pulses,
        )  # fmt: skip
        if (tuple(pulses), list(c_counters)) != (want, counters):
            bad.append((F_q, g_q, mode))
    assert bad[:5] == []


def _spiral_inputs(k: int) -> tuple[Measurement, Reference]:
    """A spiral-like measurement and reference of tick k (the robot 2 cm beside the path)."""
    t = 0.02 * k
    th = math.pi * t / 15
    meas = Measurement(
        k * 20_000, 2.0 * math.sin(th) + 0.02, -2.0 * math.cos(th), -0.1 * t,
        math.remainder(th + 0.05, 2 * math.pi),
    )  # fmt: skip
    ref = Reference(
        k * 20_000, 2.0 * math.sin(th), -2.0 * math.cos(th), -0.1 * t, 0.0, 0.0, -0.1,
        0.0, 0.0, 0.0, th, 2 * math.pi / 15, math.pi / 15, -0.1, 0.0, 0.0, 0.0,
    )  # fmt: skip
    return meas, ref


def test_chain_tick_is_the_python_chain_step_by_step(clib: ctypes.CDLL) -> None:
    # tasr_chain_tick = control step, allocate_step_q, PWM frame, LESO with the achieved τ
    pq, q, pwm = params_q(ControllerParams()), quantize_params(), PwmParams()
    cp = c_law.ChainParams(c_law.law_params_c(pq), c_law.alloc_params_c(q), c_law.pwm_params_c(pwm))
    cs = c_law.ChainState()
    state, counters, branch = ControlStateQ(), [0] * 6, BranchState()
    out, alloc, pulses = c_law.ControlOut(), c_law.AllocationC(), (ctypes.c_uint16 * 18)()
    reduced = 0
    for k in range(400):
        meas, ref = _spiral_inputs(k)
        m, r = measurement_q(meas), reference_q(ref)
        state, o = control_step_q(pq, state, m, r)
        branch, a = allocate_step_q(
            q, branch, o.tau_u, o.tau_w, o.tau_r, counters=counters, index=0
        )
        frame = pwm_frame(a.F_q, a.gamma_q, PwmMode.RUN, pwm, counters=counters, index=3)
        state = observer_step_q(pq, state, (a.tau_u_q, a.tau_w_q, a.tau_r_q))
        reduced += a.sat_surge or a.sat_heave or a.sat_yaw
        clib.tasr_chain_tick(
            ctypes.byref(cp), ctypes.byref(cs), ctypes.byref(c_law.meas_c(m)),
            ctypes.byref(c_law.ref_c(r)), ctypes.byref(out), ctypes.byref(alloc), pulses,
        )  # fmt: skip
        assert c_law.out_from_c(out, o.sat) == o, k
        assert (_allocation(alloc), tuple(pulses)) == (a, frame), k
        assert c_law.state_from_c(cs.law) == state, k
        assert BranchState(bool(cs.branch.upper), cs.branch.held_ticks) == branch, k
        assert (list(cs.counters), cs.allocation_reduced_ticks) == (counters, reduced), k
    assert reduced > 0  # the start-up transient asks more than the jets give
