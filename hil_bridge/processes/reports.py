"""What the processes of a real-time run report back to the coordinator (pickled)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from hil_bridge.ports.metered_serial import MeteredSerial
from hil_bridge.timeseries import COLUMNS

FloatArray = npt.NDArray[np.float64]

# The firmware's per-tick row: state, input ages, then control internals and τ.
AGE_COLUMNS = ("age_reference_us", "age_fix_us", "age_yaw_us", "age_depth_us")
CONTROL_COLUMNS = (
    COLUMNS[COLUMNS.index("u_d") : COLUMNS.index("z3w") + 1]
    + COLUMNS[COLUMNS.index("tau_u") : COLUMNS.index("tau_r_cmd") + 1]
)
FW_COLUMNS = ("state", *AGE_COLUMNS, *CONTROL_COLUMNS)


@dataclass
class SerialReport:
    """One side's UART transmit counters (its writes, charged to the modelled line)."""

    description: str
    tick_bytes: dict[int, int]
    bytes_written: int
    dropped: int  # [B] past the modelled transmit buffer
    os_dropped: int  # [B] refused by the OS (a full pty)


@dataclass
class FirmwareReport:
    """What the firmware process measured."""

    rows: FloatArray  # per tick: FW_COLUMNS
    lateness_us: npt.NDArray[np.int64]
    compute_us: FloatArray  # [µs] wall time of app.tick() (preemption included)
    cpu_us: FloatArray  # [µs] CPU time of app.tick()
    counters: dict[str, Any]
    mavlink_rx: dict[str, int]
    can_rx: dict[str, int]
    final_state: str
    stale_limits_us: tuple[int, ...]
    failsafe_limits_us: tuple[int, ...]
    uart: SerialReport
    can_port: dict[str, int]
    io_ticks: list[dict[str, object]]  # per tick: what crossed the HAL (TickIo.to_json)
    mavlink_frames: list[tuple[int, bytes]]  # accepted frames: (receive time [µs], bytes)
    phase_changes: list[tuple[int, int]]  # (first tick, phase [µs]) the coordinator sent
    # the firmware's detections: (time [µs], check, subject, state after)
    detections: list[tuple[int, str, str, str]] = field(default_factory=list)
    # the full chain's summary section and per-tick capacity rows (full_chain), else None
    allocation: dict[str, Any] | None = None
    capacity: FloatArray | None = None


@dataclass
class WorldReport:
    """What the world process measured."""

    data: FloatArray  # the TimeSeries rows (firmware columns NaN)
    rows: int
    lateness_us: npt.NDArray[np.int64]
    compute_us: FloatArray  # [µs] wall time of the world's tick
    cpu_us: FloatArray  # [µs] its CPU time
    plant: dict[str, int]
    pwm_arrival_us: list[int]  # per checked tick: latest PWM frame stamp (-1: none)
    plant_rx_errors: dict[str, int]
    jetson: dict[str, Any]
    jetson_rx: dict[str, int]
    uart: SerialReport
    can_port: dict[str, int]
    can_description: str
    gcs: dict[str, int] | None = None
    mavlink_frames: list[tuple[int, bytes]] = field(default_factory=list)  # the Jetson's rx
    # the faults applied (hil_bridge.faults): (spec, entry, start [µs], end [µs], origin)
    faults: list[tuple[Any, Any, int, int, str]] = field(default_factory=list)


def port_counts(port: Any) -> dict[str, int]:
    names = ("tx_frames", "tx_full", "rx_frames", "rx_skipped")
    return {n: int(getattr(port, n)) for n in names if hasattr(port, n)}


def serial_report(description: str, port: MeteredSerial) -> SerialReport:
    return SerialReport(
        description, dict(port.tick_bytes), port.bytes_written, port.bytes_dropped, port.os_dropped
    )
