"""The in-process binding of the fixed-point control law (the HAL edge; ideal actuators).

The only place where floats meet the integer firmware:

* :func:`params_q` turns the float :class:`ControllerParams` into the integer constants of
  :class:`~firmware_py.stm32.control_q.LawParamsQ` (what a C build embeds as
  ``static const``), choosing each accumulator's guard bits;
* :func:`measurement_q` and :func:`reference_q` convert one tick's inputs as the link
  decoders do: every value arrives as an IEEE float32 (MAVLink floats; the decoder's
  float32 scaling of CAN signals) and becomes ``lroundf(value · 2^f)``, clamped and
  counted (:attr:`Sat.INPUT`);
* :func:`output_from_q` converts the integer outputs back to a float
  :class:`ControlOutput` for recording, unwrapping the modular arc length;
* :class:`FixedControlLaw` runs one integer tick per call as a
  :class:`~firmware_py.tick.TickFirmware`.

:func:`state_q`, :func:`state_from_q`, :func:`measurement_from_q` and
:func:`reference_from_q` convert the rest of the state and records for comparisons with
the float golden model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from firmware_py.errors import ParameterError
from firmware_py.reference.controller import ControllerState, ControlOutput
from firmware_py.reference.leso import LesoState
from firmware_py.reference.params import ControllerParams, LesoChannel, TdParams
from firmware_py.reference.td import TdState
from firmware_py.signals import Measurement, Reference, Wrench
from firmware_py.stm32.control_q import (
    ControlOutputQ,
    ControlStateQ,
    LawParamsQ,
    Lin,
    MeasurementQ,
    ReferenceQ,
    control_step_q,
    observer_step_q,
)
from firmware_py.stm32.leso_q import LesoParamsQ, LesoStateQ
from firmware_py.stm32.qformats import (
    ACC_LIMIT,
    ANGLE_FRAC,
    CONST_MAX,
    DOT_FRAC,
    FORCE_FRAC,
    GUARD_MAX,
    GUARD_MIN,
    INNOV_FRAC,
    MOMENT_FRAC,
    POS_FRAC,
    SAT_NAMES,
    TRIG_FRAC,
    VEL_FRAC,
    Sat,
)
from firmware_py.stm32.qmath import INT32_MAX, INT32_MIN, count_event, wrap32
from firmware_py.stm32.td_q import TdParamsQ, TdStateQ
from firmware_py.tick import TickResult

# --------------------------------------------------------------------------------------
# Parameters → integer constants
# --------------------------------------------------------------------------------------


def round_q(value: Fraction | float, frac: int) -> int:
    """round(value · 2^frac) half away from zero, exactly (C ``lround`` on the real value).

    ``frac`` may exceed 31 (small constants) or be any int ≥ 0; no range check.
    """
    x = Fraction(value) * (1 << frac) if frac >= 0 else Fraction(value) / (1 << -frac)
    n = abs(x.numerator)
    d = x.denominator
    r = (2 * n + d) // (2 * d)  # floor(|x| + 1/2)
    return r if x >= 0 else -r


@dataclass(frozen=True, slots=True)
class ConstantEntry:
    """One integer constant of the law: where it is used, its exact value and encoding."""

    equation: str  # e.g. "Eq. 46a tau_u"
    term: str  # e.g. "k6/a3"
    value: Fraction  # the exact real value (from the float parameters)
    raw: int  # the int32 stored
    frac: int  # its fraction bits

    @property
    def rel_error(self) -> float:
        """|raw/2^frac − value| / |value| (0 for a zero constant)."""
        if self.value == 0:
            return 0.0
        return float(abs(Fraction(self.raw, 1 << self.frac) - self.value) / abs(self.value))

    @property
    def abs_error(self) -> float:
        """|raw/2^frac − value|."""
        return float(abs(Fraction(self.raw, 1 << self.frac) - self.value))


class _Builder:
    """Builds the integer constants and records each one (for docs, manifest, bounds)."""

    def __init__(self) -> None:
        self.entries: list[ConstantEntry] = []

    def const(self, equation: str, term: str, value: Fraction, frac: int) -> int:
        raw = round_q(value, frac)
        if abs(raw) > CONST_MAX:
            raise ParameterError(
                f"{equation}: {term}",
                float(value),
                f"|value| < 2^{31 - frac} in Q{31 - frac}.{frac}",
            )
        self.entries.append(ConstantEntry(equation, term, value, raw, frac))
        return raw

    def lin(
        self,
        equation: str,
        out_frac: int,
        terms: list[tuple[str, Fraction, int]],
        base: bool,
    ) -> Lin:
        """Constants of one accumulator with the largest guard G that fits.

        Term i (a constant times a Q(fᵢ) signal) is stored with out_frac + G − fᵢ ≥ 0
        fraction bits; G is the largest in [GUARD_MIN, GUARD_MAX] for which every
        constant is an int32 and ``2^31·2^G·[base] + Σ |cᵢ|·2^31 < 2^63`` (no int64
        overflow for any int32 operands).
        """
        for g in range(GUARD_MAX, GUARD_MIN - 1, -1):
            fracs = [out_frac + g - xf for _, _, xf in terms]
            if min(fracs) < 0:
                continue
            raws = [round_q(v, f) for (_, v, _), f in zip(terms, fracs, strict=True)]
            if max(abs(r) for r in raws) > CONST_MAX:
                continue
            bound = ((1 << 31) << g if base else 0) + sum(abs(r) << 31 for r in raws)
            if bound >= ACC_LIMIT:
                continue
            for (name, v, _), raw, f in zip(terms, raws, fracs, strict=True):
                self.entries.append(ConstantEntry(equation, name, v, raw, f))
            return Lin(g, tuple(raws))
        worst = max(terms, key=lambda t: abs(t[1]))
        raise ParameterError(
            f"{equation}: {worst[0]}",
            float(worst[1]),
            f"a value for which the accumulator keeps ≥ {GUARD_MIN} guard bits "
            "(every constant an int32, no int64 overflow)",
        )


def _F(x: float) -> Fraction:
    return Fraction(x)


def _leso(
    b: _Builder,
    name: str,
    ch: LesoChannel,
    *,
    y_frac: int,
    tau_frac: int,
    modular: bool,
    wrap: bool,
    sat_index: int,
) -> LesoParamsQ:
    T = _F(ch.T)
    w0 = _F(ch.omega0)
    beta1, beta2, beta3 = 3 * w0, 3 * w0 * w0, w0 * w0 * w0  # Eq. 44, Gao's tuning
    l1 = b.lin(
        f"Eq. 44 {name} z1", y_frac, [("T", T, VEL_FRAC), ("-T b1", -T * beta1, INNOV_FRAC)], True
    )
    l2 = b.lin(
        f"Eq. 44 {name} z2",
        VEL_FRAC,
        [("T", T, DOT_FRAC), ("-T b2", -T * beta2, INNOV_FRAC), ("T b", T * _F(ch.b), tau_frac)],
        True,
    )
    l3 = b.lin(f"Eq. 44 {name} z3", DOT_FRAC, [("-T b3", -T * beta3, INNOV_FRAC)], True)
    return LesoParamsQ(
        y_frac=y_frac,
        tau_frac=tau_frac,
        modular=modular,
        wrap=wrap,
        g1=l1.g,
        t1=l1.c[0],
        nb1=l1.c[1],
        g2=l2.g,
        t2=l2.c[0],
        nb2=l2.c[1],
        tb=l2.c[2],
        g3=l3.g,
        nb3=l3.c[0],
        sat_index=sat_index,
    )


def _td(b: _Builder, name: str, tp: TdParams, sat_index: int) -> TdParamsQ:
    R, h0, h = _F(tp.R), _F(tp.h0), _F(tp.h)
    eq = f"Eq. 38 TD {name}"
    if not h0 < 1 or not h < 1:
        raise ParameterError(f"TD {name} h0, h", (tp.h0, tp.h), "h0 < 1 s and h < 1 s (Q0.31)")
    if not R < 4096:
        raise ParameterError(f"TD {name} R", tp.R, "R < 4096 (8R in Q15.16)")
    inv = 1 / h0
    inv_frac = 31
    while round_q(inv, inv_frac) > CONST_MAX:
        inv_frac -= 1
    if inv_frac < 8:
        raise ParameterError(f"TD {name} h0", tp.h0, "h0 > 2^-23 s (1/h0 in int32)")
    d_q = b.const(eq, "d = R h0", R * h0, DOT_FRAC)
    return TdParamsQ(
        h_q=b.const(eq, "h", h, 31),
        h0_q=b.const(eq, "h0", h0, 31),
        inv_h0_q=b.const(eq, "1/h0", inv, inv_frac),
        inv_h0_frac=inv_frac,
        d_q=d_q,
        d_sq=d_q * d_q,
        d0_q=b.const(eq, "d0 = h0 d", h0 * R * h0, VEL_FRAC),
        r8_q=b.const(eq, "8R", 8 * R, 16),
        r_q=b.const(eq, "R", R, DOT_FRAC),
        steps=tp.steps_per_tick,
        sat_index=sat_index,
    )


def _build(p: ControllerParams) -> tuple[LawParamsQ, list[ConstantEntry]]:
    b = _Builder()
    g, m = p.gains, p.model
    k1, k2, k3, k4, k5, k6, k7, k8 = (_F(getattr(g, f"k{i}")) for i in range(1, 9))
    a1, a2, a3 = _F(m.a1), _F(m.a2), _F(m.a3)
    b1, b2, b3 = _F(m.b1), _F(m.b2), _F(m.b3)
    c1, c2, c3 = _F(m.c1), _F(m.c2), _F(m.c3)
    inv_T = 1 / _F(p.T)
    V, D, P, TR = VEL_FRAC, DOT_FRAC, POS_FRAC, TRIG_FRAC

    def tau(
        eq: str,
        out: int,
        first: tuple[str, Fraction, int],
        gain: tuple[str, Fraction],
        *,
        b_: Fraction,
        damp: tuple[Fraction, Fraction] | None,
    ) -> Lin:
        # Eq. 46 / 34 divided by the input gain b_: multiplications by reciprocals.
        name, k = gain
        if damp is None:  # LESO: − z2, − z3
            v_term = (f"-{name}/b", -k / b_, V)
            f_term = ("-1/b", -1 / b_, D)
        else:  # BSC: −(k + lin) v − quad v|v|
            lin_c, quad_c = damp
            v_term = (f"-({name}+lin)/b", -(k + lin_c) / b_, V)
            f_term = ("-quad/b", -quad_c / b_, D)
        return b.lin(
            eq, out, [first, ("1/b", 1 / b_, D), (f"{name}/b", k / b_, V), v_term, f_term], False
        )

    pos_u = ("1/a3", 1 / a3, P)
    pos_r = ("1/(k3 b3)", 1 / (k3 * b3), TR)
    pos_w = ("1/c3", 1 / c3, P)
    law = LawParamsQ(
        kind=p.kind,
        leso_u=_leso(
            b,
            "surge",
            p.leso_u,
            y_frac=P,
            tau_frac=FORCE_FRAC,
            modular=True,
            wrap=False,
            sat_index=Sat.LESO_U_E,
        ),
        leso_r=_leso(
            b,
            "yaw",
            p.leso_r,
            y_frac=ANGLE_FRAC,
            tau_frac=MOMENT_FRAC,
            modular=False,
            wrap=True,
            sat_index=Sat.LESO_R_E,
        ),
        leso_w=_leso(
            b,
            "heave",
            p.leso_w,
            y_frac=P,
            tau_frac=FORCE_FRAC,
            modular=False,
            wrap=False,
            sat_index=Sat.LESO_W_E,
        ),
        td_u=_td(b, "u_d", p.td_u, Sat.TD_U_V1),
        td_r=_td(b, "r_d", p.td_r, Sat.TD_R_V1),
        r_d=b.lin("Eq. 24b r_d", V, [("2 k3", 2 * k3, V), ("k4", k4, TR)], True),
        x_bar=b.lin("Eq. 17 x_bar", P, [("-k1", -k1, P)], True),
        u_d=b.lin("Eq. 24a u_d", V, [("-k1", -k1, V), ("-k1", -k1, V), ("k2", k2, P)], True),
        w_d=b.lin("Eq. 24c w_d", V, [("k5", k5, P)], True),
        w_d_dot=b.lin("w_d_dot", D, [("k5", k5, V), ("-k5", -k5, V)], True),
        diff=b.lin("backward difference", D, [("1/T", inv_T, V), ("-1/T", -inv_T, V)], False),
        r_d_dot=b.lin(
            "Eq. 26 r_d_dot",
            D,
            [("2 k3", 2 * k3, D), ("2 k3", 2 * k3, D), ("-k3", -k3, D), ("k4/2", k4 / 2, V)],
            True,
        ),
        tau_u=tau("Eq. 46a tau_u", FORCE_FRAC, pos_u, ("k6", k6), b_=a3, damp=None),
        tau_r=tau("Eq. 46b tau_r", MOMENT_FRAC, pos_r, ("k7", k7), b_=b3, damp=None),
        tau_w=tau("Eq. 46c tau_w", FORCE_FRAC, pos_w, ("k8", k8), b_=c3, damp=None),
        bsc_u=tau("Eq. 34a tau_u", FORCE_FRAC, pos_u, ("k6", k6), b_=a3, damp=(a1, a2)),
        bsc_r=tau("Eq. 34b tau_r", MOMENT_FRAC, pos_r, ("k7", k7), b_=b3, damp=(b1, b2)),
        bsc_w=tau("Eq. 34c tau_w", FORCE_FRAC, pos_w, ("k8", k8), b_=c3, damp=(c1, c2)),
        tau_u_max=b.const("bounds", "tau_u_max", _F(p.bounds.tau_u_max), FORCE_FRAC),
        tau_w_max=b.const("bounds", "tau_w_max", _F(p.bounds.tau_w_max), FORCE_FRAC),
        tau_r_max=b.const("bounds", "tau_r_max", _F(p.bounds.tau_r_max), MOMENT_FRAC),
    )
    return law, b.entries


def params_q(p: ControllerParams | None = None) -> LawParamsQ:
    """The integer constants of the law for these (float) parameters.

    Raises :class:`ParameterError` naming the constant when a parameter cannot be
    represented (e.g. a TD h0 ≥ 1 s, or a gain so large that an accumulator would lose its
    guard bits).
    """
    return _build(p if p is not None else ControllerParams())[0]


def constants_table(p: ControllerParams | None = None) -> list[ConstantEntry]:
    """Every integer constant with its equation, exact value, raw int32 and format."""
    return _build(p if p is not None else ControllerParams())[1]


# --------------------------------------------------------------------------------------
# Inputs and outputs at the HAL edge
# --------------------------------------------------------------------------------------


def f32(value: float) -> float:
    """The IEEE float32 nearest to ``value`` (what a MAVLink float field carries)."""
    return float(np.float32(value))


def edge_q(value: float, frac: int, counters: list[int] | None = None) -> int:
    """A decoder's conversion: ``lroundf(f32(value) · 2^frac)``, clamped to int32.

    A value outside the format (or NaN, which becomes 0) increments
    ``counters[Sat.INPUT]`` when ``counters`` is given.
    """
    v = f32(value)
    if math.isnan(v):
        if counters is not None:
            count_event(counters, Sat.INPUT)
        return 0
    scaled = v * (1 << frac)  # exact in float64: a float32 times a power of two
    if scaled >= 2147483647.5 or scaled < -2147483648.5:
        if counters is not None:
            count_event(counters, Sat.INPUT)
        return INT32_MAX if scaled > 0 else INT32_MIN
    r = math.floor(abs(scaled) + 0.5)  # exact: |scaled| < 2^31 has a 24-bit mantissa
    return r if scaled >= 0 else -r


def measurement_q(m: Measurement, counters: list[int] | None = None) -> MeasurementQ:
    """One tick's measurements in the firmware's formats (see :func:`edge_q`)."""
    return MeasurementQ(
        t_us=m.t_us,
        x=edge_q(m.x, POS_FRAC, counters),
        y=edge_q(m.y, POS_FRAC, counters),
        z=edge_q(m.z, POS_FRAC, counters),
        yaw=edge_q(m.yaw, ANGLE_FRAC, counters),
        u=edge_q(m.u_true, VEL_FRAC, counters),
        r=edge_q(m.r_true, VEL_FRAC, counters),
        w=edge_q(m.w_true, VEL_FRAC, counters),
    )


def reference_q(r: Reference, counters: list[int] | None = None) -> ReferenceQ:
    """One reference sample in the firmware's formats (see :func:`edge_q`).

    u_ref, w_ref and the derivatives are taken from the record as the planner computed
    them (the golden model does the same).
    """
    return ReferenceQ(
        t_us=r.t_us,
        x=edge_q(r.x, POS_FRAC, counters),
        y=edge_q(r.y, POS_FRAC, counters),
        z=edge_q(r.z, POS_FRAC, counters),
        theta=edge_q(r.theta, ANGLE_FRAC, counters),
        u=edge_q(r.u, VEL_FRAC, counters),
        r=edge_q(r.r, VEL_FRAC, counters),
        w=edge_q(r.w, VEL_FRAC, counters),
        u_dot=edge_q(r.u_dot, DOT_FRAC, counters),
        r_dot=edge_q(r.r_dot, DOT_FRAC, counters),
        w_dot=edge_q(r.w_dot, DOT_FRAC, counters),
    )


def _fq(q: int, frac: int) -> float:
    return q / (1 << frac)


def measurement_from_q(m: MeasurementQ) -> Measurement:
    """The real values an integer measurement stands for."""
    return Measurement(
        m.t_us,
        _fq(m.x, POS_FRAC),
        _fq(m.y, POS_FRAC),
        _fq(m.z, POS_FRAC),
        _fq(m.yaw, ANGLE_FRAC),
        _fq(m.u, VEL_FRAC),
        _fq(m.r, VEL_FRAC),
        _fq(m.w, VEL_FRAC),
    )


def reference_from_q(r: ReferenceQ) -> Reference:
    """The real values of an integer reference; vx..az (unused by the law) are 0."""
    return Reference(
        t_us=r.t_us,
        x=_fq(r.x, POS_FRAC),
        y=_fq(r.y, POS_FRAC),
        z=_fq(r.z, POS_FRAC),
        vx=0.0,
        vy=0.0,
        vz=0.0,
        ax=0.0,
        ay=0.0,
        az=0.0,
        theta=_fq(r.theta, ANGLE_FRAC),
        u=_fq(r.u, VEL_FRAC),
        r=_fq(r.r, VEL_FRAC),
        w=_fq(r.w, VEL_FRAC),
        u_dot=_fq(r.u_dot, DOT_FRAC),
        r_dot=_fq(r.r_dot, DOT_FRAC),
        w_dot=_fq(r.w_dot, DOT_FRAC),
    )


def unwrap_mod32(raw: int, near: int) -> int:
    """The integer ≡ ``raw`` (mod 2^32) nearest to ``near`` (modular arc length → line)."""
    return near + wrap32(raw - near)


def output_from_q(o: ControlOutputQ, s_line: int) -> ControlOutput:
    """Real values of one tick's outputs; ``s_line`` is the arc length o.s unwrapped (Q23).

    z1u is reported on the same line as s: s + wrap(z1u − s).
    """
    P, A, V, D = POS_FRAC, ANGLE_FRAC, VEL_FRAC, DOT_FRAC
    return ControlOutput(
        t_us=o.t_us,
        tau_u=_fq(o.tau_u, FORCE_FRAC),
        tau_w=_fq(o.tau_w, FORCE_FRAC),
        tau_r=_fq(o.tau_r, MOMENT_FRAC),
        tau_u_cmd=_fq(o.tau_u_cmd, FORCE_FRAC),
        tau_w_cmd=_fq(o.tau_w_cmd, FORCE_FRAC),
        tau_r_cmd=_fq(o.tau_r_cmd, MOMENT_FRAC),
        x_e=_fq(o.x_e, P),
        y_e=_fq(o.y_e, P),
        z_e=_fq(o.z_e, P),
        theta_e=_fq(o.theta_e, A),
        x_bar=_fq(o.x_bar, P),
        u_d=_fq(o.u_d, V),
        r_d=_fq(o.r_d, V),
        w_d=_fq(o.w_d, V),
        u_d_dot=_fq(o.u_d_dot, D),
        r_d_dot=_fq(o.r_d_dot, D),
        w_d_dot=_fq(o.w_d_dot, D),
        td_u_v1=_fq(o.td_u_v1, V),
        td_r_v1=_fq(o.td_r_v1, V),
        z1u=_fq(unwrap_mod32(o.z1u, s_line), P),
        z2u=_fq(o.z2u, V),
        z3u=_fq(o.z3u, D),
        z1r=_fq(o.z1r, A),
        z2r=_fq(o.z2r, V),
        z3r=_fq(o.z3r, D),
        z1w=_fq(o.z1w, P),
        z2w=_fq(o.z2w, V),
        z3w=_fq(o.z3w, D),
        theta=_fq(o.theta, A),
        s=_fq(s_line, P),
    )


def wrench_from_q(tau_u: int, tau_w: int, tau_r: int) -> Wrench:
    """τ in SI units from Q8.23, Q8.23, Q3.28."""
    return Wrench(_fq(tau_u, FORCE_FRAC), _fq(tau_w, FORCE_FRAC), _fq(tau_r, MOMENT_FRAC))


# --------------------------------------------------------------------------------------
# State conversions (comparisons with the golden model)
# --------------------------------------------------------------------------------------


def _q(value: float, frac: int) -> int:
    r = round_q(value, frac)
    return min(max(r, INT32_MIN), INT32_MAX)


def state_q(s: ControllerState, sat: tuple[int, ...] | None = None) -> ControlStateQ:
    """The fixed-point state nearest to a float state (arc length and z1u modular)."""
    P, A, V, D = POS_FRAC, ANGLE_FRAC, VEL_FRAC, DOT_FRAC

    def leso(ls: LesoState, z1_frac: int, modular: bool) -> LesoStateQ:
        z1 = wrap32(round_q(ls.z1, z1_frac)) if modular else _q(ls.z1, z1_frac)
        return LesoStateQ(z1, _q(ls.z2, V), _q(ls.z3, D))

    def td(ts: TdState) -> TdStateQ:
        return TdStateQ(_q(ts.v1, V), _q(ts.v2, D))

    base = ControlStateQ()
    return ControlStateQ(
        started=s.started,
        yaw_raw_prev=_q(s.yaw_raw_prev, A),
        theta=_q(s.theta, A),
        s=wrap32(round_q(s.s, P)),
        x_prev=_q(s.x_prev, P),
        y_prev=_q(s.y_prev, P),
        z=_q(s.z, P),
        leso_u=leso(s.leso_u, P, True),
        leso_r=leso(s.leso_r, A, False),
        leso_w=leso(s.leso_w, P, False),
        td_u=td(s.td_u),
        td_r=td(s.td_r),
        u_d_prev=_q(s.u_d_prev, V),
        r_d_prev=_q(s.r_d_prev, V),
        sat=base.sat if sat is None else sat,
    )


def state_from_q(s: ControlStateQ, s_near: float = 0.0) -> ControllerState:
    """The float state an integer state stands for; the modular s is unwrapped near s_near."""
    P, A, V, D = POS_FRAC, ANGLE_FRAC, VEL_FRAC, DOT_FRAC
    line = unwrap_mod32(s.s, round_q(s_near, P))

    def td(t: TdStateQ) -> TdState:
        return TdState(_fq(t.v1, V), _fq(t.v2, D))

    return ControllerState(
        started=s.started,
        yaw_raw_prev=_fq(s.yaw_raw_prev, A),
        theta=_fq(s.theta, A),
        s=_fq(line, P),
        x_prev=_fq(s.x_prev, P),
        y_prev=_fq(s.y_prev, P),
        z=_fq(s.z, P),
        leso_u=LesoState(
            _fq(unwrap_mod32(s.leso_u.z1, line), P), _fq(s.leso_u.z2, V), _fq(s.leso_u.z3, D)
        ),
        leso_r=LesoState(_fq(s.leso_r.z1, A), _fq(s.leso_r.z2, V), _fq(s.leso_r.z3, D)),
        leso_w=LesoState(_fq(s.leso_w.z1, P), _fq(s.leso_w.z2, V), _fq(s.leso_w.z3, D)),
        td_u=td(s.td_u),
        td_r=td(s.td_r),
        u_d_prev=_fq(s.u_d_prev, V),
        r_d_prev=_fq(s.r_d_prev, V),
    )


# --------------------------------------------------------------------------------------
# The firmware
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TickTrace:
    """One tick's integer inputs and outputs (what the golden vectors export)."""

    meas: MeasurementQ
    ref: ReferenceQ
    out: ControlOutputQ
    state: ControlStateQ  # after the tick (LESO updated)


class FixedControlLaw:
    """The fixed-point control law (TDs-LESO-BSC, LESO-BSC or BSC) with ideal actuators.

    Per tick: convert the inputs at the HAL edge, run :func:`control_step_q`, apply the
    saturated τ, run :func:`observer_step_q`, convert the outputs for recording. With
    ``trace=True`` every tick's integers are kept in :attr:`trace`.
    """

    def __init__(self, params: ControllerParams | None = None, *, trace: bool = False) -> None:
        self.params = params if params is not None else ControllerParams()
        self.params_q = params_q(self.params)
        self.state = ControlStateQ()
        self._s_line = 0  # [Q23] arc length unwrapped (Python int: telemetry only)
        self.trace: list[TickTrace] | None = [] if trace else None

    def tick(self, meas: Measurement, ref: Reference) -> TickResult:
        """One 20 ms tick: control step, LESO update with the saturated τ (SPEC §7)."""
        state = self.state
        cnt = list(state.sat)
        mq = measurement_q(meas, cnt)
        rq = reference_q(ref, cnt)
        if cnt[Sat.INPUT] != state.sat[Sat.INPUT]:
            state = _with_sat(state, tuple(cnt))
        pq = self.params_q
        started = state.started
        state, out = control_step_q(pq, state, mq, rq)
        state = observer_step_q(pq, state, (out.tau_u, out.tau_w, out.tau_r))
        self.state = state
        self._s_line = unwrap_mod32(out.s, self._s_line) if started else out.s
        if self.trace is not None:
            self.trace.append(TickTrace(mq, rq, out, state))
        return TickResult(
            control=output_from_q(out, self._s_line),
            applied=wrench_from_q(out.tau_u, out.tau_w, out.tau_r),
        )

    @property
    def saturations(self) -> dict[str, int]:
        """The sticky saturation counters by name (telemetry)."""
        return dict(zip(SAT_NAMES, self.state.sat, strict=True))


def _with_sat(s: ControlStateQ, sat: tuple[int, ...]) -> ControlStateQ:
    return ControlStateQ(
        started=s.started,
        yaw_raw_prev=s.yaw_raw_prev,
        theta=s.theta,
        s=s.s,
        x_prev=s.x_prev,
        y_prev=s.y_prev,
        z=s.z,
        leso_u=s.leso_u,
        leso_r=s.leso_r,
        leso_w=s.leso_w,
        td_u=s.td_u,
        td_r=s.td_r,
        u_d_prev=s.u_d_prev,
        r_d_prev=s.r_d_prev,
        sat=sat,
    )
