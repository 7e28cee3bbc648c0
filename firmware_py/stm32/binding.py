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

import functools
import math
import struct
from dataclasses import dataclass
from fractions import Fraction

from firmware_py.errors import ParameterError
from firmware_py.reference.controller import ControllerState, ControlOutput
from firmware_py.reference.leso import LesoState, gap_gains_exact
from firmware_py.reference.params import ControllerKind, ControllerParams, LesoChannel, TdParams
from firmware_py.reference.td import TdState, fhan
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
from firmware_py.stm32.qmath import INT32_MAX, INT32_MIN, TANH_MAX_ERROR_LSB, count_event, wrap32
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
    # each accumulator with its output format and the index of its −Tβ constant
    gap_nb = _gap_constants(name, ch, (l1, y_frac, 1), (l2, VEL_FRAC, 1), (l3, DOT_FRAC, 0))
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
        gap_nb=gap_nb,
    )


def _gap_constants(
    name: str, ch: LesoChannel, *accumulators: tuple[Lin, int, int]
) -> tuple[int, ...]:
    """−K1, −K2, −K3 of gaps 1..GAP_MAX in the formats of nb1, nb2, nb3 (the guards the
    regular constants chose), each checked as they are: an int32, no int64 overflow."""
    out: list[int] = []
    for n, gains in enumerate(gap_gains_exact(ch.omega0, ch.T), 1):
        for i, (k, (lin, out_frac, nb_index)) in enumerate(zip(gains, accumulators, strict=True)):
            frac = out_frac + lin.g - INNOV_FRAC
            raw = round_q(-k, frac)
            others = sum(abs(c) for j, c in enumerate(lin.c) if j != nb_index)
            bound = ((1 << 31) << lin.g) + ((others + abs(raw)) << 31)
            if abs(raw) > CONST_MAX or bound >= ACC_LIMIT:
                raise ParameterError(
                    f"Eq. 44 {name} gap {n}: K{i + 1}",
                    float(k),
                    "a gain that fits the accumulator of the regular one (int32, no int64 "
                    "overflow)",
                )
            out.append(raw)
    return tuple(out)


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
    return _params_q(p if p is not None else ControllerParams())


@functools.lru_cache(maxsize=16)
def _params_q(p: ControllerParams) -> LawParamsQ:
    # built once per tuning (frozen parameters, immutable constants): every law of a run,
    # and of a campaign worker's runs, shares them, as the C firmware's flash constants
    return _build(p)[0]


def constants_table(p: ControllerParams | None = None) -> list[ConstantEntry]:
    """Every integer constant with its equation, exact value, raw int32 and format."""
    return _build(p if p is not None else ControllerParams())[1]


# --------------------------------------------------------------------------------------
# Inputs and outputs at the HAL edge
# --------------------------------------------------------------------------------------


_F32 = struct.Struct("<f")


def f32(value: float) -> float:
    """The IEEE float32 nearest to ``value`` (what a MAVLink float field carries).

    Round to nearest even, as the C cast ``(float)value``; beyond the float32 range ±inf.
    """
    try:
        out: float = _F32.unpack(_F32.pack(value))[0]
    except OverflowError:
        return math.copysign(math.inf, value)
    return out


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


def _edges(
    values: tuple[float, ...],
    layout: tuple[struct.Struct, tuple[int, ...]],
    counters: list[int] | None,
) -> list[int]:
    """:func:`edge_q` of each value with its format's scale (``layout``: the float32 struct
    of the values, and 2^frac of each), all rounded to float32 in one struct call."""
    f32s, scales = layout
    try:
        fs = f32s.unpack(f32s.pack(*values))
    except OverflowError:  # beyond the float32 range: edge_q says ±inf, one by one
        return [
            edge_q(v, s.bit_length() - 1, counters) for v, s in zip(values, scales, strict=True)
        ]
    out = []
    isnan = math.isnan
    for v, scale in zip(fs, scales, strict=True):
        if isnan(v):
            if counters is not None:
                count_event(counters, Sat.INPUT)
            out.append(0)
            continue
        scaled = v * scale  # exact in float64: a float32 times a power of two
        if scaled >= 2147483647.5 or scaled < -2147483648.5:
            if counters is not None:
                count_event(counters, Sat.INPUT)
            out.append(INT32_MAX if scaled > 0 else INT32_MIN)
            continue
        r = math.floor(abs(scaled) + 0.5)  # exact: |scaled| < 2^31 has a 24-bit mantissa
        out.append(r if scaled >= 0 else -r)
    return out


_MEAS_EDGE = (
    struct.Struct("<7f"),
    tuple(1 << f for f in (POS_FRAC, POS_FRAC, POS_FRAC, ANGLE_FRAC, VEL_FRAC, VEL_FRAC, VEL_FRAC)),
)
_REF_EDGE = (
    struct.Struct("<10f"),
    tuple(
        1 << f
        for f in (
            POS_FRAC, POS_FRAC, POS_FRAC, ANGLE_FRAC, VEL_FRAC, VEL_FRAC, VEL_FRAC,
            DOT_FRAC, DOT_FRAC, DOT_FRAC,
        )
    ),
)  # fmt: skip


def measurement_q(m: Measurement, counters: list[int] | None = None) -> MeasurementQ:
    """One tick's measurements in the firmware's formats (see :func:`edge_q`)."""
    x, y, z, yaw, u, r, w = _edges((m.x, m.y, m.z, m.yaw, m.u, m.r, m.w), _MEAS_EDGE, counters)
    return MeasurementQ(t_us=m.t_us, x=x, y=y, z=z, yaw=yaw, u=u, r=r, w=w, gaps=m.gaps)


def reference_q(r: Reference, counters: list[int] | None = None) -> ReferenceQ:
    """One reference sample in the firmware's formats (see :func:`edge_q`).

    u_ref, w_ref and the derivatives are taken from the record as the planner computed
    them (the golden model does the same).
    """
    x, y, z, theta, u, rr, w, u_dot, r_dot, w_dot = _edges(
        (r.x, r.y, r.z, r.theta, r.u, r.r, r.w, r.u_dot, r.r_dot, r.w_dot), _REF_EDGE, counters
    )
    return ReferenceQ(
        t_us=r.t_us, x=x, y=y, z=z, theta=theta, u=u, r=rr, w=w,
        u_dot=u_dot, r_dot=r_dot, w_dot=w_dot,
    )  # fmt: skip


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
    # q / 2^frac (as _fq), the powers of two taken once
    P, A, V, D = _ONE[POS_FRAC], _ONE[ANGLE_FRAC], _ONE[VEL_FRAC], _ONE[DOT_FRAC]
    F, M = _ONE[FORCE_FRAC], _ONE[MOMENT_FRAC]
    return ControlOutput(
        t_us=o.t_us,
        tau_u=o.tau_u / F,
        tau_w=o.tau_w / F,
        tau_r=o.tau_r / M,
        tau_u_cmd=o.tau_u_cmd / F,
        tau_w_cmd=o.tau_w_cmd / F,
        tau_r_cmd=o.tau_r_cmd / M,
        x_e=o.x_e / P,
        y_e=o.y_e / P,
        z_e=o.z_e / P,
        theta_e=o.theta_e / A,
        x_bar=o.x_bar / P,
        u_d=o.u_d / V,
        r_d=o.r_d / V,
        w_d=o.w_d / V,
        u_d_dot=o.u_d_dot / D,
        r_d_dot=o.r_d_dot / D,
        w_d_dot=o.w_d_dot / D,
        td_u_v1=o.td_u_v1 / V,
        td_r_v1=o.td_r_v1 / V,
        z1u=(s_line + wrap32(o.z1u - s_line)) / P,  # unwrap_mod32(o.z1u, s_line)
        z2u=o.z2u / V,
        z3u=o.z3u / D,
        z1r=o.z1r / A,
        z2r=o.z2r / V,
        z3r=o.z3r / D,
        z1w=o.z1w / P,
        z2w=o.z2w / V,
        z3w=o.z3w / D,
        theta=o.theta / A,
        s=s_line / P,
    )


_ONE = {f: 1 << f for f in range(32)}  # 2^frac of each Q format, as the int _fq divides by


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
        """One 20 ms tick: control step, actuation, LESO update with the applied τ (SPEC §7)."""
        state = self.state
        cnt = list(state.sat)
        mq = measurement_q(meas, cnt)
        rq = reference_q(ref, cnt)
        if cnt[Sat.INPUT] != state.sat[Sat.INPUT]:
            state = _with_sat(state, tuple(cnt))
        pq = self.params_q
        started = state.started
        state, out = control_step_q(pq, state, mq, rq)
        applied, pulses = self.actuate(out)
        state = observer_step_q(pq, state, applied, mq.gaps)
        self.state = state
        self._s_line = unwrap_mod32(out.s, self._s_line) if started else out.s
        if self.trace is not None:
            self.trace.append(TickTrace(mq, rq, out, state))
        return TickResult(
            control=output_from_q(out, self._s_line),
            applied=wrench_from_q(*applied),
            pulses_us=pulses,
        )

    def actuate(self, out: ControlOutputQ) -> tuple[tuple[int, int, int], tuple[int, ...] | None]:
        """The τ applied this tick (fed to the LESO) and the PWM pulses, if any.

        Ideal actuators: the saturated command itself, no PWM. The full chain
        (:class:`~firmware_py.stm32.chain.FixedControlChain`) allocates and maps to PWM.
        """
        return (out.tau_u, out.tau_w, out.tau_r), None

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


# --------------------------------------------------------------------------------------
# Derived error bounds against the float golden model (docs/fixed_point.md)
# --------------------------------------------------------------------------------------

SIN_COS_ERROR = 8 * 2.0**-31  # [-] |sin_cos_rad_q − sin, cos| for |θ| ≤ π (≤ 6.7 LSB)
FLOAT_SLACK = 1e-12  # [unit] the float64 model's own rounding, far below any LSB here


@dataclass(frozen=True, slots=True)
class Err:
    """A value of the float model and a bound on |fixed − float| for it."""

    v: float  # the exact (float model) value
    e: float  # bound on the fixed-point error

    @property
    def mag(self) -> float:
        """Bound on the magnitude of the fixed-point value: |v| + e."""
        return abs(self.v) + self.e


def _exact(v: float) -> Err:
    return Err(v, 0.0)


def _mul(a: Err, b: Err, lsb: float) -> Err:
    """Product rounded to ``lsb`` (0: exact): |a|δb + |b|δa + δaδb + lsb/2."""
    return Err(a.v * b.v, abs(a.v) * b.e + abs(b.v) * a.e + a.e * b.e + 0.5 * lsb)


_LSB_P = 2.0**-POS_FRAC
_LSB_A = 2.0**-ANGLE_FRAC
_LSB_V = 2.0**-VEL_FRAC
_LSB_D = 2.0**-DOT_FRAC
_LSB_F = 2.0**-FORCE_FRAC
_LSB_M = 2.0**-MOMENT_FRAC


def _wrap(a: float) -> float:
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


class ErrorModel:
    """Bounds on |fixed − float| of one tick, from the Q formats of the law.

    Every rounding adds half an LSB of its result; a constant c stored as ĉ adds
    |x|·|ĉ − c| to a term c·x; a product adds |a|δb + |b|δa + δaδb; sin/cos add
    :data:`SIN_COS_ERROR`, tanh ``TANH_MAX_ERROR_LSB`` (both 1-Lipschitz); fhan its
    arithmetic bound (:meth:`fhan_arith`) plus its Lipschitz constants 1/h0² (x1) and
    2/h0 (x2); clamps are 1-Lipschitz. Valid while no int32 format clamps (the
    saturation counters stay 0) and away from θ_e = ±π, where the law is discontinuous.
    """

    def __init__(self, p: ControllerParams | None = None) -> None:
        self.p = p if p is not None else ControllerParams()
        self.q = params_q(self.p)
        self.const: dict[str, list[ConstantEntry]] = {}
        for entry in constants_table(self.p):
            self.const.setdefault(entry.equation, []).append(entry)

    # --- building blocks ---------------------------------------------------------

    def _lin(self, equation: str, base: Err | None, xs: list[Err], lsb: float) -> Err:
        """One accumulator: exact int64 sum of constant × signal, rounded once."""
        entries = self.const[equation]
        v = 0.0 if base is None else base.v
        e = 0.5 * lsb + (0.0 if base is None else base.e)
        for entry, x in zip(entries, xs, strict=True):
            c = float(entry.value)
            v += c * x.v
            e += abs(c) * x.e + x.mag * entry.abs_error
        return Err(v, e)

    def _td_const(self, name: str) -> dict[str, ConstantEntry]:
        return {c.term: c for c in self.const[f"Eq. 38 TD {name}"]}

    def fhan_arith(self, name: str, ax1: float, ax2: float) -> float:
        """Bound on |fhan_q − fhan| at the same inputs, |x1| ≤ ax1, |x2| ≤ ax2 (TD ``name``).

        y = x1 + h0 x2 carries ε_y = LSB_V/2 + |x2| δh0. Inner branch: a = x2 + y/h0 adds
        LSB_D/2 + |y| δ(1/h0) + ε_y/h0. Outer branch: the root of d² + 8R|y| ≥ 9d² moves
        by ≤ δ(inside)/(3d), plus < 1 LSB for the floor; halving adds LSB_D/2. The branch
        thresholds d0 and d are rounded: near them the two formulas (which agree at the
        threshold) differ by ≤ δd0/h0 + 2 LSB_D. Then fhan = −a/h0 multiplies by 1/h0.
        """
        tp = self.p.td_u if name == "u_d" else self.p.td_r
        c = self._td_const(name)
        R, h0 = tp.R, tp.h0
        d = R * h0
        inv = 1.0 / h0
        d_h0, d_inv = c["h0"].abs_error, c["1/h0"].abs_error
        d_d, d_d0 = c["d = R h0"].abs_error, c["d0 = h0 d"].abs_error
        d_r8, d_r = c["8R"].abs_error, c["R"].abs_error
        eps_y = 0.5 * _LSB_V + ax2 * d_h0
        ay = ax1 + h0 * ax2 + eps_y
        a_in = 0.5 * _LSB_D + ay * d_inv + inv * eps_y
        inside = 2.0 * d * d_d + d_d * d_d + 8.0 * R * eps_y + ay * d_r8
        a_out = 0.5 * (inside / (3.0 * d) + _LSB_D + d_d) + 0.5 * _LSB_D
        eps_a = max(a_in, a_out) + inv * d_d0 + 2.0 * _LSB_D
        return inv * eps_a + (d + eps_a) * d_inv + inv * d_d + d_r + 0.5 * _LSB_D

    def td_bound(self, name: str, st: TdState, v: Err, first: bool) -> tuple[Err, Err]:
        """TD_name over one tick from state ``st`` (or its start-up) with input ``v``."""
        tp = self.p.td_u if name == "u_d" else self.p.td_r
        d_h = self._td_const(name)["h"].abs_error
        L1, L2 = 1.0 / (tp.h0 * tp.h0), 2.0 / tp.h0  # Lipschitz constants of fhan
        v1 = Err(v.v, v.e) if first else _exact(st.v1)
        v2 = _exact(0.0) if first else _exact(st.v2)
        h = tp.h
        for _ in range(tp.steps_per_tick):
            x1 = Err(v1.v - v.v, v1.e + v.e)
            fh_v = fhan(x1.v, v2.v, tp.R, tp.h0)
            fh_e = L1 * x1.e + L2 * v2.e + self.fhan_arith(name, x1.mag, v2.mag)
            fh = Err(fh_v, fh_e)
            v1, v2 = (
                Err(v1.v + h * v2.v, v1.e + h * v2.e + v2.mag * d_h + 0.5 * _LSB_V),
                Err(v2.v + h * fh.v, v2.e + h * fh.e + fh.mag * d_h + 0.5 * _LSB_D),
            )
        return v1, v2

    def _diff(self, now: Err, prev: float) -> Err:
        entry = self.const["backward difference"][0]
        inv_t = float(entry.value)
        e = inv_t * now.e + (now.mag + abs(prev)) * entry.abs_error + 0.5 * _LSB_D
        return Err((now.v - prev) * inv_t, e)

    # --- the tick ------------------------------------------------------------------

    def tau_bound(self, s: ControllerState, m: Measurement, ref: Reference) -> Wrench:
        """Bound on |τ_fixed − τ_float| (saturated command) of one control step.

        Both implementations start from the same state and inputs: ``s``, ``m`` and ``ref``
        hold values that the Q formats represent exactly (e.g. from
        :func:`state_from_q`, :func:`measurement_from_q`, :func:`reference_from_q`).
        """
        p = self.p
        kind = p.kind
        sc = SIN_COS_ERROR
        tanh_err = TANH_MAX_ERROR_LSB * 2.0**-31
        if s.started:
            theta = Err(s.theta + _wrap(m.yaw - s.yaw_raw_prev), _LSB_A)  # 2·PI_Q ≠ 2π
        else:
            theta = _exact(m.yaw)
        dx, dy = ref.x - m.x, ref.y - m.y
        c, sn = math.cos(m.yaw), math.sin(m.yaw)
        e_xy = (abs(dx) + abs(dy)) * sc + 0.5 * _LSB_P
        x_e = Err(c * dx + sn * dy, e_xy)  # Eq. 15
        y_e = Err(-sn * dx + c * dy, e_xy)
        z_e = _exact(ref.z - m.z)
        th_e = Err(_wrap(ref.theta - theta.v), theta.e + _LSB_A)
        s_h = Err(math.sin(0.5 * th_e.v), 0.5 * th_e.e + sc)
        c_h = Err(math.cos(0.5 * th_e.v), 0.5 * th_e.e + sc)
        s_e = Err(math.sin(th_e.v), th_e.e + sc)
        c_e = Err(math.cos(th_e.v), th_e.e + sc)
        u_ref = _exact(ref.u)

        cuy = _mul(_mul(c_h, u_ref, _LSB_V), y_e, _LSB_V)
        r_d = self._lin("Eq. 24b r_d", _exact(ref.r), [cuy, s_h], _LSB_V)  # Eq. 24b

        y_e_dot_v = -r_d.v * x_e.v + ref.u * s_e.v
        y_e_dot_e = (
            0.5 * 2.0**-49
            + abs(ref.u) * s_e.e
            + abs(r_d.v) * x_e.e
            + abs(x_e.v) * r_d.e
            + r_d.e * x_e.e
            + 0.5 * _LSB_V
        )
        y_e_dot = Err(y_e_dot_v, y_e_dot_e)

        first = not s.started
        if kind is ControllerKind.TDS_LESO_BSC:
            _, r_d_dot = self.td_bound("r_d", s.td_r, r_d, first)
        elif kind is ControllerKind.LESO_BSC:
            th_e_dot = Err(ref.r - r_d.v, r_d.e)  # Eq. 28
            t0 = _mul(_mul(c_h, y_e_dot, _LSB_V), u_ref, _LSB_D)
            t1 = _mul(_mul(c_h, y_e, _LSB_P), _exact(ref.u_dot), _LSB_D)
            t2 = _mul(_mul(_mul(s_h, u_ref, _LSB_V), th_e_dot, _LSB_D), y_e, _LSB_D)
            t3 = _mul(c_h, th_e_dot, _LSB_V)
            r_d_dot = self._lin("Eq. 26 r_d_dot", _exact(ref.r_dot), [t0, t1, t2, t3], _LSB_D)
        else:
            r_d_dot = _exact(0.0) if first else self._diff(r_d, s.r_d_prev)

        th = Err(math.tanh(r_d.v), r_d.e + tanh_err)
        x_bar = self._lin("Eq. 17 x_bar", x_e, [_mul(th, y_e, _LSB_P)], _LSB_P)  # Eq. 17
        th2 = _mul(th, th, 2.0**-30)
        one_m = Err(1.0 - th2.v, th2.e)
        t1 = _mul(_mul(one_m, r_d_dot, _LSB_D), y_e, _LSB_V)
        t2 = _mul(th, y_e_dot, _LSB_V)
        base = _mul(u_ref, c_e, _LSB_V)
        u_d = self._lin("Eq. 24a u_d", base, [t1, t2, x_bar], _LSB_V)  # Eq. 24a
        if kind is ControllerKind.TDS_LESO_BSC:
            _, u_d_dot = self.td_bound("u_d", s.td_u, u_d, first)
        else:
            u_d_dot = _exact(0.0) if first else self._diff(u_d, s.u_d_prev)
        w_d = self._lin("Eq. 24c w_d", _exact(ref.w), [z_e], _LSB_V)
        w = m.w if kind is ControllerKind.BSC else (s.leso_w.z2 if s.started else 0.0)
        w_d_dot = self._lin("w_d_dot", _exact(ref.w_dot), [_exact(ref.w), _exact(w)], _LSB_D)

        if kind is ControllerKind.BSC:

            def sq(v: float) -> Err:
                return Err(v * abs(v), 0.5 * _LSB_D)

            u, r, ww = m.u, m.r, m.w
            xs_u = [x_bar, u_d_dot, u_d, _exact(u), sq(u)]
            xs_r = [s_h, r_d_dot, r_d, _exact(r), sq(r)]
            xs_w = [z_e, w_d_dot, w_d, _exact(ww), sq(ww)]
            eqs = ("Eq. 34a tau_u", "Eq. 34b tau_r", "Eq. 34c tau_w")
        else:
            lu, lr, lw = (s.leso_u, s.leso_r, s.leso_w) if s.started else (None, None, None)
            z2u, z3u = (lu.z2, lu.z3) if lu else (0.0, 0.0)
            z2r, z3r = (lr.z2, lr.z3) if lr else (0.0, 0.0)
            z2w, z3w = (lw.z2, lw.z3) if lw else (0.0, 0.0)
            xs_u = [x_bar, u_d_dot, u_d, _exact(z2u), _exact(z3u)]
            xs_r = [s_h, r_d_dot, r_d, _exact(z2r), _exact(z3r)]
            xs_w = [z_e, w_d_dot, w_d, _exact(z2w), _exact(z3w)]
            eqs = ("Eq. 46a tau_u", "Eq. 46b tau_r", "Eq. 46c tau_w")
        tu = self._lin(eqs[0], None, xs_u, _LSB_F)
        tr = self._lin(eqs[1], None, xs_r, _LSB_M)
        tw = self._lin(eqs[2], None, xs_w, _LSB_F)
        # the actuator clamp is 1-Lipschitz: the error does not grow
        return Wrench(tu.e + FLOAT_SLACK, tw.e + FLOAT_SLACK, tr.e + FLOAT_SLACK)

    def leso_bound(
        self, channel: str, st: LesoState, y: float, tau: float
    ) -> tuple[float, float, float]:
        """Bound on |z(k+1)_fixed − z(k+1)_float| of one LESO step from the same state.

        ``channel`` is "surge", "yaw" or "heave". The innovation is exact (wrap-around
        for surge; for yaw a wrap with 2·PI_Q ≠ 2π adds 1 LSB when |z1 − y| > π).
        """
        ch = {"surge": self.p.leso_u, "yaw": self.p.leso_r, "heave": self.p.leso_w}[channel]
        y_lsb = _LSB_A if channel == "yaw" else _LSB_P
        e = st.z1 - y
        e_err = 0.0
        if channel == "yaw" and abs(e) > math.pi - 1e-9:
            e, e_err = _wrap(e), _LSB_A
        c1, c2, c3 = (self.const[f"Eq. 44 {channel} z{i}"] for i in (1, 2, 3))
        tb1, tb2, tb3 = ch.T * ch.beta1, ch.T * ch.beta2, ch.T * ch.beta3
        ae = abs(e) + e_err
        z1 = 0.5 * y_lsb + abs(st.z2) * c1[0].abs_error + ae * c1[1].abs_error + tb1 * e_err
        z2 = (
            0.5 * _LSB_V
            + abs(st.z3) * c2[0].abs_error
            + ae * c2[1].abs_error
            + abs(tau) * c2[2].abs_error
            + tb2 * e_err
        )
        z3 = 0.5 * _LSB_D + ae * c3[0].abs_error + tb3 * e_err
        return z1 + FLOAT_SLACK, z2 + FLOAT_SLACK, z3 + FLOAT_SLACK
