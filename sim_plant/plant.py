"""The simulated TASR: dynamics, disturbance and actuators advanced in integer time.

:class:`Plant` owns the simulated time (integer µs), the true state and the actuator
state. Two ways to drive it, each holding its input over ``duration_us`` and integrating
by RK4 substeps of ``substep_us`` (default 2,000 µs, even, dividing every duration):

- :meth:`Plant.step` - ideal actuators: the caller gives τ = (τu, τw, τr) directly (the
  saturated command; the plant applies it as given);
- :meth:`Plant.step_pwm` - the full chain: 18 pulse widths → ESC/servo dynamics per
  substep → τ = B(γ) F → dynamics. Within a substep τ is held at its value after the
  actuators' update for that substep.

After each step the plant reports what a LESO comparison needs at the tick: the applied
τ (the last substep's), Ω just before the tick, the true accelerations (u̇, ṙ, ẇ) (= s̈,
θ̈, z̈ of the three LESO channels) and the lumped terms f = accel - gain·τ, i.e.
f_u = a1 u_rel + a2 u_rel|u_rel| + Ωu with the PLANT's coefficients (a controller with
nominal coefficients sees u̇ - a3_nominal τu instead: compute it from ``accelerations``).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

from sim_plant._validate import integer
from sim_plant.actuators import ActuatorParams, ActuatorState, actuator_run, actuator_wrench
from sim_plant.disturbances import Disturbance, NoDisturbance
from sim_plant.dynamics import Accel, Omega, PlantState, Tau, accelerations, integrate
from sim_plant.errors import PlantInputError, PlantParameterError
from sim_plant.params import PlantParams

DEFAULT_SUBSTEP_US = 2_000  # [µs] RK4 substep, 10 per 20 ms control tick
US_PER_S = 1_000_000  # [µs/s]


@dataclass(frozen=True, slots=True)
class PlantTruth:
    """Everything true about the plant at one instant (for recording and comparisons)."""

    t_us: int  # [µs]
    state: PlantState
    tau: Tau  # (τu [N], τw [N], τr [N·m]) applied over the last substep
    omega: Omega  # (Ωu, Ωr, Ωw) [m/s², rad/s², m/s²] just before t_us
    accel: Accel  # (u̇ [m/s²], ṙ [rad/s²], ẇ [m/s²]) at t_us
    lumped: Accel  # (f_u, f_r, f_w) = accel - (a3 τu, b3 τr, c3 τw)


def _initial_state(initial: PlantState | Sequence[float]) -> PlantState:
    if isinstance(initial, PlantState):
        state = initial
    else:
        if isinstance(initial, str) or len(initial) != 4:
            raise PlantParameterError("initial", initial, "a PlantState or a pose (x, y, z, θ)")
        state = PlantState.at_rest(*initial)
    for name in ("x", "y", "z", "theta", "u", "r", "w"):
        v = getattr(state, name)
        if not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise PlantParameterError(f"initial.{name}", v, "a finite number")
    return state


class Plant:
    """The simulated robot in still water or under a disturbance (see the module doc)."""

    def __init__(
        self,
        params: PlantParams | None = None,
        initial: PlantState | Sequence[float] = (0.0, 0.0, 0.0, 0.0),
        disturbance: Disturbance | None = None,
        *,
        substep_us: int = DEFAULT_SUBSTEP_US,
        actuator_params: ActuatorParams | None = None,
        actuators: ActuatorState | None = None,
        t0_us: int = 0,
    ) -> None:
        """``initial`` is a full :class:`PlantState` or a pose (x, y, z, θ) at rest."""
        self.params = params if params is not None else PlantParams()
        if not isinstance(self.params, PlantParams):
            raise PlantParameterError("params", params, "a PlantParams")
        self.disturbance = disturbance if disturbance is not None else NoDisturbance()
        if not isinstance(self.disturbance, Disturbance):
            raise PlantParameterError("disturbance", disturbance, "a Disturbance or None")
        self.substep_us = integer("substep_us", substep_us, 2)
        if self.substep_us % 2:
            raise PlantParameterError(
                "substep_us", substep_us, "an even number of µs (the RK4 midpoint is whole µs)"
            )
        self.actuator_params = actuator_params if actuator_params is not None else ActuatorParams()
        self._actuators = actuators if actuators is not None else ActuatorState()
        self._t_us = integer("t0_us", t0_us, 0)
        self._state = _initial_state(initial)
        self._h_s = self.substep_us / US_PER_S  # [s]
        self._tau: Tau = (0.0, 0.0, 0.0)
        f = self.disturbance.forcing(self._t_us, self.substep_us, 1)[0]
        self._omega: Omega = (f.omega_u0, f.omega_r0, f.omega_w0)
        self._water = (f.current_x, f.current_y, f.current_z)

    @property
    def t_us(self) -> int:
        """Simulated time [µs]."""
        return self._t_us

    @property
    def state(self) -> PlantState:
        """True state at :attr:`t_us`."""
        return self._state

    @property
    def actuators(self) -> ActuatorState:
        """Actuator state (advanced by :meth:`step_pwm` only)."""
        return self._actuators

    @property
    def tau(self) -> Tau:
        """(τu, τw, τr) applied over the last substep."""
        return self._tau

    @property
    def omega(self) -> Omega:
        """(Ωu, Ωr, Ωw) just before :attr:`t_us` (at t0 before the first step)."""
        return self._omega

    @property
    def accelerations(self) -> Accel:
        """True (u̇, ṙ, ẇ) at :attr:`t_us` with the last τ and Ω."""
        return accelerations(self.params, self._state, self._tau, self._omega, self._water)

    @property
    def lumped(self) -> Accel:
        """(f_u, f_r, f_w) = (u̇ - a3 τu, ṙ - b3 τr, ẇ - c3 τw): damping + Ω, plant's own
        coefficients."""
        p = self.params
        du, dr, dw = self.accelerations
        tau_u, tau_w, tau_r = self._tau
        return (du - p.a3 * tau_u, dr - p.b3 * tau_r, dw - p.c3 * tau_w)

    def truth(self) -> PlantTruth:
        """Snapshot of the truth at :attr:`t_us`."""
        return PlantTruth(
            self._t_us, self._state, self._tau, self._omega, self.accelerations, self.lumped
        )

    def _substeps(self, duration_us: int) -> int:
        if type(duration_us) is int and duration_us > 0 and not duration_us % self.substep_us:
            return duration_us // self.substep_us  # the usual call, checked at once
        if (
            isinstance(duration_us, bool)
            or not isinstance(duration_us, int)
            or duration_us <= 0
            or duration_us % self.substep_us
        ):
            raise PlantInputError(
                "duration_us",
                duration_us,
                f"a positive multiple of the substep ({self.substep_us} µs)",
            )
        return duration_us // self.substep_us

    def _advance(self, taus: Sequence[Tau], n: int) -> PlantState:
        forcings = self.disturbance.forcing(self._t_us, self.substep_us, n)
        self._state = integrate(self.params, self._state, taus, forcings, self._h_s)
        self._t_us += n * self.substep_us
        last = forcings[-1]
        self._omega = (last.omega_u1, last.omega_r1, last.omega_w1)
        self._water = (last.current_x, last.current_y, last.current_z)
        self._tau = taus[-1]
        return self._state

    def step(self, tau_u: float, tau_w: float, tau_r: float, duration_us: int) -> PlantState:
        """Hold τ = (τu [N], τw [N], τr [N·m]) for ``duration_us``; return the new state."""
        n = self._substeps(duration_us)
        if not (
            type(tau_u) is float
            and type(tau_w) is float
            and type(tau_r) is float
            and math.isfinite(tau_u + tau_w + tau_r)
        ):  # anything but three finite floats is looked at one by one
            for name, v in (("tau_u", tau_u), ("tau_w", tau_w), ("tau_r", tau_r)):
                if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                    raise PlantInputError(name, v, "a finite number")
        tau: Tau = (float(tau_u), float(tau_w), float(tau_r))
        return self._advance([tau] * n, n)

    def step_pwm(self, pulses_us: Sequence[int], duration_us: int) -> PlantState:
        """Hold 18 PWM pulse widths [µs] for ``duration_us`` through the actuator models."""
        n = self._substeps(duration_us)
        self._actuators, taus = actuator_run(
            self.actuator_params, self._actuators, pulses_us, self.substep_us, n
        )
        return self._advance(taus, n)

    def actuator_wrench(self) -> Tau:
        """τ the actuators deliver in their current state."""
        return actuator_wrench(self.actuator_params, self._actuators)
