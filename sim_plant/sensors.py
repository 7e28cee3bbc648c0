"""Sensor models: global position fix, pressure (depth) sensor, IMU yaw and yaw rate, DVL.

Each sensor samples the true state on its own grid t_k = offset + k · period, adds
seeded Gaussian noise, quantizes, and delivers the reading ``latency_us`` later. The
defaults (period 20,000 µs, noise 0, quantization 0, latency 0) make an ideal sensor.

``sample(t_us, truth)`` is called with the truth at ``t_us`` (times non-decreasing): if a
grid instant has been reached (t_us ≥ t_k) the sensor measures ``truth`` and stamps the
reading with ``t_us``; it returns the newest reading whose delivery time (measurement
time + latency) is ≤ ``t_us``, or ``None`` when nothing new arrived. Call it at least at
every grid instant (e.g. every plant step) for exact timing; when calls are sparser,
skipped instants are not back-filled and readings that arrive together are reduced to
the newest one (the older are counted in ``dropped``).

Noise comes from ``numpy.random.default_rng(seed)``, drawn only when a sample is taken
and only for channels with non-zero noise, so a run repeats for a seed.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

import numpy as np

from sim_plant._validate import integer, non_negative, positive
from sim_plant.dynamics import PlantState
from sim_plant.errors import PlantInputError

WATER_DENSITY_KG_M3 = 1000.0  # [kg/m³] ρ, fresh water
GRAVITY_M_S2 = 9.81  # [m/s²] g
ATMOSPHERE_PA = 101_325.0  # [Pa] surface pressure


def wrap_angle(a: float) -> float:
    """``a`` wrapped to (-π, π]."""
    return a - 2.0 * math.pi * math.ceil((a - math.pi) / (2.0 * math.pi))


def quantize(v: float, step: float) -> float:
    """``v`` rounded to the nearest multiple of ``step`` (``step`` = 0, ``v`` not a number,
    or a step so fine that the count of steps overflows: unchanged — a NaN reading stays
    NaN for the node to flag)."""
    steps = v / step if step > 0.0 else math.inf
    return step * round(steps) if math.isfinite(steps) else v


def depth_to_pressure_pa(depth_m: float, atmosphere_pa: float = ATMOSPHERE_PA) -> float:
    """Absolute pressure [Pa] at ``depth_m`` below the surface: p_atm + ρ g d."""
    return atmosphere_pa + WATER_DENSITY_KG_M3 * GRAVITY_M_S2 * depth_m


def pressure_to_depth_m(pressure_pa: float, atmosphere_pa: float = ATMOSPHERE_PA) -> float:
    """Inverse of :func:`depth_to_pressure_pa`."""
    return (pressure_pa - atmosphere_pa) / (WATER_DENSITY_KG_M3 * GRAVITY_M_S2)


@dataclass(frozen=True, slots=True)
class SensorParams:
    """Timing and error model of one sensor (noise and step in the reading's unit)."""

    period_us: int = 20_000  # [µs] sample period
    noise_std: float = 0.0  # [reading unit] std of additive white Gaussian noise
    quantization: float = 0.0  # [reading unit] resolution, 0 = continuous
    latency_us: int = 0  # [µs] from measurement to delivery
    offset_us: int = 0  # [µs] phase of the sample grid, in [0, period)

    def __post_init__(self) -> None:
        integer("period_us", self.period_us, 1)
        integer("latency_us", self.latency_us, 0)
        integer("offset_us", self.offset_us, 0, self.period_us - 1)
        object.__setattr__(self, "noise_std", non_negative("noise_std", self.noise_std))
        object.__setattr__(self, "quantization", non_negative("quantization", self.quantization))


@dataclass(frozen=True, slots=True)
class PositionReading:
    """Global locating system fix."""

    t_us: int  # [µs] measurement time
    x: float  # [m]
    y: float  # [m]


@dataclass(frozen=True, slots=True)
class DepthReading:
    """Pressure-sensor reading, given as z, depth and absolute pressure."""

    t_us: int  # [µs] measurement time
    z: float  # [m] z up
    depth: float  # [m] -z
    pressure_pa: float  # [Pa] absolute, p_atm + ρ g depth (no free surface: may be < p_atm)


@dataclass(frozen=True, slots=True)
class ImuReading:
    """IMU heading (and optionally yaw rate)."""

    t_us: int  # [µs] measurement time
    yaw: float  # [rad] in (-π, π]
    yaw_rate: float | None  # [rad/s] None when the IMU is set not to report it


@dataclass(frozen=True, slots=True)
class DvlReading:
    """Doppler velocity log (bottom track): body velocities over ground."""

    t_us: int  # [µs] measurement time
    u: float  # [m/s] surge (body)
    w: float  # [m/s] heave (z up)


R = TypeVar("R")
R_co = TypeVar("R_co", covariant=True)


class Sensor(Protocol[R_co]):
    """Anything that samples like a sensor (the models below, or a wrapped one)."""

    def sample(self, t_us: int, truth: PlantState) -> R_co | None:
        """Newest reading delivered by ``t_us``, or None."""
        ...


class _SampledSensor(ABC, Generic[R]):
    """Sample grid, latency queue and seeded noise shared by the sensors."""

    def __init__(self, params: SensorParams | None = None, seed: int = 0) -> None:
        self.params = params if params is not None else SensorParams()
        self.seed = integer("seed", seed, 0)
        self._rng = np.random.default_rng(self.seed)
        self._next_us = self.params.offset_us
        self._last_call_us: int | None = None
        self._queue: deque[tuple[int, R]] = deque()
        self.dropped = 0  # readings superseded before they were returned

    def _noise(self, std: float) -> float:
        return float(self._rng.normal(0.0, std)) if std > 0.0 else 0.0

    @abstractmethod
    def _measure(self, t_us: int, truth: PlantState) -> R:
        """One reading of ``truth`` taken at ``t_us``."""

    def sample(self, t_us: int, truth: PlantState) -> R | None:
        """Newest reading delivered by ``t_us``, or None (see the module docstring)."""
        if isinstance(t_us, bool) or not isinstance(t_us, int):
            raise PlantInputError("t_us", t_us, "an integer time [µs]")
        if self._last_call_us is not None and t_us < self._last_call_us:
            raise PlantInputError("t_us", t_us, f"a time ≥ the previous {self._last_call_us}")
        self._last_call_us = t_us
        p = self.params
        if t_us >= self._next_us:
            self._queue.append((t_us + p.latency_us, self._measure(t_us, truth)))
            k = (t_us - p.offset_us) // p.period_us + 1
            self._next_us = p.offset_us + k * p.period_us
        out: R | None = None
        while self._queue and self._queue[0][0] <= t_us:
            if out is not None:
                self.dropped += 1
            out = self._queue.popleft()[1]
        return out


class PositionFix(_SampledSensor[PositionReading]):
    """Global locating system: x, y [m], the same noise and resolution on both axes."""

    def _measure(self, t_us: int, truth: PlantState) -> PositionReading:
        p = self.params
        x = quantize(truth.x + self._noise(p.noise_std), p.quantization)
        y = quantize(truth.y + self._noise(p.noise_std), p.quantization)
        return PositionReading(t_us, x, y)


class DepthSensor(_SampledSensor[DepthReading]):
    """Pressure sensor: noise and resolution apply to the depth in metres; the pressure is
    derived from the reported depth (ρ = 1000 kg/m³, g = 9.81 m/s²)."""

    def __init__(
        self,
        params: SensorParams | None = None,
        seed: int = 0,
        atmosphere_pa: float = ATMOSPHERE_PA,
    ) -> None:
        super().__init__(params, seed)
        self.atmosphere_pa = positive("atmosphere_pa", atmosphere_pa)  # [Pa]

    def _measure(self, t_us: int, truth: PlantState) -> DepthReading:
        p = self.params
        depth = quantize(-truth.z + self._noise(p.noise_std), p.quantization)
        z = -depth if depth != 0.0 else 0.0
        return DepthReading(t_us, z, depth, depth_to_pressure_pa(depth, self.atmosphere_pa))


class Imu(_SampledSensor[ImuReading]):
    """Heading sensor: yaw wrapped to (-π, π] (the firmware unwraps it), and optionally
    the yaw rate r with its own noise and resolution.

    Yaw: wrap(quantize(wrap(θ + n))); the second wrap only matters when quantization
    rounds a value next to ±π past π.
    """

    def __init__(
        self,
        params: SensorParams | None = None,
        seed: int = 0,
        yaw_rate: bool = False,
        rate_noise_std: float = 0.0,
        rate_quantization: float = 0.0,
    ) -> None:
        super().__init__(params, seed)
        self.yaw_rate = bool(yaw_rate)
        self.rate_noise_std = non_negative("rate_noise_std", rate_noise_std)  # [rad/s]
        self.rate_quantization = non_negative("rate_quantization", rate_quantization)  # [rad/s]

    def _measure(self, t_us: int, truth: PlantState) -> ImuReading:
        p = self.params
        yaw = wrap_angle(
            quantize(wrap_angle(truth.theta + self._noise(p.noise_std)), p.quantization)
        )
        rate = None
        if self.yaw_rate:
            rate = quantize(truth.r + self._noise(self.rate_noise_std), self.rate_quantization)
        return ImuReading(t_us, yaw, rate)


class Dvl(_SampledSensor[DvlReading]):
    """Doppler velocity log in bottom-track mode: the body velocities over ground u (surge)
    and w (heave, z up), the same noise and resolution on both axes (the plant has no sway).
    The BSC baseline's velocity feedback (with the IMU's yaw rate)."""

    def _measure(self, t_us: int, truth: PlantState) -> DvlReading:
        p = self.params
        u = quantize(truth.u + self._noise(p.noise_std), p.quantization)
        w = quantize(truth.w + self._noise(p.noise_std), p.quantization)
        return DvlReading(t_us, u, w)
