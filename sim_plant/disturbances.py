"""Disturbances acting on the plant: additive accelerations Ω and a water current V.

A disturbance contributes two functions of time, in the units the dynamics take
directly (SPEC §1, Eq. 41):

- ``omega(t_us)`` → (Ωu, Ωr, Ωw) in ACCELERATION units (m/s², rad/s², m/s²), added to
  u̇, ṙ, ẇ. (Read as forces, Eq. 48's β = 5 would exceed the thrust bound.)
- ``water_velocity(t_us)`` → (Vx, Vy, Vz) [m/s], a world-frame current. It is the
  state-dependent part: the dynamics apply damping to the velocity relative to the water,
  u_rel = u - (Vx cos θ + Vy sin θ), w_rel = w - Vz (see :mod:`sim_plant.dynamics`).

The integrator asks for :meth:`Disturbance.forcing` once per plant step: the stage values
of every RK4 substep. Disturbances held on their own grid (:class:`GaussMarkov`) give at
the substep end their left limit, so a switch on a substep boundary lands between
substeps; continuous ones give the plain value.

Time is integer microseconds from the run's start (t ≥ 0); substeps must have an even
length so that the RK4 midpoint is a whole microsecond.
"""

from __future__ import annotations

import math
import operator
from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence

import numpy as np

from sim_plant._validate import finite, integer, non_negative, positive
from sim_plant.dynamics import ZERO_FORCING, Omega, SubstepForcing, Velocity3, make_forcing
from sim_plant.errors import PlantInputError, PlantParameterError

US_PER_S = 1_000_000  # [µs/s]
EQ48_PERIOD_S = 150.0  # [s] period of sin(πt/75)
GAUSS_MARKOV_BLOCK = 256  # [updates] noise drawn per generator call (fixes the stream)

_ZERO3: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _check_time(t_us: int) -> None:
    if isinstance(t_us, bool) or not isinstance(t_us, int) or t_us < 0:
        raise PlantInputError("t_us", t_us, "an integer time ≥ 0 [µs]")


def _check_substeps(t0_us: int, h_us: int, n: int) -> None:
    if (
        type(t0_us) is int
        and type(h_us) is int
        and type(n) is int
        and t0_us >= 0
        and h_us > 0
        and not h_us % 2
        and n >= 0
    ):
        return  # the usual call, checked at once
    if isinstance(t0_us, bool) or not isinstance(t0_us, int) or t0_us < 0:
        raise PlantInputError("t0_us", t0_us, "an integer time ≥ 0 [µs]")
    if isinstance(h_us, bool) or not isinstance(h_us, int) or h_us <= 0 or h_us % 2:
        raise PlantInputError("h_us", h_us, "a positive even integer substep [µs]")
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise PlantInputError("n", n, "a substep count ≥ 0")


class Disturbance(ABC):
    """Interface of every disturbance (see the module docstring)."""

    @abstractmethod
    def omega(self, t_us: int) -> Omega:
        """(Ωu [m/s²], Ωr [rad/s²], Ωw [m/s²]) at ``t_us``."""

    def omega_before(self, t_us: int) -> Omega:
        """Left limit of Ω at ``t_us`` (equal to :meth:`omega` where Ω is continuous)."""
        return self.omega(t_us)

    def water_velocity(self, t_us: int) -> Velocity3:
        """World-frame current (Vx, Vy, Vz) [m/s] at ``t_us``; zero unless overridden."""
        return _ZERO3

    def forcing(self, t0_us: int, h_us: int, n: int) -> list[SubstepForcing]:
        """Stage values of ``n`` RK4 substeps of ``h_us`` starting at ``t0_us``."""
        _check_substeps(t0_us, h_us, n)
        half = h_us // 2
        out = []
        for i in range(n):
            t = t0_us + i * h_us
            out.append(
                SubstepForcing(
                    *self.omega(t),
                    *self.omega(t + half),
                    *self.omega_before(t + h_us),
                    *self.water_velocity(t + half),
                )
            )
        return out


class NoDisturbance(Disturbance):
    """Still water, Ω = 0."""

    def omega(self, t_us: int) -> Omega:
        """Zero."""
        return _ZERO3

    def forcing(self, t0_us: int, h_us: int, n: int) -> list[SubstepForcing]:
        """``n`` zero forcings."""
        _check_substeps(t0_us, h_us, n)
        return [ZERO_FORCING] * n


class Eq48Disturbance(Disturbance):
    """The paper's test disturbance, Eq. 48, in acceleration units (t in seconds)::

    Ωu = β sin(πt/75)    Ωr = 0.1 β sin(πt/75)    Ωw = β sin(πt/75)
    """

    def __init__(self, beta: float) -> None:
        self.beta = finite("beta", beta)  # [m/s²] amplitude (the yaw channel takes 0.1 β)

    def _shape(self, t_us: int) -> float:
        return math.sin(math.pi * (t_us / US_PER_S) / 75.0)  # Eq. 48

    def omega(self, t_us: int) -> Omega:
        """Eq. 48 at ``t_us``."""
        s = self.beta * self._shape(t_us)
        return (s, 0.1 * s, s)

    def forcing(self, t0_us: int, h_us: int, n: int) -> list[SubstepForcing]:
        """Stage values, each sine evaluated once (substep ends are shared)."""
        _check_substeps(t0_us, h_us, n)
        half = h_us // 2
        b = self.beta
        s = [b * self._shape(t0_us + j * half) for j in range(2 * n + 1)]
        return [
            make_forcing(
                (
                    s[2 * i],
                    0.1 * s[2 * i],
                    s[2 * i],
                    s[2 * i + 1],
                    0.1 * s[2 * i + 1],
                    s[2 * i + 1],
                    s[2 * i + 2],
                    0.1 * s[2 * i + 2],
                    s[2 * i + 2],
                    0.0,
                    0.0,
                    0.0,
                )
            )
            for i in range(n)
        ]


class ConstantCurrent(Disturbance):
    """A uniform, steady world-frame water current (Vx, Vy, Vz) [m/s].

    Modelled as relative-velocity damping: surge damping acts on u_rel = u - (Vx cos θ +
    Vy sin θ), heave damping on w_rel = w - Vz, so the steady ground speed shifts by the
    current's component along the heading. The component across the heading
    (-Vx sin θ + Vy cos θ) is NOT represented: the 3-DOF model has no sway, so the robot
    is not carried sideways. Yaw is unaffected (a uniform current exerts no moment here).
    """

    def __init__(self, vx: float, vy: float, vz: float = 0.0) -> None:
        self.velocity: Velocity3 = (
            finite("vx", vx),  # [m/s]
            finite("vy", vy),  # [m/s]
            finite("vz", vz),  # [m/s] up
        )

    def omega(self, t_us: int) -> Omega:
        """Zero: a current acts only through the damping."""
        return _ZERO3

    def water_velocity(self, t_us: int) -> Velocity3:
        """The constant current."""
        return self.velocity

    def forcing(self, t0_us: int, h_us: int, n: int) -> list[SubstepForcing]:
        """``n`` identical forcings carrying the current."""
        _check_substeps(t0_us, h_us, n)
        vx, vy, vz = self.velocity
        return [SubstepForcing(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, vx, vy, vz)] * n


def _per_channel(name: str, value: float | Sequence[float]) -> tuple[float, float, float]:
    if isinstance(value, Sequence) and not isinstance(value, str):
        if len(value) != 3:
            raise PlantParameterError(name, value, "one number or three (surge, yaw, heave)")
        return (value[0], value[1], value[2])
    return (value, value, value)  # each one checked by the caller


class GaussMarkov(Disturbance):
    """First-order Gauss–Markov acceleration disturbance, independent per channel.

    On its own grid t_k = k T (T = ``update_period_us``)::

        b_{k+1} = e^{-T/τc} b_k + σ sqrt(1 - e^{-2T/τc}) n_k,    n_k ~ N(0, 1)

    started in its stationary law, b_0 = σ n_0, so its std is σ at every k. Ω(t) = b_k on
    [t_k, t_{k+1}) (held), whatever the integrator's substep: a realization depends only
    on the seed and the parameters. Noise comes from ``numpy.random.default_rng(seed)``
    in blocks of 256 updates × 3 channels (surge, yaw, heave). Values are kept once
    generated, so any past time can be queried again.

    ``sigma`` [m/s², rad/s², m/s²] and ``tau_c_s`` [s] take one number for all three
    channels or a (surge, yaw, heave) triple.
    """

    def __init__(
        self,
        sigma: float | Sequence[float],
        tau_c_s: float | Sequence[float],
        seed: int,
        update_period_us: int = 20_000,
    ) -> None:
        sig = _per_channel("sigma", sigma)
        tc = _per_channel("tau_c_s", tau_c_s)
        self.sigma = tuple(non_negative(f"sigma[{i}]", v) for i, v in enumerate(sig))
        self.tau_c_s = tuple(positive(f"tau_c_s[{i}]", v) for i, v in enumerate(tc))
        self.seed = integer("seed", seed, 0)
        self.update_period_us = integer("update_period_us", update_period_us, 1)
        period_s = self.update_period_us / US_PER_S  # [s] T
        self._phi = tuple(math.exp(-period_s / t) for t in self.tau_c_s)  # e^{-T/τc}
        self._q = tuple(
            s * math.sqrt(1.0 - p * p) for s, p in zip(self.sigma, self._phi, strict=True)
        )  # σ sqrt(1 - e^{-2T/τc})
        self._rng = np.random.default_rng(self.seed)
        self._values: list[Omega] = []  # b_k, k = 0 .. len - 1

    def _extend(self) -> None:
        noise = self._rng.standard_normal((GAUSS_MARKOV_BLOCK, 3)).tolist()
        pu, pr, pw = self._phi
        qu, qr, qw = self._q
        values = self._values
        start = 0
        if not values:
            su, sr, sw = self.sigma
            n0 = noise[0]
            values.append((su * n0[0], sr * n0[1], sw * n0[2]))  # stationary start
            start = 1
        bu, br, bw = values[-1]
        for nu, nr, nw in noise[start:]:
            bu = pu * bu + qu * nu
            br = pr * br + qr * nr
            bw = pw * bw + qw * nw
            values.append((bu, br, bw))

    def value(self, k: int) -> Omega:
        """b_k, the value held on [k T, (k + 1) T)."""
        if k < 0:
            raise PlantInputError("k", k, "a grid index ≥ 0")
        while k >= len(self._values):
            self._extend()
        return self._values[k]

    def forcing(self, t0_us: int, h_us: int, n: int) -> list[SubstepForcing]:
        """Stage values b(t0), b(t0 + h/2), b(t0 + h⁻) of each substep."""
        _check_substeps(t0_us, h_us, n)
        if n == 0:
            return []
        period = self.update_period_us
        half = h_us // 2
        self.value((t0_us + n * h_us - 1) // period)  # generate up to the last one needed
        values = self._values
        out = []
        for i in range(n):
            t = t0_us + i * h_us
            b0 = values[t // period]
            bm = values[(t + half) // period]
            b1 = values[(t + h_us - 1) // period]
            out.append(make_forcing((*b0, *bm, *b1, 0.0, 0.0, 0.0)))
        return out

    def omega(self, t_us: int) -> Omega:
        """b_k with k = ⌊t / T⌋."""
        _check_time(t_us)
        return self.value(t_us // self.update_period_us)

    def omega_before(self, t_us: int) -> Omega:
        """b_k held just before ``t_us``: k = ⌈t / T⌉ - 1 (b_0 at t = 0)."""
        _check_time(t_us)
        return self.value(max(t_us - 1, 0) // self.update_period_us)


class Sum(Disturbance):
    """Several disturbances acting together: Ω and V add."""

    def __init__(self, *parts: Disturbance) -> None:
        for i, part in enumerate(parts):
            if not isinstance(part, Disturbance):
                raise PlantParameterError(f"parts[{i}]", part, "a Disturbance")
        self.parts: tuple[Disturbance, ...] = parts

    def omega(self, t_us: int) -> Omega:
        """Sum of the parts' Ω."""
        return _add(part.omega(t_us) for part in self.parts)

    def omega_before(self, t_us: int) -> Omega:
        """Sum of the parts' left limits."""
        return _add(part.omega_before(t_us) for part in self.parts)

    def water_velocity(self, t_us: int) -> Velocity3:
        """Sum of the parts' currents."""
        return _add(part.water_velocity(t_us) for part in self.parts)

    def forcing(self, t0_us: int, h_us: int, n: int) -> list[SubstepForcing]:
        """Element-wise sum of the parts' forcings (each part's own stage rules)."""
        _check_substeps(t0_us, h_us, n)
        if not self.parts:
            return [ZERO_FORCING] * n
        lists = [part.forcing(t0_us, h_us, n) for part in self.parts]
        total = lists[0]
        for other in lists[1:]:
            total = [
                make_forcing(map(operator.add, a, b)) for a, b in zip(total, other, strict=True)
            ]
        return total


def _add(triples: Iterable[tuple[float, float, float]]) -> tuple[float, float, float]:
    tu = tr = tw = 0.0
    for a, b, c in triples:
        tu += a
        tr += b
        tw += c
    return (tu, tr, tw)
