"""Where faults act: thin wrappers around the world's ports, sensors, clock and plant.

Each wrapper passes everything through unchanged until a fault attaches to it; then the
fault changes what crosses it, inside its window only. They sit on the emulator's side of
the firmware's HAL: the firmware sees a fault only through its inputs.

- :class:`FaultySensor`: a sensor whose readings the sensor faults change;
- :class:`FaultyUart`: the Jetson's end of the UART (outage, byte loss, bit errors, replay);
- :class:`FaultyCanPort`: a plant node's CAN port (bus-off, a dead node, garbage values);
- :class:`FaultyClock`: the Jetson's clock (offset, drift);
- :class:`PlantHook`: the inputs the actuators hold over each plant step (dead or weak jets,
  a stuck servo, a dead actuator node) and plant changes mid-run;
- :class:`FaultDisturbance`: disturbances a fault adds to the plant's.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

import numpy as np

from firmware_py.stm32.hal import CanPort, Clock, SerialPort
from protocols.frames import CanFrame
from sim_plant.disturbances import Disturbance
from sim_plant.dynamics import Omega, PlantState, Velocity3

R = TypeVar("R")
R_co = TypeVar("R_co", covariant=True)
Tau = tuple[float, float, float]


@dataclass(eq=False)
class Window:
    """[start_us, end_us) of one fault; ``end_us`` None: to the end of the run.

    The end moves when a ground station clears the fault (FAILURE_TYPE_OK).
    """

    start_us: int  # [µs]
    end_us: int | None  # [µs] exclusive

    def active(self, t_us: int) -> bool:
        """True while the fault acts at ``t_us``."""
        return t_us >= self.start_us and (self.end_us is None or t_us < self.end_us)

    def close(self, t_us: int) -> None:
        """End the window at ``t_us`` (no effect on one that already ended)."""
        if self.end_us is None or self.end_us > t_us:
            self.end_us = max(t_us, self.start_us)


class ReadingFault(Protocol[R]):
    """A fault on a sensor's readings: the reading at ``t_us`` (None: nothing new)."""

    def apply(self, t_us: int, reading: R | None) -> R | None: ...


class _Sampler(Protocol[R_co]):
    def sample(self, t_us: int, truth: PlantState) -> R_co | None: ...


class FaultySensor(Generic[R]):
    """A sensor whose readings pass through the faults attached to it, in order."""

    def __init__(self, inner: _Sampler[R]) -> None:
        self.inner = inner
        self.faults: list[ReadingFault[R]] = []

    def sample(self, t_us: int, truth: PlantState) -> R | None:
        """The inner sensor's reading, changed by every attached fault."""
        reading = self.inner.sample(t_us, truth)
        for fault in self.faults:
            reading = fault.apply(t_us, reading)
        return reading


class UartFault(Protocol):
    """A fault on the Jetson's UART: what is written and what is read at ``t_us``."""

    def on_write(self, t_us: int, data: bytes) -> bytes: ...
    def on_read(self, t_us: int, data: bytes) -> bytes: ...


class FaultyUart(SerialPort):
    """The Jetson's UART end; attached faults change the bytes each way.

    A write always reports the caller's bytes as sent when the line took what the faults
    left of them (the sender cannot see a byte lost on the wire).
    """

    def __init__(self, inner: SerialPort, clock: Clock) -> None:
        self.inner = inner
        self.clock = clock
        self.faults: list[UartFault] = []

    def write(self, data: bytes) -> int:
        """Write through the faults; the count the sender sees."""
        if not self.faults:
            return self.inner.write(data)
        now = self.clock.micros()
        out = data
        for fault in self.faults:
            out = fault.on_write(now, out)
        if not out:
            return len(data)
        sent = self.inner.write(out)
        return max(0, len(data) - (len(out) - sent))

    def read(self, max_bytes: int = 4096) -> bytes:
        """Read through the faults."""
        data = self.inner.read(max_bytes)
        if self.faults:
            now = self.clock.micros()
            for fault in self.faults:
                data = fault.on_read(now, data)
        return data


class CanPortFault(Protocol):
    """A fault on a plant node's CAN port: the frame sent (None: not sent), the frame read
    (None: lost)."""

    def on_send(self, t_us: int, arbitration_id: int, data: bytes) -> bytes | None: ...
    def on_recv(self, t_us: int, frame: CanFrame) -> CanFrame | None: ...


class FaultyCanPort(CanPort):
    """A plant node's CAN port with the faults attached to it."""

    def __init__(self, inner: CanPort, clock: Clock) -> None:
        self.inner = inner
        self.clock = clock
        self.faults: list[CanPortFault] = []

    def send(self, arbitration_id: int, data: bytes) -> bool:
        """Send through the faults (a frame a fault swallows reports as refused)."""
        if self.faults:
            now = self.clock.micros()
            out: bytes | None = data
            for fault in self.faults:
                if out is None:
                    break
                out = fault.on_send(now, arbitration_id, out)
            if out is None:
                return False
            data = out
        return self.inner.send(arbitration_id, data)

    def recv(self) -> CanFrame | None:
        """The next frame that survives the faults (the lost ones are read and dropped)."""
        while (frame := self.inner.recv()) is not None:
            if not self.faults:
                return frame
            now = self.clock.micros()
            kept: CanFrame | None = frame
            for fault in self.faults:
                if kept is None:
                    break
                kept = fault.on_recv(now, kept)
            if kept is not None:
                return kept
        return None


class ClockFault(Protocol):
    """A fault on the Jetson's clock: the error [µs] it adds at true time ``t_us``."""

    def offset_us(self, t_us: int) -> int: ...


class FaultyClock(Clock):
    """The Jetson's clock: the world's time plus the attached faults' errors."""

    def __init__(self, inner: Clock) -> None:
        self.inner = inner
        self.faults: list[ClockFault] = []

    def micros(self) -> int:
        """[µs] what the Jetson reads (never negative)."""
        t = self.inner.micros()
        return max(0, t + sum(f.offset_us(t) for f in self.faults))


class Stm32Clock(Clock):
    """The firmware's clock when its ticks may overrun: the first read at an instant (the
    tick's start) gives the time, later reads at that instant add ``stretch_us``, the
    tick's length (lockstep runs a tick at one instant of virtual time)."""

    def __init__(self, inner: Clock) -> None:
        self.inner = inner
        self.stretch_us = 0  # [µs] how long the running tick takes
        self._instant: int | None = None

    def micros(self) -> int:
        """[µs] the time the firmware reads."""
        t = self.inner.micros()
        if t != self._instant:
            self._instant = t
            return t
        return t + self.stretch_us


class StepFault(Protocol):
    """A fault on the plant's inputs over one integration interval starting at ``t_us``.

    Called before every plant step, and again for the τ acting now: it must give the same
    answer for the same time (a fault that captures a value captures it once).
    """

    def inputs(
        self, t_us: int, pulses: tuple[int, ...], tau: Tau
    ) -> tuple[tuple[int, ...], Tau]: ...


class PlantHook:
    """The plant node's step hook: every attached fault changes the held inputs, in order."""

    def __init__(self) -> None:
        self.faults: list[StepFault] = []

    def __call__(self, t_us: int, pulses: tuple[int, ...], tau: Tau) -> tuple[tuple[int, ...], Tau]:
        """The pulses and τ the actuators hold from ``t_us``."""
        for fault in self.faults:
            pulses, tau = fault.inputs(t_us, pulses, tau)
        return pulses, tau


_ZERO3 = (0.0, 0.0, 0.0)


class FaultDisturbance(Disturbance):
    """Ω and current that faults add, each over its own window (zero outside)."""

    def __init__(self) -> None:
        self.omegas: list[tuple[Window, Omega]] = []
        self.currents: list[tuple[Window, Velocity3]] = []

    def omega(self, t_us: int) -> Omega:
        """Sum of the Ω of the faults acting at ``t_us``."""
        return _sum3(v for w, v in self.omegas if w.active(t_us))

    def omega_before(self, t_us: int) -> Omega:
        """The left limit: the faults acting just before ``t_us``."""
        return _sum3(v for w, v in self.omegas if w.active(t_us - 1))

    def water_velocity(self, t_us: int) -> Velocity3:
        """Sum of the currents of the faults acting at ``t_us``."""
        return _sum3(v for w, v in self.currents if w.active(t_us))


def _sum3(items: Iterable[tuple[float, float, float]]) -> tuple[float, float, float]:
    a = b = c = 0.0
    for x, y, z in items:
        a, b, c = a + x, b + y, c + z
    return (a, b, c)


def seeded(seed: int, stream: int) -> np.random.Generator:
    """The generator of one fault's randomness: ``default_rng([seed, stream])``."""
    return np.random.default_rng([seed, stream])


__all__ = [
    "CanPortFault",
    "ClockFault",
    "FaultDisturbance",
    "FaultyCanPort",
    "FaultyClock",
    "FaultySensor",
    "FaultyUart",
    "PlantHook",
    "ReadingFault",
    "StepFault",
    "Stm32Clock",
    "UartFault",
    "Window",
    "seeded",
]
