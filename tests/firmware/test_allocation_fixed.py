"""Fixed-point allocation: integer outputs, the LSB bound of achieved τ against B(γ)F of its
own outputs, exactness inside the feasible set, agreement with the float golden model,
saturation counters, input checking."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.errors import ParameterError, QFormatError
from firmware_py.stm32 import qformats
from firmware_py.stm32.allocation import (
    ATAN_MAX_ERROR_LSB,
    FORCE_FRAC_BITS,
    GAMMA_FRAC_BITS,
    N_SAT_COUNTERS,
    SAT_HEAVE,
    SAT_SURGE,
    SAT_YAW,
    AllocationQ,
    AllocParams,
    allocate,
    allocate_q,
    heave_capacity,
    quantize_params,
)
from firmware_py.stm32.qmath import INT32_MAX, from_q, new_sat_counters, to_q
from sim_plant.actuators import thrust_geometry

P = AllocParams()
Q = quantize_params(P)
FF, MF = Q.force_frac_bits, Q.moment_frac_bits
FM = P.thrust_max_n
L = P.lever_arm_m
LSB = 2.0**-FORCE_FRAC_BITS  # [N] internal force LSB
LSB_OUT = 2.0**-FF  # [N] τu, τw output LSB
LSB_R = 2.0**-MF  # [N·m] τr output LSB
# [N] a surge the fixed law may keep where the float model gives it up, at the heave
# capacity: tilting the four jets (at Fm) by Δγ gives 4 Fm Δγ of surge for 2 Fm Δγ² of
# heave, so a feasibility test that differs by δ of heave has room for sqrt(8 Fm δ) of
# surge; δ = 8 LSB, the inputs' and parameters' rounding (as in _tolerance)
SURGE_KEPT_MAX_N = math.sqrt(8 * FM * 8 * LSB)

# Derived bound of |B(γ̂)F̂ - τ_achieved| (docs/actuators.md, "fixed-point error"):
# F = round(|h| sqrt(1 + r²)): 1/2 LSB + hc (2^-31 + 2^-33) from the Q1.30 root;
# γ = atan(r) to Q9.22: ATAN_MAX_ERROR_LSB q31 LSB + 1/2 Q9.22 LSB; a jet's vector
# (F cos γ, F sin γ) is then off by ≤ dF + Fm·dγ, and v_i = round(r |h_i|) by 1/2 LSB more.
D_F = 0.5 * LSB + FM * math.cos(math.pi / 6) * (2.0**-31 + 2.0**-33)
D_GAMMA = ATAN_MAX_ERROR_LSB * 2.0**-31 + 0.5 * 2.0**-GAMMA_FRAC_BITS
JET = D_F + FM * D_GAMMA
BOUND_U = 4 * JET + 0.5 * LSB_OUT
BOUND_W = 4 * (JET + 0.5 * LSB) + 0.5 * LSB_OUT
BOUND_R = L * 4 * JET + 0.5 * LSB_R


def _achieved(a: AllocationQ) -> tuple[float, float, float]:
    return from_q(a.tau_u_q, FF), from_q(a.tau_w_q, FF), from_q(a.tau_r_q, MF)


def _run_q(tu: float, tw: float, tr: float) -> tuple[AllocationQ, tuple[int, int, int]]:
    raw = (to_q(tu, FF), to_q(tw, FF), to_q(tr, MF))
    return allocate_q(Q, *raw), raw


box = (
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(-4.0, 4.0, allow_nan=False),
    st.floats(-0.5, 0.5, allow_nan=False),
)


@settings(max_examples=400, deadline=None)
@given(*box)
def test_achieved_is_geometry_of_the_outputs_within_the_lsb_bound(
    tu: float, tw: float, tr: float
) -> None:
    a, _ = _run_q(tu, tw, tr)
    assert all(type(v) is int for v in (*a.F_q, *a.gamma_q, a.tau_u_q, a.tau_w_q, a.tau_r_q))
    F = [from_q(f, FORCE_FRAC_BITS) for f in a.F_q]
    g = [from_q(x, GAMMA_FRAC_BITS) for x in a.gamma_q]
    assert max(abs(f) for f in F) <= FM + LSB
    assert max(abs(x) for x in g) <= P.ankle_limit_rad + 2.0**-GAMMA_FRAC_BITS
    tau = thrust_geometry(F, g, L)
    got = _achieved(a)
    assert abs(tau[0] - got[0]) <= BOUND_U
    assert abs(tau[1] - got[1]) <= BOUND_W
    assert abs(tau[2] - got[2]) <= BOUND_R


def test_lsb_bound_is_tight_enough_to_mean_something() -> None:
    # On 3000 random commands the worst error must use a fair part of the bound (the
    # bound is derived, not padded), yet never exceed it.
    rng = np.random.default_rng(11)
    worst = np.zeros(3)
    for tu, tw, tr in rng.uniform([-4, -2.5, -0.5], [4, 2.5, 0.5], size=(3000, 3)):
        a, _ = _run_q(float(tu), float(tw), float(tr))
        F = [from_q(f, FORCE_FRAC_BITS) for f in a.F_q]
        g = [from_q(x, GAMMA_FRAC_BITS) for x in a.gamma_q]
        worst = np.maximum(worst, np.abs(np.subtract(thrust_geometry(F, g, L), _achieved(a))))
    bound = np.array([BOUND_U, BOUND_W, BOUND_R])
    assert np.all(worst <= bound)
    assert np.all(worst >= 0.2 * bound)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-3.7, 3.7, allow_nan=False),
    st.floats(0.0, 0.999, allow_nan=False),
    st.floats(-0.46, 0.46, allow_nan=False),
)
def test_feasible_commands_are_achieved_to_a_few_lsb(tu: float, frac: float, tr: float) -> None:
    cap = heave_capacity(tu, tr)
    if cap is None or cap < 1e-4:
        return
    tw = -frac * (cap - 1e-5)  # 10 µN (84 LSB) inside the capacity: no rounding clamp
    a, raw = _run_q(tu, tw, tr)
    assert not (a.sat_surge or a.sat_heave or a.sat_yaw)
    # τu: two halvings (±1/2 LSB each); τw: four rounded v_i (±1/2 LSB each);
    # τr: m = τr/l rounded (1/2 LSB), two halvings, then l·m rounded to Q3.28.
    assert abs(a.tau_u_q - raw[0]) <= 1
    assert abs(a.tau_w_q - raw[1]) <= 2
    assert abs(from_q(a.tau_r_q, MF) - from_q(raw[2], MF)) <= L * 1.5 * LSB + 0.5 * LSB_R


def _jets(F: list[float] | tuple[float, ...], g: list[float] | tuple[float, ...]) -> np.ndarray:
    return np.array([(f * math.cos(x), f * math.sin(x)) for f, x in zip(F, g, strict=True)])


def _tolerance(af_u: float, af_r: float) -> float:
    """Fixed vs float tolerance [N]. Base: a few LSB of parameter and input rounding.
    Near the thrust-circle corner (a pair's |A| → 2 Fm) the capacity sqrt(4Fm² - A²) has
    slope sqrt(Fm / δ), δ = 2 Fm - |A|: an input difference of K LSB grows by that."""
    m = af_r / L
    delta = 2 * FM - max(abs(m - af_u), abs(m + af_u)) / 2
    k = 8 * LSB
    return 2e-6 + min(k * math.sqrt(FM / max(delta, 1e-15)), math.sqrt(4 * FM * k))


def _matches(a: AllocationQ, tu: float, tw: float, tr: float) -> bool:
    f = allocate(tu, tw, tr)
    ach_f = (f.achieved.tau_u, f.achieved.tau_w, f.achieved.tau_r)
    tol = _tolerance(f.achieved.tau_u, f.achieved.tau_r)
    if np.max(np.abs(np.subtract(_achieved(a), ach_f))) > tol:
        return False
    F = [from_q(x, FORCE_FRAC_BITS) for x in a.F_q]
    g = [from_q(x, GAMMA_FRAC_BITS) for x in a.gamma_q]
    return bool(np.max(np.abs(_jets(F, g) - _jets(f.F, f.gamma))) <= 2 * tol)


@settings(max_examples=400, deadline=None)
@given(*box)
def test_fixed_agrees_with_the_float_golden_model(tu: float, tw: float, tr: float) -> None:
    a, raw = _run_q(tu, tw, tr)
    q_in = (from_q(raw[0], FF), from_q(raw[1], FF), from_q(raw[2], MF))
    if _matches(a, *q_in):
        return
    # Only allowed at a switch between capacity branches (the feasible set is not convex):
    # then the float model, a few LSB away, takes the same branch as the fixed one.
    steps = [k * LSB for k in (-8, -4, -2, -1, 1, 2, 4, 8)]
    near = [(q_in[0] + d, q_in[1], q_in[2]) for d in steps]
    near += [(q_in[0], q_in[1] + d, q_in[2]) for d in steps]
    near += [(q_in[0], q_in[1], q_in[2] + k * LSB_R) for k in (-8, -4, -2, -1, 1, 2, 4, 8)]
    if any(_matches(a, *x) for x in near):
        return
    # At the heave capacity with a small surge demand the fixed law may keep it where the
    # float model gives it up: its feasibility test sees the nozzle angles to their LSB
    # (τu = 1e-5 N, τw = 2 N, τr = 0.4375 N·m: 84 LSB kept; τu = 6.1e-5 N, τw = 1 N,
    # τr = 0.46875 N·m: 512 LSB kept, 6.1e-5 N). Heave and yaw agree.
    f = allocate(*q_in)
    _, fixed_w, fixed_r = _achieved(a)
    tol = _tolerance(f.achieved.tau_u, f.achieved.tau_r)
    kept = abs(from_q(a.tau_u_q, FF))
    assert f.sat_surge and not a.sat_surge and kept <= SURGE_KEPT_MAX_N, (q_in, a)
    assert abs(fixed_w - f.achieved.tau_w) <= tol and abs(fixed_r - f.achieved.tau_r) <= tol


def test_flags_match_the_float_model_away_from_boundaries() -> None:
    rng = np.random.default_rng(5)
    differ = 0
    for tu, tw, tr in rng.uniform([-4, -2.5, -0.5], [4, 2.5, 0.5], size=(2000, 3)):
        a, raw = _run_q(float(tu), float(tw), float(tr))
        f = allocate(from_q(raw[0], FF), from_q(raw[1], FF), from_q(raw[2], MF))
        differ += (a.sat_surge, a.sat_heave, a.sat_yaw) != (f.sat_surge, f.sat_heave, f.sat_yaw)
    assert differ <= 2  # a flag may differ only within LSBs of a capacity boundary


def test_counters_increment_per_saturated_signal() -> None:
    c = new_sat_counters(2 + N_SAT_COUNTERS)
    base = 2  # the app places the allocator's counters anywhere in its array
    allocate_q(Q, to_q(0.5, FF), to_q(-1.0, FF), to_q(0.1, MF), counters=c, index=base)
    assert c == [0] * 5  # feasible: nothing counted
    allocate_q(Q, to_q(1.0, FF), to_q(-1.5, FF), 0, counters=c, index=base)
    # surge given up, the 1.5 N of heave given (strict order): only surge is counted
    assert c[base + SAT_SURGE] == 1 and c[base + SAT_HEAVE] == 0 and c[base + SAT_YAW] == 0
    slack = quantize_params(AllocParams(heave_slack_n=0.05))
    allocate_q(slack, to_q(1.0, FF), to_q(-1.5, FF), 0, counters=c, index=base)
    # with a 0.05 N slack heave is 1.45 N, short of 1.5 N: both are counted
    assert c[base + SAT_SURGE] == 2 and c[base + SAT_HEAVE] == 1 and c[base + SAT_YAW] == 0
    allocate_q(Q, to_q(1.0, FF), to_q(-1.0, FF), to_q(0.49, MF), counters=c, index=base)
    assert [c[base + i] for i in (SAT_SURGE, SAT_HEAVE, SAT_YAW)] == [3, 2, 1]
    allocate_q(Q, to_q(3.0, FF), to_q(1.73, FF), 0, counters=c, index=base)  # H(3) = 1.732
    assert [c[base + i] for i in (SAT_SURGE, SAT_HEAVE, SAT_YAW)] == [3, 2, 1]
    assert c[:base] == [0, 0]
    with pytest.raises(QFormatError):
        allocate_q(Q, to_q(4.0, FF), 0, 0, counters=c, index=len(c) - 1)  # no room for 3


def test_extreme_int32_inputs_saturate_cleanly() -> None:
    for tu, tw, tr in [(INT32_MAX, -INT32_MAX - 1, INT32_MAX), (-INT32_MAX - 1, INT32_MAX, 0)]:
        a = allocate_q(Q, tu, tw, tr)
        assert max(abs(f) for f in a.F_q) <= Q.fm
        assert max(abs(g) for g in a.gamma_q) <= Q.gamma_max
        assert a.sat_surge or a.sat_yaw


@pytest.mark.parametrize("bad", [1.5, True, 2**31, -(2**31) - 1, None])
def test_non_int32_operands_are_programming_errors(bad: object) -> None:
    with pytest.raises(QFormatError, match="tau_w_q"):
        allocate_q(Q, 0, bad, 0)  # type: ignore[arg-type]


def test_formats_follow_the_control_law_and_can_be_changed() -> None:
    assert (FF, MF) == (qformats.FORCE_FRAC, qformats.MOMENT_FRAC)
    q20 = quantize_params(P, force_frac_bits=20, moment_frac_bits=24)
    a = allocate_q(q20, to_q(1.0, 20), to_q(-0.5, 20), to_q(0.05, 24))
    assert from_q(a.tau_u_q, 20) == pytest.approx(1.0, abs=2e-6)
    assert from_q(a.tau_w_q, 20) == pytest.approx(-0.5, abs=4e-6)
    assert from_q(a.tau_r_q, 24) == pytest.approx(0.05, abs=1e-6)
    for bad in (15, 31, 23.0):
        with pytest.raises(ParameterError, match="force_frac_bits"):
            quantize_params(P, force_frac_bits=bad)  # type: ignore[arg-type]


def test_surge_first_alternative_in_fixed_point() -> None:
    q = quantize_params(AllocParams(heave_over_surge=False))
    c = new_sat_counters(N_SAT_COUNTERS)
    a = allocate_q(q, to_q(1.0, FF), to_q(-1.5, FF), 0, counters=c)
    f = allocate(1.0, -1.5, 0.0, AllocParams(heave_over_surge=False))
    assert a.tau_u_q == to_q(1.0, FF) and not a.sat_surge and a.sat_heave
    assert from_q(a.tau_w_q, FF) == pytest.approx(f.achieved.tau_w, abs=4 * LSB)
    assert c == [0, 1, 0]
