"""The in-process binding of a firmware implementation to the closed-loop runner.

Both the float64 golden model and the fixed-point STM32 firmware present one tick in the
same shape, so the runner, the recorder and the comparisons treat them alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from firmware_py.reference.controller import (
    ControllerState,
    ControlOutput,
    control_step,
    observer_step,
)
from firmware_py.reference.params import ControllerParams
from firmware_py.signals import Measurement, Reference, Wrench


@dataclass(frozen=True, slots=True)
class TickResult:
    """One tick's outcome."""

    control: ControlOutput  # internals in SI units (converted from Q formats if fixed point)
    applied: Wrench  # τ the firmware applies: saturated command, or achieved after allocation
    pulses_us: tuple[int, ...] | None = None  # the 18 PWM channels, when actuators are driven


class TickFirmware(Protocol):
    """A firmware that runs one 20 ms control tick per call."""

    def tick(self, meas: Measurement, ref: Reference) -> TickResult:
        """Consume this tick's measurement and reference; return the command."""
        ...


class FloatFirmware:
    """The float64 golden model (TDs-LESO-BSC, LESO-BSC or BSC) with ideal actuators."""

    def __init__(self, params: ControllerParams | None = None) -> None:
        self.params = params if params is not None else ControllerParams()
        self.state = ControllerState()

    def tick(self, meas: Measurement, ref: Reference) -> TickResult:
        """control_step, then the LESO update with the saturated τ (SPEC §7)."""
        self.state, out = control_step(self.params, self.state, meas, ref)
        applied = out.tau
        self.state = observer_step(self.params, self.state, applied, meas.gaps)
        return TickResult(control=out, applied=applied)
