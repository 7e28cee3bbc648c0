"""Q formats of every signal of the fixed-point control law, and its saturation counters.

Every signal of the STM32F4 control tick is a C ``int32_t`` in a Q format ``Qm.f``: ``f``
fraction bits, ``m = 31 - f`` integer bits and a sign bit; value = raw / 2^f. Products are
exact ``int64_t`` (SMULL / SMLAL) and are rounded back once, at the end of each equation
(see ``docs/fixed_point.md``, "Signals of the control law"). The formats, with the range
they give and why it is enough::

    Q8.23  positions, body errors, x̄, arc length, τu, τw      ±256 m | N,  LSB 1.19e-7
    bit:   31  30              23  22                                      0
          +---+------------------+------------------------------------------+
          | s | 8 integer bits   | 23 fraction bits                         |
          +---+------------------+------------------------------------------+

    Q9.22  angles: IMU yaw, continuous yaw θ, θ_ref, θ_e, z1r   ±512 rad,     LSB 2.38e-7
    Q5.26  speeds and rates: u, r, w, u_d, r_d, w_d, z2, TD v1  ±32 m/s|rad/s, LSB 1.49e-8
    Q10.21 accelerations: u̇_d, ṙ_d, ẇ_d, z3, TD v2, fhan       ±1024 /s²,    LSB 4.77e-7
    Q3.28  LESO innovations e = z1 − y; τr                      ±8 m|rad|N·m, LSB 3.73e-9
    Q0.31  sin, cos, tanh                                       [-1, 1),      LSB 4.66e-10
    Q1.30  1 − tanh²(r_d)                                       [0, 1],       LSB 9.31e-10

The surge arc length s (Eq. 45) and the surge LESO's z1u are MODULAR Q8.23: they wrap
modulo 2^32 LSB = 512 m, and the innovation z1u − s is taken with int32 wrap-around, which
is exact while |z1u − s| < 256 m (it is below 1 mm in practice). s therefore never
saturates however long the mission; only differences of s are meaningful.

This module holds integers only (the constants the C firmware ``#define``\\ s) plus the
metadata the documentation and the golden-vector manifest print.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_py.stm32.qmath import ANGLE_FRAC_BITS

POS_FRAC = 23  # Q8.23 [m]: positions, body errors x_e y_e z_e, x̄, arc length s, z1u, z1w
ANGLE_FRAC = ANGLE_FRAC_BITS  # Q9.22 [rad]: yaw (IMU and continuous), θ_ref, θ_e, z1r
VEL_FRAC = 26  # Q5.26 [m/s | rad/s]: u_ref r_ref w_ref, u_d r_d w_d, z2, TD v1, measured u r w
DOT_FRAC = 21  # Q10.21 [m/s² | rad/s²]: derivatives, z3, TD v2 and fhan
INNOV_FRAC = 28  # Q3.28 [m | rad]: LESO innovation e = z1 − y
FORCE_FRAC = 23  # Q8.23 [N]: τu, τw (commanded and saturated)
MOMENT_FRAC = 28  # Q3.28 [N·m]: τr
TRIG_FRAC = 31  # Q0.31 [-]: sin, cos, tanh
ONE_MINUS_FRAC = 30  # Q1.30 [-]: 1 − tanh²(r_d), which reaches 1.0 exactly
MID_ANGLE_FRAC = ANGLE_FRAC + 1  # Q8.23 [rad]: 2θ̄ read as θ̄ (mid-step yaw of Eq. 45)
HALF_ANGLE_FRAC = ANGLE_FRAC + 1  # θ_e in Q9.22 read with 23 fraction bits is θ_e / 2

ONE_Q30 = 1 << ONE_MINUS_FRAC  # 1.0 in Q1.30
# [ticks] the longest run of missed samples whose LESO correction has gains of its own
# (reference.leso.gap_gains; C TASR_LESO_GAP_MAX): 0.64 s, longer than the 0.5 s after which
# the fix, the input missed longest, is lost and no longer fed back; a longer run takes the
# last entry
LESO_GAP_MAX = 32

# Sign and magnitude limits of the accumulators (C: int64_t, checked when constants are built).
ACC_LIMIT = 1 << 63  # |acc| must stay below 2^63
CONST_MAX = (1 << 31) - 1  # every constant is an int32
GUARD_MAX = 31  # largest accumulator guard: base << G must fit int64 for an int32 base
GUARD_MIN = 8  # smallest guard accepted (below it a constant lost too much precision)


@dataclass(frozen=True, slots=True)
class QFormat:
    """A named Q format ``Qm.f`` of an int32 signal."""

    name: str  # e.g. "Q8.23"
    frac: int  # fraction bits f
    unit: str  # SI unit of the value

    @property
    def int_bits(self) -> int:
        """Integer bits m = 31 − f (the sign bit is not counted)."""
        return 31 - self.frac

    @property
    def lsb(self) -> float:
        """Resolution 2^-f [unit]."""
        return 2.0**-self.frac

    @property
    def max_value(self) -> float:
        """Largest value (2^31 − 1) / 2^f [unit]."""
        return ((1 << 31) - 1) / (1 << self.frac)

    @property
    def min_value(self) -> float:
        """Smallest value −2^31 / 2^f [unit]."""
        return -float(1 << 31) / (1 << self.frac)


def qname(frac: int) -> str:
    """The ``Qm.f`` name of an int32 format with ``frac`` fraction bits."""
    return f"Q{31 - frac}.{frac}"


@dataclass(frozen=True, slots=True)
class SignalFormat:
    """One signal of the control law: its format, the range it must hold, and why."""

    name: str
    frac: int
    unit: str
    needed: str  # the range the signal reaches (float model, spiral and raster at β = 5)
    why: str

    @property
    def q(self) -> str:
        """The ``Qm.f`` name."""
        return qname(self.frac)

    @property
    def fmt(self) -> QFormat:
        """As a :class:`QFormat`."""
        return QFormat(self.q, self.frac, self.unit)


_S = SignalFormat
SIGNALS: tuple[SignalFormat, ...] = (
    _S("x, y", POS_FRAC, "m", "raster 0..30 m; ±100 m missions", "LSB 0.12 µm; ±256 m"),
    _S("z", POS_FRAC, "m", "raster −30 m; ±100 m", "same format as x, y: Eq. 15 differences"),
    _S("x_r, y_r, z_r", POS_FRAC, "m", "as x, y, z", "subtracted from x, y, z"),
    _S("yaw (IMU)", ANGLE_FRAC, "rad", "(−π, π]", "same format as θ for the unwrap"),
    _S("θ, θ_ref", ANGLE_FRAC, "rad", "spiral 21 rad in 100 s", "±512 rad = 81 turns"),
    _S("θ_e", ANGLE_FRAC, "rad", "(−π, π] (wrapped)", "θ_ref − θ, wrapped exactly"),
    _S("x_e, y_e, z_e", POS_FRAC, "m", "raster start z_e = −5 m", "Eq. 15 rotation, ±256 m"),
    _S("x̄", POS_FRAC, "m", "|x̄| < 2 m", "Eq. 17, same format as x_e"),
    _S("s, z1u", POS_FRAC, "m", "85 m / 100 s, 110 m raster, unbounded", "modular mod 512 m"),
    _S("u_ref, w_ref, r_ref", VEL_FRAC, "m/s, rad/s", "< 1", "±32 covers any feasible ref"),
    _S("u_d, w_d", VEL_FRAC, "m/s", "raster start w_d = −9.9, u_d 4.5", "±32 m/s"),
    _S("r_d", VEL_FRAC, "rad/s", "raster corners ±3.5", "tanh(r_d) is flat beyond ±11"),
    _S("z2u, z2r, z2w, TD v1", VEL_FRAC, "m/s, rad/s", "±2.2 (raster yaw)", "±32, 15 ppb"),
    _S("u, r, w (truth, BSC)", VEL_FRAC, "m/s, rad/s", "±3.2", "as z2"),
    _S("u̇_d, ṙ_d, ẇ_d", DOT_FRAC, "m/s², rad/s²", "BSC raster ṙ_d 177", "±1024, 0.5 µ"),
    _S("z3u, z3r, z3w", DOT_FRAC, "m/s², rad/s²", "raster z3r ±46, z3w 11", "×20 margin"),
    _S("TD v2, fhan", DOT_FRAC, "m/s², rad/s²", "|fhan| ≤ R = 10", "same as derivatives"),
    _S("u̇_ref, ṙ_ref, ẇ_ref", DOT_FRAC, "m/s², rad/s²", "0 on spiral and raster legs", ""),
    _S("e = z1 − y", INNOV_FRAC, "m, rad", "< 1 cm; yaw (−π, π]", "fine: T·β3·e precision"),
    _S("u|u| (BSC)", DOT_FRAC, "m²/s²", "< 1.3", "u² < 1024 for |u| < 32: no overflow"),
    _S("τu, τw", FORCE_FRAC, "N", "±4 after saturation; BSC cmd −47", "±256 N"),
    _S("τr", MOMENT_FRAC, "N·m", "±0.5 after saturation", "±8 N·m; b3 τr needs fine LSB"),
    _S("sin, cos, tanh", TRIG_FRAC, "-", "[−1, 1]", "CMSIS q31"),
    _S("1 − tanh²", ONE_MINUS_FRAC, "-", "[0, 1]", "1.0 must be exact"),
)


class Sat:
    """Index of each sticky saturation counter (C: ``uint32_t sat_count[N_SAT]``).

    A counter increments each time its signal, or an intermediate of the equation that
    computes it, is clamped to its int32 format (or, for the TAU_* counters, to the
    actuator bound). Counters saturate at UINT32_MAX and are never reset by the law.
    Plain ints (the C ``enum``), so that they index the counter array directly.
    """

    INPUT = 0  # a measurement or reference outside its Q format at the HAL edge
    THETA = 1  # continuous yaw θ at ±512 rad (unwrap sum clamped)
    ARC = 2  # Eq. 45: position step Δx, Δy or arc increment outside Q8.23 (s itself wraps)
    X_E = 3  # Eq. 15: x_e, or the world-frame difference x_r − x, y_r − y
    Y_E = 4  # Eq. 15: y_e
    Z_E = 5  # z_e = z_r − z
    R_D = 6  # Eq. 24b: r_d or its product cos(θe/2) u_ref y_e
    X_BAR = 7  # Eq. 17: x̄
    U_D = 8  # Eq. 24a: u_d or its products (1 − tanh²) ṙ_d y_e, −r_d x_e + u_ref sin θe
    W_D = 9  # Eq. 24c: w_d
    U_D_DOT = 10  # u̇_d (backward difference)
    R_D_DOT = 11  # ṙ_d (Eq. 26 or backward difference) and its products
    W_D_DOT = 12  # ẇ_d = ẇ_ref + k5 (w_ref − w)
    TD_U_V1 = 13  # TD of u_d: v1
    TD_U_V2 = 14  # TD of u_d: v2
    TD_U_FH = 15  # TD of u_d: fhan arguments x1 = v1 − v and y = x1 + h0 x2
    TD_R_V1 = 16  # TD of r_d: v1
    TD_R_V2 = 17  # TD of r_d: v2
    TD_R_FH = 18  # TD of r_d: fhan arguments
    LESO_U_E = 19  # surge LESO: innovation beyond ±8 m
    LESO_U_Z1 = 20  # surge LESO: z1u (never: modular, reserved)
    LESO_U_Z2 = 21  # surge LESO: z2u
    LESO_U_Z3 = 22  # surge LESO: z3u
    LESO_R_E = 23  # yaw LESO: innovation (never: wrapped to (−π, π], reserved)
    LESO_R_Z1 = 24  # yaw LESO: z1r
    LESO_R_Z2 = 25  # yaw LESO: z2r
    LESO_R_Z3 = 26  # yaw LESO: z3r
    LESO_W_E = 27  # heave LESO: innovation beyond ±8 m
    LESO_W_Z1 = 28  # heave LESO: z1w
    LESO_W_Z2 = 29  # heave LESO: z2w
    LESO_W_Z3 = 30  # heave LESO: z3w
    TAU_U_CMD = 31  # Eq. 46a/34a: τu before the actuator bound, outside Q8.23
    TAU_W_CMD = 32  # Eq. 46c/34c: τw before the bound, outside Q8.23
    TAU_R_CMD = 33  # Eq. 46b/34b: τr before the bound, outside Q3.28
    TAU_U = 34  # τu clamped to ±4 N (the paper's actuator bound)
    TAU_W = 35  # τw clamped to ±4 N
    TAU_R = 36  # τr clamped to ±0.5 N·m


SAT_NAMES: tuple[str, ...] = tuple(
    sorted((n for n in vars(Sat) if n.isupper()), key=lambda n: int(getattr(Sat, n)))
)  # counter names by index
N_SAT = len(SAT_NAMES)  # number of saturation counters
LESO_COUNTERS = 4  # E, Z1, Z2, Z3 consecutive per channel, from LESO_x_E
