"""The full fixed-point STM32 control chain: control law → thrust allocation → PWM.

Per tick, all in integers: the control law of :mod:`firmware_py.stm32.control_q` gives the
saturated τ; :func:`~firmware_py.stm32.allocation.allocate_step_q` turns it into four jet
thrusts and four ankle angles (priority yaw, then heave, then surge when τ cannot be
achieved, with the reversal hold that keeps the jets from flipping between the capacity's
two branches) and returns the ACHIEVED τ = B(γ)F, which is what the LESO is updated with
(SPEC §7: the τ actually applied); :func:`~firmware_py.stm32.pwm.pwm_frame` maps F and γ to
the 18 timer compare values. Only the inputs (sensor values, the reference) and the
recorded outputs are converted at the edge, as in
:class:`~firmware_py.stm32.binding.FixedControlLaw`; so is the telemetry of demand against
capacity (:meth:`FixedControlChain.allocation_report`), which the control path never reads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

from firmware_py.reference.params import ControllerParams
from firmware_py.signals import Wrench
from firmware_py.stm32.allocation import (
    N_SAT_COUNTERS,
    AllocParams,
    BranchState,
    allocate_step_q,
    capacity,
    quantize_params,
)
from firmware_py.stm32.binding import FixedControlLaw
from firmware_py.stm32.control_q import ControlOutputQ
from firmware_py.stm32.pwm import N_PWM_COUNTERS, PwmMode, PwmParams, failsafe_frame, pwm_frame
from firmware_py.stm32.qformats import FORCE_FRAC, MOMENT_FRAC

ALLOC_COUNTERS = 0  # index of the allocation counters (surge, heave, yaw) in ``counters``
PWM_COUNTERS = N_SAT_COUNTERS  # index of the PWM counters (ESC, ankle, servo)
_N_PER_LSB = 2.0**-FORCE_FRAC  # [N] one Q8.23 LSB
_NM_PER_LSB = 2.0**-MOMENT_FRAC  # [N·m] one Q3.28 LSB
CAPACITY_TIE = 1e-6  # [N, N·m] a demand this close to the capacity is not over it


class LesoInput(Enum):
    """Which τ the LESO is updated with."""

    ACHIEVED = "achieved"  # B(γ)F of the allocation (SPEC §7): the firmware's
    COMMAND = "command"  # the saturated command: only for the controlled experiment


@dataclass(frozen=True, slots=True)
class CapacitySample:
    """One tick of demand against capacity (τu [N], τw [N], τr [N·m] in each Wrench)."""

    command: Wrench  # the inner loop's command before the ±bound
    bounded: Wrench  # after the ±bound: what the allocation is asked for
    achieved: Wrench  # B(γ)F of the allocation
    capacity: Wrench  # the most the allocation gives on each axis (allocation.capacity)
    upper: bool  # the allocation ended on the capacity's upper branch


@dataclass
class AxisDemand:
    """Demand against capacity on one axis over a run (running sums: constant memory)."""

    peak_command: float = 0.0
    peak_bounded: float = 0.0
    peak_achieved: float = 0.0
    capacity_min: float = math.inf
    capacity_sum: float = 0.0
    over_capacity_ticks: int = 0
    shortfall_sum: float = 0.0
    shortfall_max: float = 0.0
    ticks: int = 0

    def add(self, command: float, bounded: float, achieved: float, cap: float) -> None:
        """Account one tick (magnitudes are taken here)."""
        self.peak_command = max(self.peak_command, abs(command))
        self.peak_bounded = max(self.peak_bounded, abs(bounded))
        self.peak_achieved = max(self.peak_achieved, abs(achieved))
        self.capacity_min = min(self.capacity_min, cap)
        self.capacity_sum += cap
        self.over_capacity_ticks += abs(bounded) > cap + CAPACITY_TIE
        short = max(0.0, abs(bounded) - abs(achieved))
        self.shortfall_sum += short
        self.shortfall_max = max(self.shortfall_max, short)
        self.ticks += 1

    def report(self) -> dict[str, float]:
        """The axis's entry of ``demand_vs_capacity`` (units of the axis)."""
        n = self.ticks
        return {
            "peak_command": self.peak_command,
            "peak_bounded": self.peak_bounded,
            "peak_achieved": self.peak_achieved,
            "capacity_min": self.capacity_min if n else 0.0,
            "capacity_mean": self.capacity_sum / n if n else 0.0,
            "over_capacity_fraction": self.over_capacity_ticks / n if n else 0.0,
            "shortfall_mean": self.shortfall_sum / n if n else 0.0,
            "shortfall_max": self.shortfall_max,
        }


def _wrench(u: int, w: int, r: int) -> Wrench:
    return Wrench(tau_u=u * _N_PER_LSB, tau_w=w * _N_PER_LSB, tau_r=r * _NM_PER_LSB)


@dataclass
class _Telemetry:
    axes: dict[str, AxisDemand] = field(
        default_factory=lambda: {ch: AxisDemand() for ch in ("u", "w", "r")}
    )
    branch_changes: int = 0  # each one reverses two jets
    held_ticks: int = 0  # ticks the reversal hold kept the lower branch


class FixedControlChain(FixedControlLaw):
    """Control law, allocation and PWM of the STM32, with the achieved τ fed to the LESO.

    ``record_capacity=True`` keeps one :class:`CapacitySample` per tick in
    :attr:`capacity_trace` (for figures; the running sums of :meth:`allocation_report` are
    always kept). ``leso_input`` selects the τ the LESO sees (the achieved one, except in
    the controlled experiment of docs/actuators.md §8).
    """

    def __init__(
        self,
        params: ControllerParams | None = None,
        alloc: AllocParams | None = None,
        pwm: PwmParams | None = None,
        *,
        trace: bool = False,
        record_capacity: bool = False,
        leso_input: LesoInput = LesoInput.ACHIEVED,
    ) -> None:
        super().__init__(params, trace=trace)
        self.alloc_params = alloc if alloc is not None else AllocParams()
        self.alloc_q = quantize_params(self.alloc_params)
        self.pwm_params = pwm if pwm is not None else PwmParams()
        self.leso_input = leso_input
        self.branch = BranchState()  # the reversal hold's memory (C: static)
        # sticky counters: allocation (surge, heave, yaw reduced), PWM (ESC, ankle, servo)
        self.counters = [0] * (N_SAT_COUNTERS + N_PWM_COUNTERS)
        self.allocation_saturated_ticks = 0
        self.capacity_trace: list[CapacitySample] | None = [] if record_capacity else None
        self._telemetry = _Telemetry()

    def actuate(self, out: ControlOutputQ) -> tuple[tuple[int, int, int], tuple[int, ...] | None]:
        """Allocate the saturated τ to jets and ankles; the τ for the LESO and the 18 pulses."""
        before = sum(self.counters[:N_SAT_COUNTERS])
        prev = self.branch
        self.branch, alloc = allocate_step_q(
            self.alloc_q, prev, out.tau_u, out.tau_w, out.tau_r,
            counters=self.counters, index=ALLOC_COUNTERS,
        )  # fmt: skip
        if sum(self.counters[:N_SAT_COUNTERS]) != before:
            self.allocation_saturated_ticks += 1
        pulses = pwm_frame(
            alloc.F_q, alloc.gamma_q, PwmMode.RUN, self.pwm_params,
            counters=self.counters, index=PWM_COUNTERS,
        )  # fmt: skip
        achieved = (alloc.tau_u_q, alloc.tau_w_q, alloc.tau_r_q)
        self._account(out, achieved, prev)
        if self.leso_input is LesoInput.COMMAND:
            return (out.tau_u, out.tau_w, out.tau_r), tuple(pulses)
        return achieved, tuple(pulses)

    def _account(
        self, out: ControlOutputQ, achieved: tuple[int, int, int], prev: BranchState
    ) -> None:
        """Telemetry at the edge: demand against capacity, branch changes, held ticks."""
        tel = self._telemetry
        command = _wrench(out.tau_u_cmd, out.tau_w_cmd, out.tau_r_cmd)
        bounded = _wrench(out.tau_u, out.tau_w, out.tau_r)
        got = _wrench(*achieved)
        cap = capacity(bounded.tau_u, bounded.tau_w, bounded.tau_r, self.alloc_params, prev)
        for ch, name in (("u", "tau_u"), ("w", "tau_w"), ("r", "tau_r")):
            tel.axes[ch].add(
                getattr(command, name), getattr(bounded, name), getattr(got, name),
                getattr(cap, name),
            )  # fmt: skip
        now = self.branch
        tel.branch_changes += now.upper != prev.upper
        tel.held_ticks += not prev.upper and now.held_ticks > prev.held_ticks
        if self.capacity_trace is not None:
            self.capacity_trace.append(CapacitySample(command, bounded, got, cap, now.upper))

    def allocation_report(self, ticks: int) -> dict[str, object]:
        """How often and by how much the allocation could not achieve the command.

        ``demand_vs_capacity`` per axis (u, w in N, r in N·m): peaks of the command before
        and after the ±bound and of the achieved τ, the capacity's minimum and mean, the
        fraction of ticks the bounded command exceeded the capacity, and the shortfall
        |bounded| − |achieved| (mean over the ticks, max). ``branch_changes``: moves between
        the capacity's branches (each reverses two jets); ``reversal_hold_ticks``: ticks the
        hold kept the lower branch.
        """
        c = self.counters
        tel = self._telemetry
        return {
            "ticks_reduced": self.allocation_saturated_ticks,
            "fraction_reduced": self.allocation_saturated_ticks / ticks if ticks else 0.0,
            "surge_reduced": c[ALLOC_COUNTERS],
            "heave_reduced": c[ALLOC_COUNTERS + 1],
            "yaw_reduced": c[ALLOC_COUNTERS + 2],
            "pwm_esc_clamped": c[PWM_COUNTERS],
            "pwm_ankle_clamped": c[PWM_COUNTERS + 1],
            "pwm_servo_clamped": c[PWM_COUNTERS + 2],
            "branch_changes": tel.branch_changes,
            "reversal_hold_ticks": tel.held_ticks,
            "demand_vs_capacity": {ch: axis.report() for ch, axis in tel.axes.items()},
        }

    def failsafe_pulses(self) -> tuple[int, ...]:
        """The outputs when the control law is not running."""
        return failsafe_frame(self.pwm_params)
