"""Actuators of the plant: 18 PWM channels → water-jet thrust and servo angles → τ.

Channel map (the firmware writes the same 18 channels, SPEC §1, "H" mode)::

    ch  0..3   water-jet ESCs 1..4          (thrust F1..F4)
    ch  4..7   ankle servos 1..4            (γ1..γ4, the jets' tilt)
    ch  8..11  hip servos 1..4              (hold their pose in "H" mode)
    ch 12..15  knee servos 1..4             (hold their pose in "H" mode)
    ch 16..17  the two lower-shell servos

Calibration (the firmware's forward maps pulse = f(F), pulse = g(γ) use the same
numbers, :class:`ActuatorParams`):

- ESC, bidirectional, 1100-1900 µs, 1500 µs neutral, ±25 µs deadband, quadratic beyond::

      x = (|p - 1500| - 25) / (400 - 25)  clipped to [0, 1]
      F_cmd = sign(p - 1500) · 0.95 N · x²

  and the thrust follows F_cmd with a first-order lag, time constant 0.05 s (integrated
  exactly per substep: F ← F_cmd + (F - F_cmd) e^{-Δt/0.05}).
- Servo: 500-2500 µs for -90°..+90° (1500 µs = 0°, 1000 µs per 90°), γ = (p - 1500) π/2000
  [rad], the same sign on every channel; the angle moves toward its target at most
  10.47 rad/s (600°/s); the ankle joints stop mechanically at ±π/6.

Out-of-range pulse widths, as the hardware treats them:

- a pulse inside the signal window (ESC 800-2200 µs, servo 400-2600 µs) but outside the
  calibrated range is clamped to the range's end (full thrust / end stop);
- a pulse outside the window, in particular 0 µs (no pulse at all), is no valid signal:
  the ESC falls back to neutral (F_cmd = 0, the thrust spins down with its lag; ESC
  re-arming is not modelled), the servo keeps its last valid target (a digital servo
  holds its position);
- a negative width is not a pulse: :class:`~sim_plant.errors.PlantInputError`.

Thrust allocation geometry, Eqs. 1-2 ("H" mode), with the lever arm l this project adds::

    τu = -F1 cos γ1 + F2 cos γ2 + F3 cos γ3 - F4 cos γ4
    τw = -F1 sin γ1 - F2 sin γ2 - F3 sin γ3 - F4 sin γ4
    τr = l (F1 cos γ1 - F2 cos γ2 + F3 cos γ3 - F4 cos γ4)
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass, field

from sim_plant._validate import integer, positive
from sim_plant.dynamics import Tau
from sim_plant.errors import PlantInputError, PlantParameterError

N_PWM_CHANNELS = 18
N_JETS = 4
N_SERVOS = 14
CH_ESC = (0, 1, 2, 3)  # water-jet ESCs 1..4
CH_ANKLE = (4, 5, 6, 7)  # ankle servos, γ1..γ4
CH_HIP = (8, 9, 10, 11)
CH_KNEE = (12, 13, 14, 15)
CH_SHELL = (16, 17)  # lower-shell servos
FIRST_SERVO_CHANNEL = 4  # servo index i is PWM channel i + 4
PWM_FRAME_US = 20_000  # [µs] one 50 Hz PWM frame: no pulse can be longer

THRUST_LIMIT_N = 0.95  # [N] per jet (Table 1: 3.8 N in total)
ANKLE_LIMIT_RAD = math.pi / 6  # [rad] γi ∈ [-π/6, π/6]
LEVER_ARM_M = 0.125  # [m] l, ~ hull radius (the paper's B has none)


def _geometry(f: Sequence[float], c: Sequence[float], s: Sequence[float], lever: float) -> Tau:
    # f: F1..F4 [N]; c, s: cos γi, sin γi
    h1, h2, h3, h4 = f[0] * c[0], f[1] * c[1], f[2] * c[2], f[3] * c[3]  # horizontal parts
    tau_u = -h1 + h2 + h3 - h4  # Eq. 2, surge
    tau_w = -(f[0] * s[0] + f[1] * s[1] + f[2] * s[2] + f[3] * s[3])  # heave
    tau_r = lever * (h1 - h2 + h3 - h4)  # yaw
    return (tau_u, tau_w, tau_r)


def thrust_geometry(
    F: Sequence[float], gamma: Sequence[float], lever_arm_m: float = LEVER_ARM_M
) -> Tau:
    """τ = B(γ) F ("H" mode, Eqs. 1-2): (τu [N], τw [N], τr [N·m]) from four jet thrusts
    F [N] and four ankle angles γ [rad]. Pure geometry: no limits are applied."""
    if len(F) != N_JETS or len(gamma) != N_JETS:
        raise PlantInputError("F, gamma", (len(F), len(gamma)), "four thrusts and four angles")
    c = [math.cos(g) for g in gamma]
    s = [math.sin(g) for g in gamma]
    return _geometry(F, c, s, lever_arm_m)


@dataclass(frozen=True, slots=True)
class ActuatorParams:
    """Calibration of the ESCs and servos (see the module docstring)."""

    esc_min_us: int = 1100  # [µs] full reverse
    esc_neutral_us: int = 1500  # [µs] zero thrust
    esc_max_us: int = 1900  # [µs] full forward
    esc_deadband_us: int = 25  # [µs] half-width of the dead band around neutral
    esc_signal_min_us: int = 800  # [µs] shorter pulses are no signal → neutral
    esc_signal_max_us: int = 2200  # [µs] longer pulses are no signal → neutral
    thrust_max_n: float = THRUST_LIMIT_N  # [N] |F| at full pulse
    thrust_tau_s: float = 0.05  # [s] first-order thrust lag time constant
    servo_min_us: int = 500  # [µs] -90°
    servo_center_us: int = 1500  # [µs] 0°
    servo_max_us: int = 2500  # [µs] +90°
    servo_us_per_rad: float = 2000.0 / math.pi  # [µs/rad] 500-2500 µs span -90°..+90°
    servo_signal_min_us: int = 400  # [µs] shorter pulses are no signal → hold
    servo_signal_max_us: int = 2600  # [µs] longer pulses are no signal → hold
    servo_slew_rad_s: float = 10.47  # [rad/s] 600°/s
    ankle_limit_rad: float = ANKLE_LIMIT_RAD  # [rad] mechanical stop of the ankles
    lever_arm_m: float = LEVER_ARM_M  # [m] l in τr
    # Lookup tables pulse [µs] → F_cmd [N] / servo target [rad] (None: no valid signal),
    # built from esc_thrust_command / servo_angle_command: the same numbers, per-tick speed.
    esc_table: tuple[float, ...] = field(init=False, repr=False, compare=False)
    servo_table: tuple[float | None, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("thrust_max_n", "thrust_tau_s", "servo_us_per_rad", "servo_slew_rad_s"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        for name in ("ankle_limit_rad", "lever_arm_m"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        if self.ankle_limit_rad > math.pi / 2:
            raise PlantParameterError("ankle_limit_rad", self.ankle_limit_rad, "a value ≤ π/2")
        for f in dataclasses.fields(self):
            if f.name.endswith("_us"):
                integer(f.name, getattr(self, f.name), 0)
        self._order(
            "esc_signal_min_us",
            "esc_min_us",
            "esc_neutral_us",
            "esc_max_us",
            "esc_signal_max_us",
        )
        self._order(
            "servo_signal_min_us",
            "servo_min_us",
            "servo_center_us",
            "servo_max_us",
            "servo_signal_max_us",
        )
        span = min(self.esc_neutral_us - self.esc_min_us, self.esc_max_us - self.esc_neutral_us)
        if not 0 <= self.esc_deadband_us < span:
            raise PlantParameterError(
                "esc_deadband_us", self.esc_deadband_us, f"an integer in [0, {span})"
            )
        for name in ("esc_signal_max_us", "servo_signal_max_us"):
            integer(name, getattr(self, name), 0, PWM_FRAME_US)
        esc = tuple(_esc_curve(self, pw) for pw in range(self.esc_signal_max_us + 1))
        servo = tuple(_servo_curve(self, pw) for pw in range(self.servo_signal_max_us + 1))
        object.__setattr__(self, "esc_table", esc)
        object.__setattr__(self, "servo_table", servo)

    def _order(self, *names: str) -> None:
        values = [getattr(self, n) for n in names]
        if (
            any(a > b for a, b in itertools.pairwise(values))
            or values[1] == values[2]
            or values[2] == values[3]
        ):
            shown = " ≤ ".join(f"{n}={v}" for n, v in zip(names, values, strict=True))
            raise PlantParameterError(names[1], values[1], f"the order {shown} (strict inside)")


def _esc_curve(p: ActuatorParams, pulse_us: int) -> float:
    if not p.esc_signal_min_us <= pulse_us <= p.esc_signal_max_us:
        return 0.0  # no valid signal: neutral
    pulse = min(max(pulse_us, p.esc_min_us), p.esc_max_us)
    d = pulse - p.esc_neutral_us
    if d == 0:
        return 0.0
    span = (p.esc_max_us if d > 0 else p.esc_min_us) - p.esc_neutral_us  # ±400 µs
    x = (abs(d) - p.esc_deadband_us) / (abs(span) - p.esc_deadband_us)
    x = min(max(x, 0.0), 1.0)
    return math.copysign(p.thrust_max_n * x * x, d)  # F = sign(d) F_max x²


def _servo_curve(p: ActuatorParams, pulse_us: int) -> float | None:
    if not p.servo_signal_min_us <= pulse_us <= p.servo_signal_max_us:
        return None  # no valid signal
    pulse = min(max(pulse_us, p.servo_min_us), p.servo_max_us)
    return (pulse - p.servo_center_us) / p.servo_us_per_rad


def esc_thrust_command(params: ActuatorParams, pulse_us: int) -> float:
    """Steady thrust F_cmd [N] an ESC pulse of ``pulse_us`` (≥ 0) asks for, before the lag."""
    table = params.esc_table
    return table[pulse_us] if pulse_us < len(table) else 0.0


def servo_angle_command(params: ActuatorParams, pulse_us: int, held_rad: float) -> float:
    """Target angle [rad] of a servo pulse of ``pulse_us`` (≥ 0); ``held_rad`` if the pulse
    is no valid signal. The ankles' mechanical stop is applied by :func:`actuator_step`."""
    table = params.servo_table
    target = table[pulse_us] if pulse_us < len(table) else None
    return held_rad if target is None else target


@dataclass(frozen=True, slots=True)
class ActuatorState:
    """Thrusts, servo angles and the servos' held targets.

    ``servo_rad`` and ``servo_target_rad`` are indexed by servo (0..13 = PWM channels
    4..17): 0..3 the ankles γ1..γ4, 4..7 hips, 8..11 knees, 12..13 the lower shell.
    """

    thrust_n: tuple[float, ...] = (0.0,) * N_JETS  # [N] F1..F4
    servo_rad: tuple[float, ...] = (0.0,) * N_SERVOS  # [rad] current angles
    servo_target_rad: tuple[float, ...] = (0.0,) * N_SERVOS  # [rad] last valid targets

    def __post_init__(self) -> None:
        if len(self.thrust_n) != N_JETS:
            raise PlantParameterError("thrust_n", self.thrust_n, f"{N_JETS} thrusts [N]")
        if len(self.servo_rad) != N_SERVOS:
            raise PlantParameterError("servo_rad", self.servo_rad, f"{N_SERVOS} angles [rad]")
        if len(self.servo_target_rad) != N_SERVOS:
            raise PlantParameterError(
                "servo_target_rad", self.servo_target_rad, f"{N_SERVOS} angles [rad]"
            )

    @classmethod
    def holding(cls, servo_rad: Sequence[float]) -> ActuatorState:
        """Jets stopped, servos at rest at ``servo_rad`` (14 angles) and targeting them."""
        angles = tuple(float(a) for a in servo_rad)
        return cls((0.0,) * N_JETS, angles, angles)

    @property
    def ankle_rad(self) -> tuple[float, ...]:
        """γ1..γ4 [rad]."""
        return self.servo_rad[:N_JETS]


def _pulses(pulses_us: Sequence[int]) -> list[int]:
    if len(pulses_us) != N_PWM_CHANNELS:
        raise PlantInputError(
            "pulses_us", f"{len(pulses_us)} channels", f"{N_PWM_CHANNELS} pulse widths [µs]"
        )
    out = []
    for ch, p in enumerate(pulses_us):
        try:
            if isinstance(p, bool):
                raise TypeError
            v = operator.index(p)
        except TypeError:
            raise PlantInputError(f"pulses_us[{ch}]", p, "an integer width [µs]") from None
        if v < 0:
            raise PlantInputError(f"pulses_us[{ch}]", p, "a width ≥ 0 [µs] (0 = no pulse)")
        out.append(v)
    return out


def _dt(dt_us: int) -> float:
    if isinstance(dt_us, bool) or not isinstance(dt_us, int) or dt_us < 0:
        raise PlantInputError("dt_us", dt_us, "an integer duration ≥ 0 [µs]")
    return dt_us / 1_000_000


def _targets(p: ActuatorParams, state: ActuatorState, pulses: list[int]) -> list[float]:
    lim = p.ankle_limit_rad
    table = p.servo_table
    size = len(table)
    targets = list(state.servo_target_rad)  # held where there is no valid signal
    for i in range(N_SERVOS):
        pw = pulses[FIRST_SERVO_CHANNEL + i]
        t = table[pw] if pw < size else None
        if t is not None:
            targets[i] = t
    for i in range(N_JETS):
        targets[i] = min(max(targets[i], -lim), lim)  # ankle mechanical stop
    return targets


def _slew(angle: float, target: float, max_move: float) -> float:
    d = target - angle
    if d > max_move:
        return angle + max_move
    if d < -max_move:
        return angle - max_move
    return target


def actuator_step(
    params: ActuatorParams, state: ActuatorState, pulses_us: Sequence[int], dt_us: int
) -> ActuatorState:
    """Advance the actuators by ``dt_us`` with ``pulses_us`` (18 widths [µs]) held.

    Exact for pulses held over the interval: the thrust lag is integrated in closed form
    and the slew-limited servos move straight toward their targets.
    """
    p = params
    pulses = _pulses(pulses_us)
    dt_s = _dt(dt_us)
    decay = math.exp(-dt_s / p.thrust_tau_s)
    thrust = tuple(
        fc + (f - fc) * decay
        for f, fc in zip(
            state.thrust_n, (esc_thrust_command(p, pulses[ch]) for ch in CH_ESC), strict=True
        )
    )
    targets = _targets(p, state, pulses)
    max_move = p.servo_slew_rad_s * dt_s
    angles = tuple(_slew(a, t, max_move) for a, t in zip(state.servo_rad, targets, strict=True))
    return ActuatorState(thrust, angles, tuple(targets))


def actuator_wrench(params: ActuatorParams, state: ActuatorState) -> Tau:
    """τ = B(γ) F delivered by the actuators in ``state``: (τu, τw, τr)."""
    return thrust_geometry(state.thrust_n, state.ankle_rad, params.lever_arm_m)


def actuator_run(
    params: ActuatorParams,
    state: ActuatorState,
    pulses_us: Sequence[int],
    dt_us: int,
    n: int,
) -> tuple[ActuatorState, list[Tau]]:
    """``n`` substeps of :func:`actuator_step` and the τ after each (the plant's inner loop).

    Returns the final state and [τ after substep 1, ..., τ after substep n]. The hip, knee
    and shell servos, which do not enter τ, are moved once over n·dt (the same motion).
    """
    p = params
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise PlantInputError("n", n, "a substep count ≥ 0")
    pulses = _pulses(pulses_us)
    dt_s = _dt(dt_us)
    decay = math.exp(-dt_s / p.thrust_tau_s)
    esc = p.esc_table
    size = len(esc)
    fc1, fc2, fc3, fc4 = (esc[pw] if pw < size else 0.0 for pw in pulses[:N_JETS])
    f1, f2, f3, f4 = state.thrust_n
    targets = _targets(p, state, pulses)
    max_move = p.servo_slew_rad_s * dt_s
    t1, t2, t3, t4 = targets[:N_JETS]
    g1, g2, g3, g4 = state.servo_rad[:N_JETS]
    moving = g1 != t1 or g2 != t2 or g3 != t3 or g4 != t4
    cos, sin = math.cos, math.sin
    c1, c2, c3, c4 = cos(g1), cos(g2), cos(g3), cos(g4)
    s1, s2, s3, s4 = sin(g1), sin(g2), sin(g3), sin(g4)
    lever = p.lever_arm_m
    taus: list[Tau] = []
    for _ in range(n):
        f1 = fc1 + (f1 - fc1) * decay  # exact first-order lag
        f2 = fc2 + (f2 - fc2) * decay
        f3 = fc3 + (f3 - fc3) * decay
        f4 = fc4 + (f4 - fc4) * decay
        if moving:  # trig only while an ankle moves
            g1 = _slew(g1, t1, max_move)
            g2 = _slew(g2, t2, max_move)
            g3 = _slew(g3, t3, max_move)
            g4 = _slew(g4, t4, max_move)
            c1, c2, c3, c4 = cos(g1), cos(g2), cos(g3), cos(g4)
            s1, s2, s3, s4 = sin(g1), sin(g2), sin(g3), sin(g4)
            moving = g1 != t1 or g2 != t2 or g3 != t3 or g4 != t4
        # τ = B(γ) F, Eq. 2, as in _geometry (inlined: once per substep)
        h1, h2, h3, h4 = f1 * c1, f2 * c2, f3 * c3, f4 * c4
        taus.append(
            (
                -h1 + h2 + h3 - h4,
                -(f1 * s1 + f2 * s2 + f3 * s3 + f4 * s4),
                lever * (h1 - h2 + h3 - h4),
            )
        )
    others = tuple(
        _slew(a, t, max_move * n)
        for a, t in zip(state.servo_rad[N_JETS:], targets[N_JETS:], strict=True)
    )
    return ActuatorState((f1, f2, f3, f4), (g1, g2, g3, g4, *others), tuple(targets)), taus
