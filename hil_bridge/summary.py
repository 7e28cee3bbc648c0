"""The run summary: one typed record, the same keys in every mode, written as summary.json.

:class:`RunSummary` holds what every mode reports: the scenario's identity, the tracking
metrics (Eq. 15 errors, τ saturation, TD and LESO tracking), the timing checks at 0.02 s,
the link statistics, the firmware's state, one record per injected fault (``faults``:
what it was, whether and how fast the firmware detected it, the state it left, and whether
that is the documented reaction, :mod:`hil_bridge.faults.records`) and the parameters. A
mode with no links (the
in-process loop) reports ``timing``, ``links`` and ``firmware_state`` as null. Facts that
only one mode has live in one sub-section named after it (``realtime``: wall-clock jitter,
missed periods, compute times, the processes' transports), absent in the other modes.
``allocation`` is present for the full actuator chain only, in every mode
(:func:`hil_bridge.full_chain.allocation_section`).

A summary is a pure function of the scenario and its seed in lockstep and in process:
two runs give identical bytes.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from firmware_py.signals import CONTROL_PERIOD_S
from hil_bridge import assembly, metrics
from hil_bridge.config import Config
from hil_bridge.faults.records import FaultRecord
from hil_bridge.timeseries import FloatArray, TimeSeries
from protocols import budget

INPUTS = ("reference", "fix", "yaw", "depth")  # the firmware's inputs, in TickReport order


@dataclass
class Freshness:
    """Ages of one firmware input while TRACKING, against its limits."""

    stale_ticks: int | None
    stale_limit_us: int | None
    failsafe_limit_us: int | None
    age_p50_us: int | None
    age_max_us: int | None


@dataclass
class UartBudget:
    """One UART direction's bytes per tick against the 0.02 s budget."""

    budget_bytes_per_tick: int
    max_bytes_per_tick: int
    over_budget_ticks: int
    dropped_bytes: int
    schedule_worst_tick_bytes: int = 0
    schedule_fits: bool = True
    does_not_fit: list[str] = field(default_factory=list)


@dataclass
class CanBudget:
    """The CAN bus's bits per tick against the 0.02 s budget."""

    budget_bits_per_tick: int
    max_bits_per_tick: int
    max_load: float
    mean_load: float
    over_budget_ticks: int
    schedule_worst_tick_bits: int
    schedule_fits: bool
    does_not_fit: list[str]


@dataclass
class Deadline:
    """Did the PWM frames of tick k reach the plant before tick k + 1?"""

    pwm_deadline_misses: int
    pwm_ticks_received: int
    ticks_checked: int


@dataclass
class Violations:
    """Violations per timing check (the ones in ``timing.fatal`` fail the run)."""

    freshness: int
    budget: int
    deadline: int

    def fatal_lines(self, checks: tuple[str, ...]) -> list[str]:
        """One line per fatal check that was violated."""
        counts = dataclasses.asdict(self)
        return [f"{name}: {counts[name]} violation(s)" for name in checks if counts[name] > 0]


@dataclass
class Timing:
    """The timing checks at 0.02 s (docs/firmware_app.md)."""

    freshness: dict[str, Freshness]
    uart: dict[str, UartBudget]  # by direction: jetson_to_stm32, stm32_to_jetson
    can: CanBudget
    deadline: Deadline
    violations: Violations
    fatal: list[str]


@dataclass
class UartLink:
    """One UART direction: bytes on the line, frames the receiver accepted, its errors."""

    bytes_written: int | None
    bytes_delivered: int | None
    bytes_dropped: int | None
    utilization: float | None
    frames_ok: int | None
    errors: dict[str, int] | None


@dataclass
class CanLink:
    """The CAN bus: utilization, node counters, the receivers' errors."""

    utilization: float | None
    nodes: dict[str, dict[str, Any]] | None
    stm32_rx_errors: dict[str, int] | None
    stm32_rx_frames_ok: int | None
    plant_rx_errors: dict[str, int] | None


@dataclass
class Links:
    """Link statistics by direction."""

    uart_jetson_to_stm32: UartLink
    uart_stm32_to_jetson: UartLink
    can: CanLink


@dataclass
class FirmwareState:
    """The firmware app's state at the end and its counters."""

    final: str
    failsafe_entries: int
    arm_refused: int
    tracking_ticks: int


@dataclass
class RunSummary:
    """summary.json of one run (see the module doc)."""

    scenario: str
    source: str
    controller: str
    firmware: str
    actuators: str
    trajectory: str
    mode: str
    beta: float
    duration_s: float
    ticks: int
    seed: int
    settle_s: float
    rms: dict[str, float]
    rms_settled: dict[str, float]
    tau: dict[str, Any]
    td_rms_settled: dict[str, float]
    leso_after_10s: dict[str, dict[str, float]]
    parameters: dict[str, Any]
    timing: Timing | None = None
    links: Links | None = None
    firmware_state: FirmwareState | None = None
    faults: list[FaultRecord] = field(default_factory=list)  # one per injected fault
    allocation: dict[str, Any] | None = None  # the full actuator chain only
    realtime: dict[str, Any] | None = None  # the real-time mode only

    def as_dict(self) -> dict[str, Any]:
        """The JSON object (``allocation`` and the mode's sub-section only where present)."""
        out = dataclasses.asdict(self)
        for optional in ("allocation", "realtime"):
            if out[optional] is None:
                del out[optional]
        return out


@dataclass
class RunResult:
    """What one run produced, in any mode."""

    scenario: Config
    series: TimeSeries
    summary: RunSummary
    wall_s: float  # [s] wall time of the tick loop
    # per tick, the full chain's demand against capacity (hil_bridge.full_chain.demand_from_rows):
    # fig_demand_capacity.png's data, None where the mode has none
    demand: dict[str, FloatArray] | None = None


def summarize(cfg: Config, ts: TimeSeries, mode: str) -> RunSummary:
    """The tracking part of the summary, from the time series (every mode)."""
    series = {name: ts.col(name) for name in ts.index}
    settle = cfg.settle_s
    bounds = assembly.make_controller_params(cfg).bounds
    return RunSummary(
        scenario=cfg.name,
        source=cfg.source,
        controller=cfg.controller,
        firmware=cfg.firmware,
        actuators=cfg.actuators,
        trajectory=cfg.trajectory.kind,
        mode=mode,
        beta=cfg.beta,
        duration_s=ts.rows * CONTROL_PERIOD_S,
        ticks=ts.rows,
        seed=cfg.seed,
        settle_s=settle,
        rms=metrics.error_rms(series),
        rms_settled=metrics.error_rms(series, settle),
        tau=metrics.saturation(
            series, {"u": bounds.tau_u_max, "w": bounds.tau_w_max, "r": bounds.tau_r_max}
        ),
        td_rms_settled=metrics.td_tracking_rms(series, settle, CONTROL_PERIOD_S),
        leso_after_10s=metrics.leso_tracking(series, 10.0),
        parameters=cfg.to_dict(),
    )


# --- pieces the modes share when they build the timing and link sections ------------------------


def percentile(values: list[int], q: float) -> int | None:
    """The q-th percentile as an int (None for no values)."""
    return int(np.percentile(values, q)) if values else None


def freshness(
    ages: dict[str, list[int]],
    stale: dict[str, int] | None,
    stale_limits_us: tuple[int, ...] | None,
    failsafe_limits_us: tuple[int, ...] | None,
) -> dict[str, Freshness]:
    """Per input: the ages seen while TRACKING against the firmware's limits."""
    return {
        name: Freshness(
            stale_ticks=None if stale is None else stale[name],
            stale_limit_us=None if stale_limits_us is None else stale_limits_us[i],
            failsafe_limit_us=None if failsafe_limits_us is None else failsafe_limits_us[i],
            age_p50_us=percentile(ages.get(name, []), 50),
            age_max_us=max(ages[name]) if ages.get(name) else None,
        )
        for i, name in enumerate(INPUTS)
    }


def static_budget(cfg: Config) -> budget.BudgetReport:
    """The link schedule's budget report for the scenario's links (docs/icd.md)."""
    extra = tuple(
        budget.ExtraCanTraffic(f"extra{n}", e[0], e[1], 1e6 / e[2])
        for n, e in enumerate(cfg.link.can.extra_traffic)
    )
    return budget.budget_report(
        budget.LinkConfig(
            baud=cfg.link.uart.baud,
            can_bitrate=cfg.link.can.bitrate,
            profile=cfg.link.telemetry,
            extra_can=extra,
            signing=cfg.link.signing,
            can_rx_queue_frames=cfg.link.can.rx_fifo_frames,
        )
    )


def with_schedule(uart: dict[str, UartBudget], report: budget.BudgetReport) -> None:
    """Fill each UART direction's schedule facts from the static budget report."""
    for u in report.uart:
        d = uart[u.direction.value]
        d.schedule_worst_tick_bytes = u.worst_tick_bytes
        d.schedule_fits = u.fits
        d.does_not_fit = list(u.not_fitting)


def nonzero_errors(counts: dict[str, int]) -> dict[str, int]:
    """A receiver's error counters that are not zero (``frames_ok`` left out)."""
    return {k: v for k, v in counts.items() if k != "frames_ok" and v}


def wall_timer() -> float:
    """The wall clock for the reported wall time (never for simulated time)."""
    return time.perf_counter()
