"""The control tick of the STM32F4 firmware in fixed point (SPEC §3-7).

The integer twin of :mod:`firmware_py.reference.controller`: the same equations in the
same order, on int32 signals in the Q formats of :mod:`firmware_py.stm32.qformats`.

1. :func:`control_step_q`: yaw unwrap, arc length (Eq. 45), body errors (Eq. 15), outer
   loop r_d → TD_r → u_d → TD_u, w_d (Eq. 24), inner loop (Eq. 46, or Eq. 34 for BSC)
   with the LESO estimates z(k), output saturation.
2. :func:`observer_step_q`: the LESO update z(k+1) with the τ actually applied.

Every equation is one int64 accumulator (:class:`Lin`): ``base · 2^G + Σ cᵢ·xᵢ``, rounded
once and clamped (counted) into its int32 format. A constant cᵢ multiplying a Q(fₓ) signal
in an equation whose result is Q(f_out) is stored with f_out + G − fₓ fraction bits, so
divisions by a3, b3, c3 and k3 are multiplications by reciprocals folded into the
constants (1/a3, k6/a3, 1/(k3 b3), ...). Products of two signals are exact int64 and are
rounded into an int32 intermediate where one factor is a sine, cosine or tanh (|·| ≤ 1:
they cannot overflow) or clamped with a count where they can.

Pure functions on explicit state; the sticky saturation counters travel in the state
(``sat``) as a tuple. No float anywhere: the HAL edge (:mod:`firmware_py.stm32.binding`)
converts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from firmware_py.reference.params import ControllerKind
from firmware_py.stm32.leso_q import LesoParamsQ, LesoStateQ, leso_init_q, leso_step_q
from firmware_py.stm32.qformats import (
    ANGLE_FRAC,
    DOT_FRAC,
    HALF_ANGLE_FRAC,
    MID_ANGLE_FRAC,
    N_SAT,
    ONE_MINUS_FRAC,
    ONE_Q30,
    POS_FRAC,
    TRIG_FRAC,
    VEL_FRAC,
    Sat,
)
from firmware_py.stm32.qmath import (
    INT32_MAX,
    INT32_MIN,
    q_mac,
    q_mul,
    rshift_round,
    sat_clamp,
    sat_round32,
    sin_cos_rad_q,
    tanh_q,
    wrap32,
    wrap_pi_q,
)
from firmware_py.stm32.td_q import TdParamsQ, TdStateQ, td_init_q, td_step_q

TDS_LESO_BSC = ControllerKind.TDS_LESO_BSC
LESO_BSC = ControllerKind.LESO_BSC
BSC = ControllerKind.BSC

_SH_POS_TRIG = TRIG_FRAC  # Q23 · Q31 → Q23
_SH_VEL_POS_TO_VEL = POS_FRAC  # Q26 · Q23 = Q49 → Q26
_SH_DOT_POS_TO_VEL = DOT_FRAC + POS_FRAC - VEL_FRAC  # Q21 · Q23 = Q44 → Q26: 18
_SH_DOT_POS_TO_DOT = POS_FRAC  # Q21 · Q23 = Q44 → Q21
_SH_VEL_TRIG_TO_49 = VEL_FRAC + TRIG_FRAC - VEL_FRAC - POS_FRAC  # Q57 → Q49: 8
_SH_VEL_VEL_TO_DOT = VEL_FRAC + VEL_FRAC - DOT_FRAC  # Q26 · Q26 = Q52 → Q21: 31
_SH_TH2_TO_Q30 = TRIG_FRAC + TRIG_FRAC - ONE_MINUS_FRAC  # tanh² Q62 → Q30: 32


@dataclass(frozen=True, slots=True)
class Lin:
    """Constants of one accumulator: ``out = clamp(round((base·2^g + Σ cᵢ xᵢ) / 2^g))``.

    The order of ``c`` is the order of the terms documented at each use.
    """

    g: int  # guard bits G: the accumulator holds the result in Q(f_out + G)
    c: tuple[int, ...]  # int32 constants, cᵢ with f_out + G − f(xᵢ) fraction bits


@dataclass(frozen=True, slots=True)
class LawParamsQ:
    """Every integer constant of the control law (the C firmware's ``static const``)."""

    kind: ControllerKind
    leso_u: LesoParamsQ  # surge, ω0 = 35: modular z1 (arc length)
    leso_r: LesoParamsQ  # yaw, ω0 = 24: wrapped innovation
    leso_w: LesoParamsQ  # heave, ω0 = 30
    td_u: TdParamsQ  # TD of u_d: R0 = 10, h0 = 0.08
    td_r: TdParamsQ  # TD of r_d: R1 = 10, h1 = 0.06
    r_d: Lin  # Eq. 24b → Q26; base r_ref; c = (2k3 · [c_h u_ref y_e Q26], k4 · [s_h Q31])
    x_bar: Lin  # Eq. 17 → Q23; base x_e; c = (−k1 · [tanh(r_d) y_e Q23],)
    u_d: Lin  # Eq. 24a → Q26; base u_ref cos θe; c = (−k1 · [(1−th²) ṙ_d y_e Q26],
    #           −k1 · [th (−r_d x_e + u_ref sin θe) Q26], k2 · [x̄ Q23])
    w_d: Lin  # Eq. 24c → Q26; base w_ref; c = (k5 · [z_e Q23],)
    w_d_dot: Lin  # → Q21; base ẇ_ref; c = (k5 · [w_ref Q26], −k5 · [w Q26])
    diff: Lin  # backward difference → Q21; no base; c = (1/T · [Δ Q26],)
    r_d_dot: Lin  # Eq. 26 → Q21; base ṙ_ref; c = (2k3 · [c_h ẏ_e u_ref Q21],
    #               2k3 · [c_h y_e u̇_ref Q21], −k3 · [s_h u_ref θ̇_e y_e Q21],
    #               k4/2 · [c_h θ̇_e Q26])
    tau_u: Lin  # Eq. 46a → Q23; c = (1/a3 [x̄ Q23], 1/a3 [u̇_d Q21], k6/a3 [u_d Q26],
    #             −k6/a3 [z2u Q26], −1/a3 [z3u Q21])
    tau_r: Lin  # Eq. 46b → Q28; c = (1/(k3 b3) [s_h Q31], 1/b3 [ṙ_d Q21],
    #             k7/b3 [r_d Q26], −k7/b3 [z2r Q26], −1/b3 [z3r Q21])
    tau_w: Lin  # Eq. 46c → Q23; c = (1/c3 [z_e Q23], 1/c3 [ẇ_d Q21], k8/c3 [w_d Q26],
    #             −k8/c3 [z2w Q26], −1/c3 [z3w Q21])
    bsc_u: Lin  # Eq. 34a → Q23; c = (1/a3 [x̄], 1/a3 [u̇_d], k6/a3 [u_d],
    #             −(k6 + a1)/a3 [u Q26], −a2/a3 [u|u| Q21])
    bsc_r: Lin  # Eq. 34b → Q28; c = (1/(k3 b3) [s_h], 1/b3 [ṙ_d], k7/b3 [r_d],
    #             −(k7 + b1)/b3 [r Q26], −b2/b3 [r|r| Q21])
    bsc_w: Lin  # Eq. 34c → Q23; c = (1/c3 [z_e], 1/c3 [ẇ_d], k8/c3 [w_d],
    #             −(k8 + c1)/c3 [w Q26], −c2/c3 [w|w| Q21])
    tau_u_max: int  # [N] actuator bound in Q8.23
    tau_w_max: int  # [N] in Q8.23
    tau_r_max: int  # [N·m] in Q3.28


@dataclass(frozen=True, slots=True)
class MeasurementQ:
    """One tick's measurements as the HAL delivers them."""

    t_us: int  # [µs]
    x: int  # [m] Q8.23 position fix
    y: int  # [m] Q8.23
    z: int  # [m] Q8.23 pressure-sensor z (z up)
    yaw: int  # [rad] Q9.22 IMU yaw in (−π, π]
    u: int = 0  # [m/s] Q5.26 measured velocities (DVL u, w; IMU r): BSC baseline only
    r: int = 0  # [rad/s] Q5.26
    w: int = 0  # [m/s] Q5.26
    # [ticks] surge, yaw, heave: missed ticks before this sample (Measurement.gaps)
    gaps: tuple[int, int, int] = (0, 0, 0)


@dataclass(frozen=True, slots=True)
class ReferenceQ:
    """One reference sample in the firmware's formats."""

    t_us: int  # [µs]
    x: int  # [m] Q8.23
    y: int  # [m] Q8.23
    z: int  # [m] Q8.23
    theta: int  # [rad] Q9.22, continuous
    u: int  # [m/s] Q5.26 u_ref
    r: int  # [rad/s] Q5.26 r_ref
    w: int  # [m/s] Q5.26 w_ref
    u_dot: int  # [m/s²] Q10.21
    r_dot: int  # [rad/s²] Q10.21
    w_dot: int  # [m/s²] Q10.21


def _zero_counters() -> tuple[int, ...]:
    return tuple(0 for _ in range(N_SAT))


@dataclass(frozen=True, slots=True)
class ControlStateQ:
    """The firmware's static state between ticks (mirrors the float ControllerState)."""

    started: bool = False
    yaw_raw_prev: int = 0  # [rad] Q9.22 last IMU reading
    theta: int = 0  # [rad] Q9.22 continuous yaw
    s: int = 0  # [m] Q8.23 arc length, MODULAR (wraps every 512 m)
    x_prev: int = 0  # [m] Q8.23 last position fix
    y_prev: int = 0  # [m] Q8.23
    z: int = 0  # [m] Q8.23 last depth-sensor z
    leso_u: LesoStateQ = field(default_factory=LesoStateQ)
    leso_r: LesoStateQ = field(default_factory=LesoStateQ)
    leso_w: LesoStateQ = field(default_factory=LesoStateQ)
    td_u: TdStateQ = field(default_factory=TdStateQ)
    td_r: TdStateQ = field(default_factory=TdStateQ)
    u_d_prev: int = 0  # [m/s] Q5.26 for backward differences
    r_d_prev: int = 0  # [rad/s] Q5.26
    sat: tuple[int, ...] = field(default_factory=_zero_counters)  # sticky counters (Sat)


@dataclass(frozen=True, slots=True)
class ControlOutputQ:
    """One tick's command and internals, in Q formats (fields as the float ControlOutput)."""

    t_us: int
    tau_u: int  # [N] Q8.23 saturated command
    tau_w: int  # [N] Q8.23
    tau_r: int  # [N·m] Q3.28
    tau_u_cmd: int  # [N] Q8.23 before the actuator bound
    tau_w_cmd: int  # [N] Q8.23
    tau_r_cmd: int  # [N·m] Q3.28
    x_e: int  # [m] Q8.23
    y_e: int  # [m] Q8.23
    z_e: int  # [m] Q8.23
    theta_e: int  # [rad] Q9.22
    x_bar: int  # [m] Q8.23
    u_d: int  # [m/s] Q5.26
    r_d: int  # [rad/s] Q5.26
    w_d: int  # [m/s] Q5.26
    u_d_dot: int  # [m/s²] Q10.21
    r_d_dot: int  # [rad/s²] Q10.21
    w_d_dot: int  # [m/s²] Q10.21
    td_u_v1: int  # [m/s] Q5.26
    td_r_v1: int  # [rad/s] Q5.26
    z1u: int  # [m] Q8.23, modular
    z2u: int  # [m/s] Q5.26
    z3u: int  # [m/s²] Q10.21
    z1r: int  # [rad] Q9.22
    z2r: int  # [rad/s] Q5.26
    z3r: int  # [rad/s²] Q10.21
    z1w: int  # [m] Q8.23
    z2w: int  # [m/s] Q5.26
    z3w: int  # [m/s²] Q10.21
    theta: int  # [rad] Q9.22 continuous yaw
    s: int  # [m] Q8.23 arc length, modular
    sat: tuple[int, ...]  # saturation counters after this tick (index: Sat)


# int64 accumulator → int32: rounded shift, counted clamp (C: ``__SSAT`` + count)
_sat_round = sat_round32


def _sat(x: int, counters: list[int], index: int) -> int:
    """Exact int64 value (a difference of two int32) → int32 with a counted clamp."""
    return sat_clamp(x, INT32_MIN, INT32_MAX, counters, index)


def _measure(s: ControlStateQ, m: MeasurementQ, cnt: list[int]) -> tuple[int, int]:
    """Continuous yaw (Q9.22) and modular arc length (Q8.23) after this measurement."""
    if not s.started:
        return m.yaw, 0
    d = wrap_pi_q(m.yaw - s.yaw_raw_prev, ANGLE_FRAC)  # |Δyaw| < π per tick
    theta = _sat(s.theta + d, cnt, Sat.THETA)
    # θ̄ = yaw_prev + d/2 ≡ (θ + θ_prev)/2 mod 2π: 2θ̄ in Q9.22 is θ̄ in Q8.23, wrapped.
    sm, cm = sin_cos_rad_q(wrap_pi_q((s.yaw_raw_prev << 1) + d, MID_ANGLE_FRAC), MID_ANGLE_FRAC)
    dx = _sat(m.x - s.x_prev, cnt, Sat.ARC)
    dy = _sat(m.y - s.y_prev, cnt, Sat.ARC)
    ds = _sat_round(q_mac(q_mac(0, cm, dx), sm, dy), _SH_POS_TRIG, cnt, Sat.ARC)  # Eq. 45
    return theta, wrap32(s.s + ds)  # s: modulo 2^32 LSB = 512 m by design


def control_step_q(
    p: LawParamsQ, s: ControlStateQ, m: MeasurementQ, ref: ReferenceQ
) -> tuple[ControlStateQ, ControlOutputQ]:
    """Compute tick k's command from the measurement and reference (LESO not updated)."""
    cnt = list(s.sat)
    theta, arc = _measure(s, m, cnt)
    if s.started:
        lu, lr, lw = s.leso_u, s.leso_r, s.leso_w
    else:
        lu, lr, lw = leso_init_q(arc), leso_init_q(theta), leso_init_q(m.z)

    # Eq. 15 with the corrected 4×4 T(θ); the IMU yaw ≡ θ (mod 2π) carries the trig.
    st, ct = sin_cos_rad_q(m.yaw, ANGLE_FRAC)
    dx = _sat(ref.x - m.x, cnt, Sat.X_E)
    dy = _sat(ref.y - m.y, cnt, Sat.X_E)
    x_e = _sat_round(q_mac(q_mac(0, ct, dx), st, dy), _SH_POS_TRIG, cnt, Sat.X_E)
    y_e = _sat_round(q_mac(0, ct, dy) - q_mac(0, st, dx), _SH_POS_TRIG, cnt, Sat.Y_E)
    z_e = _sat(ref.z - m.z, cnt, Sat.Z_E)
    theta_e = wrap_pi_q(ref.theta - theta, ANGLE_FRAC)  # short way round, (−π, π]
    s_h, c_h = sin_cos_rad_q(theta_e, HALF_ANGLE_FRAC)  # sin, cos of θ_e/2
    s_e, c_e = sin_cos_rad_q(theta_e, ANGLE_FRAC)

    # Eq. 24b: r_d = r_ref + 2 k3 cos(θe/2) u_ref y_e + k4 sin(θe/2)
    L = p.r_d
    cuy = _sat_round(q_mac(0, q_mul(c_h, ref.u, TRIG_FRAC), y_e), _SH_VEL_POS_TO_VEL, cnt, Sat.R_D)
    acc = q_mac(q_mac(ref.r << L.g, L.c[0], cuy), L.c[1], s_h)
    r_d = _sat_round(acc, L.g, cnt, Sat.R_D)

    kind = p.kind
    if kind is TDS_LESO_BSC:
        td_r = td_step_q(p.td_r, s.td_r if s.started else td_init_q(r_d), r_d, cnt)
        r_d_dot = td_r.v2  # ṙ_d estimated by the TD (Eq. 37)
    elif kind is LESO_BSC:
        td_r = s.td_r
        r_d_dot = 0  # Eq. 26 below, once ẏ_e is known
    else:  # BSC: backward difference over one control period
        td_r = s.td_r
        r_d_dot = _diff(p, r_d, s.r_d_prev, cnt, Sat.R_D_DOT) if s.started else 0

    th = tanh_q(r_d, VEL_FRAC)
    # Eq. 17: x̄ = x_e − k1 tanh(r_d) y_e
    L = p.x_bar
    x_bar = _sat_round(q_mac(x_e << L.g, L.c[0], q_mul(th, y_e, TRIG_FRAC)), L.g, cnt, Sat.X_BAR)

    # ẏ_e = −r_d x_e + u_ref sin θe (Eq. 16/27, r = r_d), Q49 → Q26
    acc = rshift_round(q_mac(0, ref.u, s_e), _SH_VEL_TRIG_TO_49) - q_mac(0, r_d, x_e)
    y_e_dot = _sat_round(acc, _SH_VEL_POS_TO_VEL, cnt, Sat.U_D)
    if kind is LESO_BSC:
        r_d_dot = _r_d_dot_eq26(p, ref, cnt, y_e=y_e, r_d=r_d, y_e_dot=y_e_dot, s_h=s_h, c_h=c_h)

    # Eq. 24a: u_d = u_ref cos θe − k1 (1 − th²) ṙ_d y_e − k1 th ẏ_e + k2 x̄
    L = p.u_d
    one_m_th2 = ONE_Q30 - q_mul(th, th, _SH_TH2_TO_Q30)  # Q1.30 in [0, 1]
    t1 = q_mul(one_m_th2, r_d_dot, ONE_MINUS_FRAC)  # Q21, |·| ≤ |ṙ_d|
    t1 = _sat_round(q_mac(0, t1, y_e), _SH_DOT_POS_TO_VEL, cnt, Sat.U_D)
    acc = q_mul(ref.u, c_e, TRIG_FRAC) << L.g
    acc = q_mac(q_mac(q_mac(acc, L.c[0], t1), L.c[1], q_mul(th, y_e_dot, TRIG_FRAC)), L.c[2], x_bar)
    u_d = _sat_round(acc, L.g, cnt, Sat.U_D)

    if kind is TDS_LESO_BSC:
        td_u = td_step_q(p.td_u, s.td_u if s.started else td_init_q(u_d), u_d, cnt)
        u_d_dot = td_u.v2
    else:
        td_u = s.td_u
        u_d_dot = _diff(p, u_d, s.u_d_prev, cnt, Sat.U_D_DOT) if s.started else 0

    # Eq. 24c: w_d = w_ref + k5 z_e
    L = p.w_d
    w_d = _sat_round(q_mac(ref.w << L.g, L.c[0], z_e), L.g, cnt, Sat.W_D)
    # ẇ_d = ẇ_ref + k5 (w_ref − w): true w for BSC, the LESO's z2w otherwise (SPEC §5)
    w = m.w if kind is BSC else lw.z2
    L = p.w_d_dot
    acc = q_mac(q_mac(ref.w_dot << L.g, L.c[0], ref.w), L.c[1], w)
    w_d_dot = _sat_round(acc, L.g, cnt, Sat.W_D_DOT)

    if kind is BSC:  # Eq. 34 with true velocities and the nominal model
        tu = _tau(p.bsc_u, (x_bar, u_d_dot, u_d, m.u, _abs_sq(m.u)), cnt, Sat.TAU_U_CMD)
        tr = _tau(p.bsc_r, (s_h, r_d_dot, r_d, m.r, _abs_sq(m.r)), cnt, Sat.TAU_R_CMD)
        tw = _tau(p.bsc_w, (z_e, w_d_dot, w_d, m.w, _abs_sq(m.w)), cnt, Sat.TAU_W_CMD)
    else:  # Eq. 46 with the LESO's velocities z2 and disturbances z3
        tu = _tau(p.tau_u, (x_bar, u_d_dot, u_d, lu.z2, lu.z3), cnt, Sat.TAU_U_CMD)
        tr = _tau(p.tau_r, (s_h, r_d_dot, r_d, lr.z2, lr.z3), cnt, Sat.TAU_R_CMD)
        tw = _tau(p.tau_w, (z_e, w_d_dot, w_d, lw.z2, lw.z3), cnt, Sat.TAU_W_CMD)

    # output saturation to the actuator bounds (paper Sec. 4), counted per channel
    tau_u = sat_clamp(tu, -p.tau_u_max, p.tau_u_max, cnt, Sat.TAU_U)
    tau_w = sat_clamp(tw, -p.tau_w_max, p.tau_w_max, cnt, Sat.TAU_W)
    tau_r = sat_clamp(tr, -p.tau_r_max, p.tau_r_max, cnt, Sat.TAU_R)
    sat = tuple(cnt)
    out = ControlOutputQ(
        t_us=m.t_us,
        tau_u=tau_u,
        tau_w=tau_w,
        tau_r=tau_r,
        tau_u_cmd=tu,
        tau_w_cmd=tw,
        tau_r_cmd=tr,
        x_e=x_e,
        y_e=y_e,
        z_e=z_e,
        theta_e=theta_e,
        x_bar=x_bar,
        u_d=u_d,
        r_d=r_d,
        w_d=w_d,
        u_d_dot=u_d_dot,
        r_d_dot=r_d_dot,
        w_d_dot=w_d_dot,
        td_u_v1=td_u.v1,
        td_r_v1=td_r.v1,
        z1u=lu.z1,
        z2u=lu.z2,
        z3u=lu.z3,
        z1r=lr.z1,
        z2r=lr.z2,
        z3r=lr.z3,
        z1w=lw.z1,
        z2w=lw.z2,
        z3w=lw.z3,
        theta=theta,
        s=arc,
        sat=sat,
    )
    state = ControlStateQ(
        started=True,
        yaw_raw_prev=m.yaw,
        theta=theta,
        s=arc,
        x_prev=m.x,
        y_prev=m.y,
        z=m.z,
        leso_u=lu,
        leso_r=lr,
        leso_w=lw,
        td_u=td_u,
        td_r=td_r,
        u_d_prev=u_d,
        r_d_prev=r_d,
        sat=sat,
    )
    return state, out


def _diff(p: LawParamsQ, now: int, prev: int, cnt: list[int], index: int) -> int:
    """Backward difference (now − prev)/T: Q26 → Q21 with the constant 1/T."""
    L = p.diff
    return _sat_round(q_mac(q_mac(0, L.c[0], now), -L.c[0], prev), L.g, cnt, index)


def _abs_sq(v: int) -> int:
    """v|v| for a Q5.26 velocity, in Q10.21 (|v| < 32 so v² < 1024: never clamps)."""
    return q_mul(v, -v if v < 0 else v, _SH_VEL_VEL_TO_DOT)


def _tau(L: Lin, x: tuple[int, int, int, int, int], cnt: list[int], index: int) -> int:
    """Eq. 46 (or 34) of one channel, reciprocals of a3/b3/c3 folded into ``L.c``.

    ``x`` in order: position-like error (x̄, sin(θe/2) or z_e), derivative of the desired
    velocity, desired velocity, velocity (z2 or the true one), disturbance term (z3, or
    v|v| for the baseline's quadratic damping).
    """
    c = L.c
    acc = q_mac(q_mac(0, c[0], x[0]), c[1], x[1])
    acc = q_mac(q_mac(q_mac(acc, c[2], x[2]), c[3], x[3]), c[4], x[4])
    return _sat_round(acc, L.g, cnt, index)


def _r_d_dot_eq26(
    p: LawParamsQ,
    ref: ReferenceQ,
    cnt: list[int],
    *,
    y_e: int,
    r_d: int,
    y_e_dot: int,
    s_h: int,
    c_h: int,
) -> int:
    """Eq. 26 with Eqs. 27-28 (LESO-BSC, no TD): the analytic ṙ_d assuming r = r_d.

    θ̇_e = r_ref − r_d (Eq. 28 with r_d expanded); ẏ_e as in Eq. 24a.
    """
    i = Sat.R_D_DOT
    theta_e_dot = _sat(ref.r - r_d, cnt, i)  # [Q26]
    t0 = q_mul(q_mul(c_h, y_e_dot, TRIG_FRAC), ref.u, _SH_VEL_VEL_TO_DOT)  # |·| < 1024
    t1 = _sat_round(q_mac(0, q_mul(c_h, y_e, TRIG_FRAC), ref.u_dot), _SH_DOT_POS_TO_DOT, cnt, i)
    t2 = q_mul(q_mul(s_h, ref.u, TRIG_FRAC), theta_e_dot, _SH_VEL_VEL_TO_DOT)  # |·| < 1024
    t2 = _sat_round(q_mac(0, t2, y_e), _SH_DOT_POS_TO_DOT, cnt, i)
    t3 = q_mul(c_h, theta_e_dot, TRIG_FRAC)  # [Q26]
    L = p.r_d_dot
    acc = q_mac(
        q_mac(q_mac(q_mac(ref.r_dot << L.g, L.c[0], t0), L.c[1], t1), L.c[2], t2), L.c[3], t3
    )
    return _sat_round(acc, L.g, cnt, i)


def observer_step_q(
    p: LawParamsQ,
    s: ControlStateQ,
    applied: tuple[int, int, int],
    gaps: tuple[int, int, int] = (0, 0, 0),
) -> ControlStateQ:
    """Eq. 44 for the three channels with this tick's measurements and the applied τ.

    ``applied`` = (τu [Q8.23], τw [Q8.23], τr [Q3.28]): the saturated command, or the
    achieved τ after allocation; ``gaps``: the ticks each channel (surge, yaw, heave)
    missed before this sample (:attr:`MeasurementQ.gaps`). The baseline BSC has no
    observer.
    """
    if p.kind is BSC:
        return s
    cnt = list(s.sat)
    tau_u, tau_w, tau_r = applied
    gap_u, gap_r, gap_w = gaps
    lu = leso_step_q(p.leso_u, s.leso_u, s.s, tau_u, cnt, gap=gap_u)
    lr = leso_step_q(p.leso_r, s.leso_r, s.theta, tau_r, cnt, gap=gap_r)
    lw = leso_step_q(p.leso_w, s.leso_w, s.z, tau_w, cnt, gap=gap_w)
    return ControlStateQ(
        started=s.started,
        yaw_raw_prev=s.yaw_raw_prev,
        theta=s.theta,
        s=s.s,
        x_prev=s.x_prev,
        y_prev=s.y_prev,
        z=s.z,
        leso_u=lu,
        leso_r=lr,
        leso_w=lw,
        td_u=s.td_u,
        td_r=s.td_r,
        u_d_prev=s.u_d_prev,
        r_d_prev=s.r_d_prev,
        sat=tuple(cnt),
    )


def tick_q(
    p: LawParamsQ, s: ControlStateQ, m: MeasurementQ, ref: ReferenceQ
) -> tuple[ControlStateQ, ControlOutputQ]:
    """One whole tick with ideal actuators: control step, then the LESO with the saturated τ."""
    state, out = control_step_q(p, s, m, ref)
    return observer_step_q(p, state, (out.tau_u, out.tau_w, out.tau_r), m.gaps), out
