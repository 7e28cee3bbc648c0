"""The 18 PWM channels of the STM32F4 firmware: thrusts and angles → timer compare values.

Integers only in the tick path. Every channel runs at 50 Hz with 1 µs resolution: the
timer counts at 1 MHz and the compare value (CCRx) IS the pulse width in µs::

    ch  0..3   ESC of water jet 1..4   1100-1900 µs, 1500 neutral, pulse = f(F_i)
    ch  4..7   ankle servo 1..4        500-2500 µs = ±90°, γ_i clamped to ±π/6 (1833 µs)
    ch  8..11  hip servo 1..4          "H" pose, held
    ch 12..15  knee servo 1..4         "H" pose, held
    ch 16..17  lower-shell servos      held open (or closed, by parameter)

ESC, the inverse of the plant's calibration F = sign · Fm · x², x = (|p - 1500| - 25)/375::

    n = round(375 · sqrt(|F| / Fm))        (exact integer rounding, no float)
    p = 1500                    if n = 0
    p = 1500 ± (25 + n)         otherwise, the sign of F

Servo: p = 1500 + round(θ · 2000/π) for an angle θ [rad] (500-2500 µs for ±90°, the
plant's calibration), clamped to 500..2500 µs.

Timer registers (RM0090; SYSCLK 168 MHz, APB1 42 MHz, APB2 84 MHz, timer clocks doubled
because the APB prescalers are ≠ 1): ``PSC = f_timer / 1 MHz - 1``, ``ARR = 20000 - 1``,
PWM mode 1, CCR preload on (OCxPE, ARPE): a compare value written during a tick takes
effect at the next update event, which is what :class:`~firmware_py.stm32.hal.PwmOutput`'s
``push`` models. See :data:`TIMERS` and :func:`timer_registers`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from firmware_py.errors import ParameterError
from firmware_py.stm32.allocation import FORCE_FRAC_BITS, GAMMA_FRAC_BITS, check_counter_block
from firmware_py.stm32.hal import PwmOutput
from firmware_py.stm32.qmath import count_event, isqrt_u64, require_int32

N_CHANNELS = 18
CH_ESC = (0, 1, 2, 3)  # water-jet ESCs 1..4 (F1..F4)
CH_ANKLE = (4, 5, 6, 7)  # ankle servos 1..4 (γ1..γ4)
CH_HIP = (8, 9, 10, 11)  # hip servos 1..4
CH_KNEE = (12, 13, 14, 15)  # knee servos 1..4
CH_SHELL = (16, 17)  # lower-shell servos

PWM_PERIOD_US = 20_000  # [µs] 50 Hz frame
TIMER_TICK_HZ = 1_000_000  # [Hz] counter clock: 1 µs per count

# Saturation counter offsets (C: sat_count[index + PWM_SAT_*]).
PWM_SAT_ESC = 0  # |F| above Fm: clamped to full thrust
PWM_SAT_ANKLE = 1  # |γ| above the ankle limit: clamped to the stop
PWM_SAT_SERVO = 2  # a servo pulse outside 500..2500 µs: clamped
N_PWM_COUNTERS = 3

_SERVO_Q = 21  # fraction bits of the µs/rad constant (2000/π · 2^21 < 2^31)


class PwmMode(enum.Enum):
    """What a frame drives."""

    RUN = "run"  # ESCs and ankles from the allocation, the rest hold the "H" pose
    FAILSAFE = "failsafe"  # ESCs neutral (1500 µs), every servo holds the pose, ankles at 0


@dataclass(frozen=True, slots=True)
class TimerConfig:
    """One STM32F4 timer of the PWM block."""

    name: str  # e.g. "TIM1"
    bus: str  # "APB2" or "APB1"
    clock_hz: int  # [Hz] timer kernel clock (168 MHz or 84 MHz)
    channels: tuple[int, ...]  # PWM channels on its CH1..CHn

    @property
    def psc(self) -> int:
        """Prescaler register: counter at 1 MHz."""
        return timer_registers(self.clock_hz)[0]

    @property
    def arr(self) -> int:
        """Auto-reload register: 50 Hz period."""
        return timer_registers(self.clock_hz)[1]


TIMERS: tuple[TimerConfig, ...] = (
    TimerConfig("TIM1", "APB2", 168_000_000, CH_ESC),  # advanced timer: set BDTR.MOE
    TimerConfig("TIM8", "APB2", 168_000_000, CH_ANKLE),  # advanced timer: set BDTR.MOE
    TimerConfig("TIM3", "APB1", 84_000_000, CH_HIP),
    TimerConfig("TIM4", "APB1", 84_000_000, CH_KNEE),
    TimerConfig("TIM12", "APB1", 84_000_000, CH_SHELL),
)


def timer_registers(clock_hz: int) -> tuple[int, int]:
    """(PSC, ARR) for a 1 MHz count and a 20,000 µs period from a timer clock [Hz].

    168 MHz → (167, 19999); 84 MHz → (83, 19999). The clock must be a whole number of MHz
    and PSC must fit the 16-bit register.
    """
    if type(clock_hz) is not int or clock_hz <= 0 or clock_hz % TIMER_TICK_HZ:
        raise ParameterError("clock_hz", clock_hz, "a positive whole number of MHz [Hz]")
    psc = clock_hz // TIMER_TICK_HZ - 1
    if psc > 0xFFFF:
        raise ParameterError("clock_hz", clock_hz, "at most 65.536 GHz (16-bit PSC)")
    return psc, PWM_PERIOD_US - 1


def _us(name: str, value: int) -> int:
    if type(value) is not int or not 0 < value < PWM_PERIOD_US:
        raise ParameterError(name, value, f"an int pulse width in 1..{PWM_PERIOD_US - 1} [µs]")
    return value


@dataclass(frozen=True, slots=True)
class PwmParams:
    """Calibration and pose of the 18 channels (the same numbers as the plant's models).

    Angles are configuration (float radians, converted once to integer µs and Q
    constants here); the per-tick functions use only the integer fields.
    """

    esc_min_us: int = 1100  # [µs] full reverse
    esc_neutral_us: int = 1500  # [µs] zero thrust
    esc_max_us: int = 1900  # [µs] full forward
    esc_deadband_us: int = 25  # [µs] half-width of the ESC's dead band
    thrust_max_n: float = 0.95  # [N] |F| at full pulse
    servo_min_us: int = 500  # [µs] -90°
    servo_center_us: int = 1500  # [µs] 0°
    servo_max_us: int = 2500  # [µs] +90°
    servo_us_per_half_turn: int = 2000  # [µs per π rad]: 500-2500 µs for ±90°
    ankle_limit_rad: float = math.pi / 6  # [rad] |γ| ≤ π/6 (paper Sec. 2.3)
    hip_pose_rad: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # [rad] "H" pose
    knee_pose_rad: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # [rad] "H" pose
    shell_open: bool = True  # the shells stay open while the legs are out (paper Sec. 2.1)
    shell_open_rad: float = math.pi / 2  # [rad] both shell servos, open
    shell_closed_rad: float = 0.0  # [rad] both shell servos, closed
    # Derived integer constants (not arguments).
    fm_q: int = field(init=False)  # Q8.23 [N] Fm
    esc_span_pos_us: int = field(init=False)  # [µs] max - neutral - deadband (375)
    esc_span_neg_us: int = field(init=False)  # [µs] neutral - min - deadband (375)
    servo_k_q: int = field(init=False)  # [µs/rad] in Q10.21: round(2000/π · 2^21)
    ankle_max_q: int = field(init=False)  # Q9.22 [rad] ankle limit
    pose_us: tuple[int, ...] = field(init=False)  # [µs] ch 8..17 in RUN and FAILSAFE
    ankle_rest_us: int = field(init=False)  # [µs] ankles in FAILSAFE (0 rad)

    def __post_init__(self) -> None:
        for name in ("esc_min_us", "esc_neutral_us", "esc_max_us"):
            _us(name, getattr(self, name))
        for name in ("servo_min_us", "servo_center_us", "servo_max_us"):
            _us(name, getattr(self, name))
        if not self.esc_min_us < self.esc_neutral_us < self.esc_max_us:
            raise ParameterError(
                "esc_neutral_us", self.esc_neutral_us, "esc_min_us < esc_neutral_us < esc_max_us"
            )
        if not self.servo_min_us < self.servo_center_us < self.servo_max_us:
            raise ParameterError(
                "servo_center_us",
                self.servo_center_us,
                "servo_min_us < servo_center_us < servo_max_us",
            )
        span = min(self.esc_neutral_us - self.esc_min_us, self.esc_max_us - self.esc_neutral_us)
        db = self.esc_deadband_us
        if type(db) is not int or not 0 <= db < span:
            raise ParameterError("esc_deadband_us", db, f"an int in 0..{span - 1} [µs]")
        k = self.servo_us_per_half_turn
        if type(k) is not int or not 100 <= k <= 3200:  # k/π · 2^21 must fit int32
            raise ParameterError("servo_us_per_half_turn", k, "an int in 100..3200 [µs/π rad]")
        _positive("thrust_max_n", self.thrust_max_n, 8.0)
        _positive("ankle_limit_rad", self.ankle_limit_rad, math.pi / 2)
        set_ = object.__setattr__
        set_(self, "fm_q", round(self.thrust_max_n * (1 << FORCE_FRAC_BITS)))
        set_(self, "esc_span_pos_us", self.esc_max_us - self.esc_neutral_us - db)
        set_(self, "esc_span_neg_us", self.esc_neutral_us - self.esc_min_us - db)
        set_(self, "servo_k_q", round(k / math.pi * (1 << _SERVO_Q)))
        set_(self, "ankle_max_q", round(self.ankle_limit_rad * (1 << GAMMA_FRAC_BITS)))
        shell_name = "shell_open_rad" if self.shell_open else "shell_closed_rad"
        shell = getattr(self, shell_name)
        angles = {"hip_pose_rad": self.hip_pose_rad, "knee_pose_rad": self.knee_pose_rad}
        pose: list[int] = []
        for name, group in angles.items():
            if len(group) != 4:
                raise ParameterError(name, group, "four angles [rad]")
            pose.extend(self._pose_pulse(name, a) for a in group)
        pose.extend(self._pose_pulse(shell_name, shell) for _ in CH_SHELL)
        set_(self, "pose_us", tuple(pose))
        set_(self, "ankle_rest_us", self.servo_center_us)

    def _pose_pulse(self, name: str, angle_rad: float) -> int:
        """Pulse [µs] holding ``angle_rad``; the pose must lie inside the servo range."""
        ok = not isinstance(angle_rad, bool) and isinstance(angle_rad, int | float)
        if not (ok and math.isfinite(angle_rad)):
            raise ParameterError(name, angle_rad, "a finite angle [rad]")
        pulse = self.servo_center_us + round(angle_rad * self.servo_us_per_half_turn / math.pi)
        if not self.servo_min_us <= pulse <= self.servo_max_us:
            lo = (self.servo_min_us - self.servo_center_us) / self.servo_us_per_half_turn
            hi = (self.servo_max_us - self.servo_center_us) / self.servo_us_per_half_turn
            raise ParameterError(name, angle_rad, f"an angle in [{lo:.3f}π, {hi:.3f}π] rad")
        return pulse


def _positive(name: str, value: float, hi: float) -> None:
    ok = not isinstance(value, bool) and isinstance(value, int | float)
    if not (ok and math.isfinite(value) and 0.0 < value <= hi):
        raise ParameterError(name, value, f"a number in (0, {hi:.6g}]")


# --------------------------------------------------------------------------------------
# Per-channel maps (integers only)
# --------------------------------------------------------------------------------------


def esc_pulse(
    params: PwmParams, F_q: int, *, counters: list[int] | None = None, index: int = 0
) -> int:
    """ESC pulse [µs] for a thrust F in Q8.23 [N]: the inverse of the quadratic calibration.

    n = round(span · sqrt(|F| / Fm)) exactly: with y = 4 span² |F| / Fm,
    round(sqrt(y/4)) = (isqrt(floor(y)) + 1) >> 1. n = 0 → neutral; else
    neutral ± (deadband + n). |F| > Fm is clamped to full thrust and counted
    (``counters[index + PWM_SAT_ESC]``).
    """
    p = params
    mag = -F_q if F_q < 0 else F_q
    if mag > p.fm_q:
        mag = p.fm_q
        if counters is not None:
            count_event(counters, index + PWM_SAT_ESC)
    span = p.esc_span_pos_us if F_q > 0 else p.esc_span_neg_us
    n = (isqrt_u64((4 * span * span * mag) // p.fm_q) + 1) >> 1  # uint64 in C: < 2^57
    if n == 0:
        return p.esc_neutral_us
    off = p.esc_deadband_us + n
    return p.esc_neutral_us + off if F_q > 0 else p.esc_neutral_us - off


def servo_pulse(
    params: PwmParams, angle_q: int, *, counters: list[int] | None = None, index: int = 0
) -> int:
    """Servo pulse [µs] for an angle in Q9.22 [rad]: center + round(θ · 2000/π), clamped.

    A pulse outside servo_min_us..servo_max_us is clamped and counted
    (``counters[index + PWM_SAT_SERVO]``).
    """
    p = params
    lim = 1 << (GAMMA_FRAC_BITS + 2)  # 4 rad: beyond every servo range, keeps int64 < 2^55
    a = -lim if angle_q < -lim else min(angle_q, lim)
    pulse = p.servo_center_us + ((a * p.servo_k_q + (1 << 42)) >> 43)  # Q9.22·Q10.21 → µs
    if pulse > p.servo_max_us:
        pulse = p.servo_max_us
    elif pulse < p.servo_min_us:
        pulse = p.servo_min_us
    else:
        return pulse
    if counters is not None:
        count_event(counters, index + PWM_SAT_SERVO)
    return pulse


def ankle_pulse(
    params: PwmParams, gamma_q: int, *, counters: list[int] | None = None, index: int = 0
) -> int:
    """Ankle servo pulse [µs] for γ in Q9.22 [rad], γ clamped to ±ankle limit (counted)."""
    lim = params.ankle_max_q
    if gamma_q > lim or gamma_q < -lim:
        gamma_q = lim if gamma_q > 0 else -lim
        if counters is not None:
            count_event(counters, index + PWM_SAT_ANKLE)
    return servo_pulse(params, gamma_q, counters=counters, index=index)


# --------------------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------------------


def failsafe_frame(params: PwmParams) -> tuple[int, ...]:
    """18 pulses [µs]: ESCs neutral, ankles at 0 rad, hips, knees and shells in the pose."""
    p = params
    return (p.esc_neutral_us,) * 4 + (p.ankle_rest_us,) * 4 + p.pose_us


def _run_frame(
    p: PwmParams,
    F_q: tuple[int, ...],
    gamma_q: tuple[int, ...],
    counters: list[int] | None,
    index: int,
) -> tuple[int, ...]:
    escs = tuple(esc_pulse(p, f, counters=counters, index=index) for f in F_q)
    ankles = tuple(ankle_pulse(p, g, counters=counters, index=index) for g in gamma_q)
    return escs + ankles + p.pose_us


def _failsafe(
    p: PwmParams,
    F_q: tuple[int, ...],
    gamma_q: tuple[int, ...],
    counters: list[int] | None,
    index: int,
) -> tuple[int, ...]:
    return failsafe_frame(p)


_FRAMES = {PwmMode.RUN: _run_frame, PwmMode.FAILSAFE: _failsafe}


def pwm_frame(
    F_q: tuple[int, ...] | list[int],
    gamma_q: tuple[int, ...] | list[int],
    mode: PwmMode,
    params: PwmParams | None = None,
    *,
    counters: list[int] | None = None,
    index: int = 0,
) -> tuple[int, ...]:
    """The 18 compare values [µs] (= pulse widths) of one tick.

    ``F_q``: four thrusts in Q8.23 [N] (:attr:`AllocationQ.F_q`); ``gamma_q``: four ankle
    angles in Q9.22 [rad]; both must be int32. In :attr:`PwmMode.FAILSAFE` they are
    ignored. Clamps increment ``counters[index + PWM_SAT_*]`` when ``counters`` is given.
    """
    p = params if params is not None else PwmParams()
    if len(F_q) != 4 or len(gamma_q) != 4:
        raise ParameterError("F_q, gamma_q", (len(F_q), len(gamma_q)), "four values each")
    build = _FRAMES.get(mode)
    if build is None:
        raise ParameterError("mode", mode, f"one of {[m.name for m in PwmMode]}")
    if counters is not None:
        check_counter_block(counters, index, N_PWM_COUNTERS)
    f = tuple(require_int32(v, f"F_q[{i}]") for i, v in enumerate(F_q))
    g = tuple(require_int32(v, f"gamma_q[{i}]") for i, v in enumerate(gamma_q))
    return build(p, f, g, counters, index)


def write_frame(out: PwmOutput, frame: tuple[int, ...] | list[int]) -> None:
    """Stage all 18 pulses on a HAL PWM output and commit them together (``push``)."""
    if len(frame) != N_CHANNELS:
        raise ParameterError("frame", len(frame), f"{N_CHANNELS} pulse widths [µs]")
    for ch, pulse in enumerate(frame):
        out.write(ch, pulse)
    out.push()
