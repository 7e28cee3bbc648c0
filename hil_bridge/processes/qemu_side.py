"""The firmware process of a real-time run with ``firmware = "qemu"``: the STM32 image
under QEMU in place of the firmware app (:mod:`hil_bridge.ports.qemu`).

The process starts QEMU on the Jetson UART's pty slave and bridges the image's SLCAN port
to the hub; at "go" it starts the image's SysTick so that tick ``k`` falls at
``t0 + k·20 ms + phase``, then collects the image's per-tick records from the bench line
into the :class:`~hil_bridge.processes.reports.FirmwareReport` the firmware process
returns: its state, input ages, the law's τ and τ_cmd, lateness, compute time, detections
and counters. The law's internals (TD, LESO), what crossed the image's HAL and the MAVLink
frames it accepted are not observed (NaN or empty: the recording's /stm32/io has no ticks).
"""

from __future__ import annotations

import dataclasses
import time
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32 import health as health_spec
from firmware_py.stm32.app import AGED_INPUTS, AppCounters, State
from firmware_py.stm32.qformats import FORCE_FRAC, MOMENT_FRAC
from hil_bridge import assembly
from hil_bridge.config import Config
from hil_bridge.pacer import wait_until
from hil_bridge.ports.qemu import BenchLog, QemuError, QemuImage, build_image
from hil_bridge.processes.plan import LinkPlan
from hil_bridge.processes.reports import (
    AGE_COLUMNS,
    CONTROL_COLUMNS,
    FW_COLUMNS,
    FirmwareReport,
    FloatArray,
    SerialReport,
)
from protocols.can_codec import CanRxCounters
from protocols.mavlink_codec import MavlinkRxCounters

COUNTS_PER_US = 168  # [1/µs] SysTick at the 168 MHz core clock
TAU_COLUMNS = ("tau_u", "tau_w", "tau_r", "tau_u_cmd", "tau_w_cmd", "tau_r_cmd")
POLL_S = 0.005  # [s] between two looks at the coordinator and the image
LATE_MARGIN_S = 5.0  # [s] past the run's last tick before the image counts as stopped
PHASE_RESEND_TICKS = 10  # [ticks] a phase change the image has not applied by then is resent


class QemuSide:
    """The STM32 image under QEMU, in the firmware process's place."""

    def __init__(self, scn: Config, plan: LinkPlan, *, slave_path: str, hub_port: int) -> None:
        self.scn = scn
        self.config = assembly.app_config(scn)
        elf = build_image(scn)  # built by the coordinator already: make finds it up to date
        self.image = QemuImage(elf, slave_path, hub_port, plan.can_channel, scn.link.can.bitrate)
        self.uart_description = f"USART1 of the STM32 image under QEMU, on pty slave {slave_path}"

    def ready_info(self) -> dict[str, Any]:
        return {}

    def run(
        self,
        conn: Connection,
        *,
        t0_ns: int,
        n_ticks: int,
        spin_us: int,
        phase_us: int,
        session_rtc: int,
    ) -> FirmwareReport | None:
        image = self.image
        # SysTick restarts at the command: its first wrap, a period later, is tick 0
        wait_until(t0_ns + (phase_us - CONTROL_PERIOD_US) * 1000, spin_us * 1000)
        image.command(f"G{phase_us},{session_rtc:x}")
        phase_changes: list[tuple[int, int]] = []
        want_phase: int | None = None  # a phase sent to the image, not yet applied
        sent_at = 0
        end_us = n_ticks * CONTROL_PERIOD_US + phase_us
        deadline = t0_ns + end_us * 1000 + int(LATE_MARGIN_S * 1e9)
        while image.ticks_seen() < n_ticks:
            while conn.poll():
                msg = conn.recv()
                if msg[0] == "stop":
                    return None
                if msg[0] == "phase":
                    want_phase, sent_at = int(msg[1]), image.ticks_seen()
                    image.command(f"P{want_phase}")
            if want_phase is not None:
                applied = image.applied_phases()
                if applied and applied[-1][1] == want_phase:
                    phase_changes.append(applied[-1])
                    want_phase = None
                elif image.ticks_seen() - sent_at >= PHASE_RESEND_TICKS:
                    # not applied: the command did not reach the image (its USART3 is a
                    # pty QEMU reads in its main loop), so it goes again
                    sent_at = image.ticks_seen()
                    image.command(f"P{want_phase}")
            if not image.alive():
                raise QemuError(
                    f"QEMU exited (code {image.proc.returncode}) after "
                    f"{image.ticks_seen()} of {n_ticks} ticks: {image.stderr_tail() or 'no output'}"
                )
            if time.monotonic_ns() > deadline:
                raise QemuError(
                    f"the STM32 image under QEMU ran {image.ticks_seen()} of {n_ticks} ticks "
                    "by the run's end"
                )
            time.sleep(POLL_S)
        end = image.finish()
        return self._report(image.log, end, n_ticks, phase_changes)

    def _report(
        self, log: BenchLog, end: list[int], n_ticks: int, phase_changes: list[tuple[int, int]]
    ) -> FirmwareReport:
        rows = np.full((n_ticks, len(FW_COLUMNS)), np.nan)
        lateness = np.zeros(n_ticks, dtype=np.int64)
        compute = np.zeros(n_ticks)
        tick_bytes: dict[int, int] = {}
        for rec in log.ticks:
            p = rec.period
            if not 0 <= p < n_ticks:
                continue
            rows[p, 0] = rec.state
            for i, age in enumerate(rec.ages_us):
                rows[p, 1 + i] = np.nan if age is None else age
            lateness[p] = rec.late_us
            compute[p] = rec.counts / COUNTS_PER_US
            tick_bytes[p] = rec.uart_tx_bytes
            for gap in range(1, rec.missed + 1):  # the periods whose tick never ran
                if 0 <= p - gap < n_ticks:
                    lateness[p - gap] = rec.late_us + gap * CONTROL_PERIOD_US
        _fill_control(rows, log, n_ticks)
        counters, state, mav, can_rx, _overrun = _split_end(end)
        return FirmwareReport(
            rows=rows,
            lateness_us=lateness,
            compute_us=compute,
            cpu_us=compute.copy(),  # the emulated core's time: it runs nothing else
            counters=counters,
            mavlink_rx=mav,
            can_rx=can_rx,
            final_state=State(state).name,
            stale_limits_us=tuple(self.config.stale_us),
            failsafe_limits_us=tuple(self.config.failsafe_us),
            uart=SerialReport(
                self.uart_description,
                tick_bytes,
                sum(tick_bytes.values()),
                int(counters["uart_tx_dropped"]),
                0,
            ),
            can_port={
                "tx_frames": self.image.relay.to_hub,
                "rx_frames": self.image.relay.to_image,
            },
            io_ticks=[],
            mavlink_frames=[],
            phase_changes=phase_changes,
            detections=[
                (t, health_spec.CHECKS[c], health_spec.SUBJECTS[s], State(st).name)
                for t, c, s, st in log.detections
            ],
        )

    def close(self) -> None:
        self.image.close()


def _fill_control(rows: FloatArray, log: BenchLog, n_ticks: int) -> None:
    """τ and τ_cmd of each tick that had a control result, in SI units (the law's internals
    stay NaN: the image does not send them)."""
    base = 1 + len(AGE_COLUMNS)
    cols = [base + CONTROL_COLUMNS.index(name) for name in TAU_COLUMNS]
    fracs = (FORCE_FRAC, FORCE_FRAC, MOMENT_FRAC) * 2
    for p, values in log.outputs.items():
        if 0 <= p < n_ticks:
            rows[p, cols] = [v / (1 << f) for v, f in zip(values, fracs, strict=True)]


def _split_end(end: list[int]) -> tuple[dict[str, Any], int, dict[str, int], dict[str, int], int]:
    """The `E` line: AppCounters (as asdict), the final state, the MAVLink and CAN receivers'
    counters, the UART bytes lost to a full receive ring."""
    n_aged = len(AGED_INPUTS)
    it = iter(end)
    counters: dict[str, Any] = {}
    for f in dataclasses.fields(AppCounters):
        if f.name in ("stale", "refused"):
            counters[f.name] = {name: next(it) for name in AGED_INPUTS}
        elif f.name == "telemetry_saturated":
            counters[f.name] = {}  # in the image's encoder: not reported
        else:
            counters[f.name] = next(it)
    state = next(it)
    mav = {f.name: next(it) for f in dataclasses.fields(MavlinkRxCounters)}
    can_rx = {f.name: next(it) for f in dataclasses.fields(CanRxCounters)}
    overrun = next(it)
    if len(counters) != len(dataclasses.fields(AppCounters)) or n_aged != len(AGE_COLUMNS) + 1:
        raise QemuError("the STM32 image's end-of-run counters do not match AppCounters")
    return counters, state, mav, can_rx, overrun
