"""The two processes of a real-time run: the firmware side and the world side.

Each builds its rig with :mod:`hil_bridge.assembly` on real transports (a pty or a serial
device, a socketcand client or SocketCAN) and runs its ticks on the wall-clock pacer.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable
from dataclasses import asdict
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from firmware_py.reference.backstepping import Pose, body_errors
from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.app import TickReport
from firmware_py.stm32.hal import Hal, SerialPort
from hil_bridge import assembly, full_chain
from hil_bridge.config import Config
from hil_bridge.errors import RealtimeError
from hil_bridge.faults.runtime import FaultRuntime
from hil_bridge.pacer import PacerParams, TickPacer
from hil_bridge.ports import open_can, open_serial
from hil_bridge.ports.horizon import HorizonCanPort
from hil_bridge.ports.metered_serial import MeteredSerial
from hil_bridge.ports.pty import PtySerialPair
from hil_bridge.ports.taps import CapturePwm, TapCan, TapSerial, TickIo
from hil_bridge.ports.wallclock import LatchedClock, WallClock
from hil_bridge.processes.plan import LinkPlan, meter_params
from hil_bridge.processes.reports import (
    AGE_COLUMNS,
    CONTROL_COLUMNS,
    FW_COLUMNS,
    FirmwareReport,
    FloatArray,
    WorldReport,
    port_counts,
    serial_report,
)
from hil_bridge.timeseries import TimeSeries, write_world_row
from protocols.signing_time import SigningClock

PROGRESS_STEPS = 100  # progress reports per run: one per percent (a display's 25 % lands)


WARMUP_TICKS = 10  # world ticks left out of the measurement: first-time costs (0.2 s)
MEASURE_TICKS = 110  # the world's phase is chosen from its ticks 10..109 (2 s)
PHASE_PERCENTILE = 95  # one preempted tick in the window must not set the phase


def stop_requested(conn: Connection) -> bool:
    """Whether the coordinator asked this process to stop (other words are not for it)."""
    while conn.poll():
        if conn.recv()[0] == "stop":
            return True
    return False


def poll_coordinator(conn: Connection) -> tuple[bool, int | None]:
    """(stop asked, the newest firmware phase [µs] sent, if any) from the coordinator."""
    stop, phase = False, None
    while conn.poll():
        msg = conn.recv()
        if msg[0] == "stop":
            stop = True
        elif msg[0] == "phase":
            phase = int(msg[1])
    return stop, phase


class FirmwareSide:
    """The STM32: FirmwareApp over the pty slave and a socketcand client of the hub."""

    def __init__(self, scn: Config, plan: LinkPlan, *, slave_path: str, hub_port: int) -> None:
        self.scn = scn
        self.clock = WallClock()
        self._closers: list[Callable[[], None]] = []
        raw = open_serial("pty", path=slave_path)
        self._closers.append(getattr(raw, "close", lambda: None))
        self.uart = MeteredSerial(raw, self.clock, meter_params(scn))
        self.can = open_can("socketcand", port=hub_port, channel=plan.can_channel)
        self._closers.append(getattr(self.can, "close", lambda: None))
        self.uart_description = f"pty slave {slave_path}"
        # the HAL the firmware sees: one clock reading per tick, and taps that keep what
        # crosses it (the recording's /stm32/io, which replay feeds back)
        self.tick_clock = LatchedClock(self.clock)
        self.io = TickIo()
        hal = Hal(
            self.tick_clock, TapSerial(self.uart, self.io), TapCan(self.can, self.io),
            CapturePwm(self.io),
        )  # fmt: skip
        # the same firmware configuration as every other mode
        self.app = assembly.build_firmware(scn, hal)
        self.laws = full_chain.LawLog()  # the allocation section and per-tick demand
        self.laws.watch(self.app)
        self.io_ticks: list[dict[str, object]] = []
        self.phase_changes: list[tuple[int, int]] = []  # (first tick, phase [µs])
        self.mavlink_frames: list[tuple[int, bytes]] = []  # (receive time [µs], frame)
        self.app.rx.add_listener(
            lambda r: self.mavlink_frames.append((self.tick_clock.micros(), bytes(r.frame)))
        )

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
        self.clock.start(t0_ns)
        # the session's time at the common start (the coordinator's: the real time then)
        self.app.signing_clock.start_rtc(session_rtc)
        phase_ns = phase_us * 1000
        pacer = TickPacer(PacerParams(t0_ns, phase_ns, spin_ns=spin_us * 1000), n_ticks)
        rows = np.full((n_ticks, len(FW_COLUMNS)), np.nan)
        compute = np.zeros(n_ticks)
        cpu = np.zeros(n_ticks)
        for k in range(n_ticks):
            stop, new_phase = poll_coordinator(conn)
            if stop:
                return None
            if new_phase is not None:  # from this tick on (a later phase never skips one)
                pacer.params = dataclasses.replace(pacer.params, phase_ns=new_phase * 1000)
                self.phase_changes.append((k, new_phase))
            pacer.wait(k)
            a, a_cpu = time.perf_counter_ns(), time.thread_time_ns()
            io = self.io
            io.t_us = self.tick_clock.latch()
            io.uart_in, io.uart_out, io.can_in, io.can_out, io.pwm = (
                bytearray(),
                bytearray(),
                [],
                [],
                [],
            )
            report = self.app.tick()
            cpu[k] = (time.thread_time_ns() - a_cpu) * 1e-3
            compute[k] = (time.perf_counter_ns() - a) * 1e-3
            _firmware_row(rows[k], report)
            self.io_ticks.append(io.to_json())
        app = self.app
        app.shutdown()  # an orderly end: the signing time is stored
        ran = ~np.isnan(rows[:, 1 + len(AGE_COLUMNS)])  # the ticks with a control result
        return FirmwareReport(
            rows=rows,
            lateness_us=pacer.lateness_us,
            compute_us=compute,
            cpu_us=cpu,
            counters=asdict(app.counters),
            mavlink_rx=app.rx.counters.as_dict(),
            can_rx=app.can_rx.totals().as_dict(),
            final_state=app.state.name,
            stale_limits_us=tuple(app.config.stale_us),
            failsafe_limits_us=tuple(app.config.failsafe_us),
            uart=serial_report(self.uart_description, self.uart),
            can_port=port_counts(self.can),
            io_ticks=self.io_ticks,
            mavlink_frames=self.mavlink_frames,
            phase_changes=self.phase_changes,
            detections=[(d.t_us, d.check, d.subject, d.state.name) for d in app.detections],
            allocation=full_chain.allocation_section(self.laws.laws, n_ticks),
            capacity=full_chain.capacity_rows(self.laws.laws, ran.tolist()),
        )

    def close(self) -> None:
        for closer in reversed(self._closers):
            with contextlib.suppress(Exception):
                closer()


def _firmware_row(row: FloatArray, report: TickReport) -> None:
    row[0] = int(report.state)
    for i, age in enumerate(report.ages_us):
        row[1 + i] = np.nan if age is None else age
    res = report.result
    base = 1 + len(AGE_COLUMNS)
    if res is None:
        return
    o = res.control
    for i, name in enumerate(CONTROL_COLUMNS):
        row[base + i] = getattr(o, name)


class WorldSide:
    """Plant, sensor and actuator nodes, the Jetson, the planner, the ground-station link."""

    def __init__(self, scn: Config, plan: LinkPlan, *, hub_port: int | None) -> None:
        self.scn = scn
        self.clock = WallClock()
        self._closers: list[Callable[[], None]] = []
        self.pair: PtySerialPair | None = None
        raw: SerialPort
        if plan.uart == "pty":
            self.pair = PtySerialPair(open_slave=False)
            self._closers.append(self.pair.close)
            raw = open_serial("pty", pair=self.pair, end="master")
            self.uart_description = f"pty master (slave {self.pair.slave_path})"
        else:
            raw = open_serial("device", url=plan.uart_url, baudrate=scn.link.uart.baud)
            self._closers.append(getattr(raw, "close", lambda: None))
            self.uart_description = f"device {plan.uart_url}"
        self.slave_path = self.pair.slave_path if self.pair is not None else None
        self.uart = MeteredSerial(raw, self.clock, meter_params(scn))
        if plan.can == "socketcand":
            if hub_port is None:
                raise RealtimeError("the world process needs the socketcand hub's port: none")
            self.can = open_can("socketcand", port=hub_port, channel=plan.can_channel)
            self.can_description = f"socketcand hub 127.0.0.1:{hub_port} {plan.can_channel}"
        else:
            # kernel stamps (CLOCK_REALTIME): rebased to the common start by the act port
            self.can = open_can(plan.can, channel=plan.can_channel)
            self.can_description = f"{plan.can} {plan.can_channel}"
        self._closers.append(getattr(self.can, "close", lambda: None))
        self.rebase = plan.can != "socketcand"
        self.act = HorizonCanPort(self.can)
        self.gcs = assembly.make_gcs(scn)
        if self.gcs is not None:
            self._closers.append(self.gcs.close)
        # one CAN connection carries the four plant nodes (a bench PC emulating them)
        self.faults = FaultRuntime.for_config(scn)  # world-side faults, and the live ones
        world = assembly.build_world(
            scn,
            assembly.WorldPorts(
                self.clock, self.uart, self.act, self.can, self.can, self.gcs, dvl_can=self.can
            ),
            self.faults,
        )
        self.planner, self.jetson, self.node = world.planner, world.jetson, world.plant_node
        self.mavlink_frames: list[tuple[int, bytes]] = []  # (receive time [µs], frame)
        self.jetson.rx.add_listener(
            lambda r: self.mavlink_frames.append((self.clock.micros(), bytes(r.frame)))
        )
        self.nominal = world.nominal

    def ready_info(self) -> dict[str, Any]:
        return {"slave_path": self.slave_path}

    def _verifier_clock(self) -> SigningClock | None:
        v = self.node.pwm_verifier
        return v.clock if v is not None else None

    def run(
        self,
        conn: Connection,
        *,
        t0_ns: int,
        n_ticks: int,
        spin_us: int,
        release_slave: bool,
        session_rtc: int,
    ) -> WorldReport | None:
        self.clock.start(t0_ns)
        for clock in (self.jetson.signing_clock, self._verifier_clock()):
            if clock is not None:
                clock.start_rtc(session_rtc)  # the session's time, as the firmware's
        if self.rebase:
            self.act.offset_us = (time.time_ns() - time.monotonic_ns() + t0_ns) // 1000
        if release_slave and self.pair is not None:
            self.pair.release_slave_hold()  # the firmware has the slave open: EIO = it died
        pacer = TickPacer(PacerParams(t0_ns, spin_ns=spin_us * 1000), n_ticks)
        ts = TimeSeries(n_ticks)
        compute = np.zeros(n_ticks)
        cpu = np.zeros(n_ticks)
        node = self.node
        started = False
        for k in range(n_ticks):
            pacer.wait(k)
            if stop_requested(conn):
                return None
            a, a_cpu = time.perf_counter_ns(), time.thread_time_ns()
            t_k = k * CONTROL_PERIOD_US
            self.act.horizon_us = t_k
            s = node.sample(t_k)
            tau_act = node.tau_acting()
            if not started and node.stats.pwm_ticks > 0:
                node.mark_started()  # the firmware runs: every tick must bring its PWM
                started = True
            self.jetson.tick()
            self._fill_row(ts, k, t_k, s, tau_act)
            cpu[k] = (time.thread_time_ns() - a_cpu) * 1e-3
            compute[k] = (time.perf_counter_ns() - a) * 1e-3
            if k + 1 == MEASURE_TICKS:  # the firmware's phase follows what this tick costs
                window = compute[WARMUP_TICKS : k + 1]
                p95 = int(np.percentile(window, PHASE_PERCENTILE))
                conn.send(("measured", {"tick_p95_us": p95}))
            if (k + 1) * PROGRESS_STEPS // n_ticks != k * PROGRESS_STEPS // n_ticks:
                conn.send(("progress", k + 1))
        self.jetson.shutdown()  # an orderly end: the signing time is stored
        node.shutdown(self.clock.micros())
        st = node.stats
        return WorldReport(
            data=ts.data,
            rows=ts.rows,
            lateness_us=pacer.lateness_us,
            compute_us=compute,
            cpu_us=cpu,
            plant={
                "pwm_ticks": st.pwm_ticks,
                "tau_frames": st.tau_frames,
                "deadline_misses": st.deadline_misses,
                "ticks_checked": len(st.last_pwm_arrival_us),
            },
            pwm_arrival_us=list(st.last_pwm_arrival_us),
            plant_rx_errors={
                k: v for k, v in node.rx.totals().as_dict().items() if k != "frames_ok" and v
            },
            jetson=asdict(self.jetson.stats),
            jetson_rx=self.jetson.rx.counters.as_dict(),
            uart=serial_report(self.uart_description, self.uart),
            can_port=port_counts(self.can),
            can_description=self.can_description,
            gcs=asdict(self.gcs.stats) if self.gcs is not None else None,
            mavlink_frames=self.mavlink_frames,
            faults=[]
            if self.faults is None
            else self.faults.applied_windows(n_ticks * CONTROL_PERIOD_US),
        )

    def _fill_row(
        self, ts: TimeSeries, k: int, t_us: int, s: Any, tau_act: tuple[float, float, float]
    ) -> None:
        """Truth, reference, errors, τ acting and the true lumped disturbance (as lockstep)."""
        ref = self.planner.reference(t_us)
        e = body_errors(Pose(ref.x, ref.y, ref.z, ref.theta), Pose(s.x, s.y, s.z, s.theta))
        write_world_row(
            ts, k, t_us=t_us, s=s, ref=ref, errors=e, tau_act=tau_act, plant=self.node.plant,
            nominal=self.nominal,
        )  # fmt: skip

    def close(self) -> None:
        for closer in reversed(self._closers):
            with contextlib.suppress(Exception):
                closer()
