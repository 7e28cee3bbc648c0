"""Real-time mode: firmware and world in separate processes, paced by the wall clock.

Processes (``multiprocessing``, "spawn" start method)::

    coordinator ── SocketcandHub thread (the CAN bus, 127.0.0.1) ── summary, recording
       │ pipe                                         │ pipe
    world process                                   firmware process
      plant + IMU/depth/actuator nodes ── CAN (socketcand client) ── FirmwareApp (STM32)
      Jetson node + planner ── pty master ═══ UART (pty) ═══ pty slave (pyserial)
      ground-station endpoint (gcs.url)

Both processes run tick ``k`` at ``t0 + k·20 ms`` (the firmware ``link.stm32_phase_us``
later), ``t0`` being a common start on CLOCK_MONOTONIC; their Clock HAL returns wall µs
since ``t0``. Per tick the world applies the PWM (or τ) frames that arrived before the
tick instant, integrates the plant to it, publishes yaw and depth on CAN, then the Jetson
sends the reference and the position fix; the firmware tick reads them and answers with
PWM frames and telemetry, exactly as in the lockstep run (:mod:`hil_bridge.fil`), only over
real transports. A pty does not pace bytes: each side's UART writes are charged to a
modelled line (:class:`~hil_bridge.rt_clock.MeteredSerial`), which gives the same per-tick
budget check and transmit-buffer drops as lockstep; the bytes themselves arrive at once.

Bench rehearsal: ``link.uart.port`` names a device (``/dev/ttyUSB0``, any pyserial URL) for
the Jetson's UART and/or ``link.can.interface = "socketcan"`` puts the plant nodes on a
real interface (``link.can.channel``). Then the real board is the firmware and no firmware
process is started (see :func:`plan_links`).

Measured: start lateness of each process's ticks (p50, p99, max), missed periods (a tick
that started more than 20 ms late), the plant's PWM-before-next-tick check, firmware
compute time per tick, UART bytes per tick against the budget, CAN bits per tick (hub).
Ctrl-C and SIGTERM stop the processes, close the hub, and propagate (SIGTERM as
:class:`~hil_bridge.errors.RunInterrupted`); a process that dies ends the run with
:class:`~hil_bridge.errors.RealtimeChildError` naming it.
"""

from __future__ import annotations

import contextlib
import json
import logging
import multiprocessing as mp
import signal
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from multiprocessing.connection import Connection
from multiprocessing.connection import wait as mp_wait
from pathlib import Path
from types import FrameType
from typing import Any, NoReturn

import numpy as np
import numpy.typing as npt

from firmware_py.jetson.node import JetsonNode
from firmware_py.reference.backstepping import Pose, body_errors
from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.app import FirmwareApp, State, TickReport
from firmware_py.stm32.hal import CanPort, Hal, SerialPort
from hil_bridge import closed_loop, fil
from hil_bridge.closed_loop import RunResult
from hil_bridge.errors import (
    BridgeError,
    RealtimeChildError,
    RealtimeError,
    RunInterrupted,
    ScenarioError,
)
from hil_bridge.gcs import GcsEndpoint
from hil_bridge.hal_tap import CapturePwm
from hil_bridge.params import PARAMS_BY_KEY
from hil_bridge.plant_node import PlantNode
from hil_bridge.recording import CandumpWriter, Recorder
from hil_bridge.rt_clock import (
    DEFAULT_SPIN_US,
    MeteredSerial,
    PacerParams,
    TickPacer,
    UartMeterParams,
    WallClock,
    jitter_stats,
    spread,
)
from hil_bridge.scenario import Scenario
from hil_bridge.timeseries import COLUMNS, TimeSeries
from hil_bridge.transports import (
    CAN_BACKENDS,
    SERIAL_BACKENDS,
    HubFrame,
    PtySerialPair,
    SocketcandHub,
    open_can,
    open_serial,
)
from protocols import budget
from protocols.frames import CanFrame
from protocols.timing import can_budget_bits, can_frame_bits, uart_budget_bytes
from sim_plant.dynamics import accelerations
from sim_plant.plant import Plant

ProgressFn = Callable[[int, int], None]
FloatArray = npt.NDArray[np.float64]

FIRMWARE = "firmware"
WORLD = "world"
READY_TIMEOUT_S = 60.0  # [s] spawn, imports and opening the ports, on a loaded machine
START_MARGIN_NS = 200_000_000  # [ns] from "go" to the first tick (every process waiting)
END_MARGIN_S = 30.0  # [s] past the run's length before a silent process counts as hung
STOP_TIMEOUT_S = 2.0  # [s] for a stopped process to exit before it is terminated
CLOSE_TIMEOUT_S = 120.0  # [s] a finished process keeps its links open this long for the rest
SETTLE_S = 0.5  # [s] after a failure, for the other processes to report theirs
PROGRESS_STEPS = 100  # progress reports per run: one per percent (a display's 25 % lands)

# Lockstep-only fault and traffic models: refused rather than silently ignored.
LOCKSTEP_ONLY = (
    "faults.can_drop_probability",
    "faults.can_corrupt_probability",
    "faults.uart_outage",
    "faults.stop_after_s",
    "link.can.extra_traffic",
)

# The firmware's per-tick row: state, input ages, then control internals and τ.
AGE_COLUMNS = ("age_reference_us", "age_fix_us", "age_yaw_us", "age_depth_us")
CONTROL_COLUMNS = (
    COLUMNS[COLUMNS.index("u_d") : COLUMNS.index("z3w") + 1]
    + COLUMNS[COLUMNS.index("tau_u") : COLUMNS.index("tau_r_cmd") + 1]
)
FW_COLUMNS = ("state", *AGE_COLUMNS, *CONTROL_COLUMNS)


# --- configuration --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class LinkPlan:
    """Which transports a real-time run uses (backend names of :mod:`hil_bridge.transports`)."""

    uart: str  # SERIAL_BACKENDS key: "pty" (a pty pair) or "device" (a real port / URL)
    uart_url: str  # the device path or URL ("" for a pty)
    can: str  # CAN_BACKENDS key: "socketcand" (the hub) or "socketcan" (a real interface)
    can_channel: str

    @property
    def firmware_process(self) -> bool:
        """True when both links are emulated: the firmware runs in its own process.

        With a real UART device or a real CAN interface the board on the bench is the
        firmware, and none is started.
        """
        return self.uart == "pty" and self.can == "socketcand"


def plan_links(scn: Scenario) -> LinkPlan:
    """The transports the scenario's ``link.uart.port`` and ``link.can.*`` select."""
    port = scn["link.uart.port"]
    uart = "device" if port else "pty"
    can = scn["link.can.interface"]
    if uart not in SERIAL_BACKENDS:  # pragma: no cover - the registry defines both names
        raise ScenarioError("link.uart.port", port, f"one of {', '.join(SERIAL_BACKENDS)}")
    if can not in CAN_BACKENDS or can == "emulated":
        allowed = ", ".join(k for k in CAN_BACKENDS if k != "emulated")
        raise ScenarioError("link.can.interface", can, f"one of {allowed} in real time")
    channel = scn["link.can.channel"]
    if not channel:
        raise ScenarioError("link.can.channel", channel, "a non-empty channel name")
    return LinkPlan(uart, port, can, channel)


def check_realtime(scn: Scenario) -> None:
    """Refuse parameters the real-time mode does not model (lockstep faults, traffic)."""
    for key in LOCKSTEP_ONLY:
        default = PARAMS_BY_KEY[key].default
        if scn[key] != default:
            raise ScenarioError(
                key,
                scn[key],
                f"{default!r} with mode = 'realtime' (this fault or traffic model is "
                "lockstep only: use mode = 'lockstep')",
            )


def _meter_params(scn: Scenario) -> UartMeterParams:
    return UartMeterParams(scn["link.uart.baud"], scn["link.uart.tx_buffer_bytes"])


# --- HAL piece ------------------------------------------------------------------------------


class HorizonCanPort(CanPort):
    """A CAN port that hands out only frames stamped at or before ``horizon_us``.

    The world's tick at ``t_k`` must not apply a PWM frame that arrived after ``t_k``
    (while the tick itself was running late): such a frame is held for the next tick, so
    the plant's deadline check counts it as late, as the lockstep run would.

    ``offset_us`` is subtracted from every stamp first: a real SocketCAN interface stamps
    frames on the kernel's CLOCK_REALTIME, which this rebases to the run's common start.
    """

    def __init__(self, inner: CanPort, offset_us: int = 0) -> None:
        self.inner = inner
        self.horizon_us = 0  # [µs]
        self.offset_us = offset_us  # [µs] subtracted from the inner port's stamps
        self._held: list[CanFrame] = []

    def _next(self) -> CanFrame | None:
        frame = self.inner.recv()
        if frame is None or self.offset_us == 0:
            return frame
        return CanFrame(frame.timestamp_us - self.offset_us, frame.arbitration_id, frame.data)

    def send(self, arbitration_id: int, data: bytes) -> bool:
        """Send through."""
        return self.inner.send(arbitration_id, data)

    def recv(self) -> CanFrame | None:
        """The oldest frame stamped ≤ ``horizon_us``, or None."""
        if not self._held:
            frame = self._next()
            if frame is None:
                return None
            self._held.append(frame)
        if self._held[0].timestamp_us > self.horizon_us:
            # read the rest now: later frames must not overtake the held one
            while (frame := self._next()) is not None:
                self._held.append(frame)
            return None
        return self._held.pop(0)


# --- what the processes report --------------------------------------------------------------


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


def _port_counts(port: Any) -> dict[str, int]:
    names = ("tx_frames", "tx_full", "rx_frames", "rx_skipped")
    return {n: int(getattr(port, n)) for n in names if hasattr(port, n)}


def _serial_report(description: str, port: MeteredSerial) -> SerialReport:
    return SerialReport(
        description, dict(port.tick_bytes), port.bytes_written, port.bytes_dropped, port.os_dropped
    )


# --- the processes --------------------------------------------------------------------------


def _stop_requested(conn: Connection) -> bool:
    while conn.poll():
        if conn.recv()[0] == "stop":
            return True
    return False


class _FirmwareSide:
    """The STM32: FirmwareApp over the pty slave and a socketcand client of the hub."""

    def __init__(self, scn: Scenario, plan: LinkPlan, *, slave_path: str, hub_port: int) -> None:
        self.scn = scn
        self.clock = WallClock()
        self._closers: list[Callable[[], None]] = []
        raw = open_serial("pty", path=slave_path)
        self._closers.append(getattr(raw, "close", lambda: None))
        self.uart = MeteredSerial(raw, self.clock, _meter_params(scn))
        self.can = open_can("socketcand", port=hub_port, channel=plan.can_channel)
        self._closers.append(getattr(self.can, "close", lambda: None))
        self.uart_description = f"pty slave {slave_path}"
        self.app = FirmwareApp(
            Hal(self.clock, self.uart, self.can, CapturePwm()),
            fil.control_factory(scn),
            fil.app_config(scn),  # the lockstep run's firmware configuration
        )

    def ready_info(self) -> dict[str, Any]:
        return {}

    def run(
        self, conn: Connection, *, t0_ns: int, n_ticks: int, spin_us: int
    ) -> FirmwareReport | None:
        self.clock.start(t0_ns)
        phase_ns = self.scn["link.stm32_phase_us"] * 1000
        pacer = TickPacer(PacerParams(t0_ns, phase_ns, spin_ns=spin_us * 1000), n_ticks)
        rows = np.full((n_ticks, len(FW_COLUMNS)), np.nan)
        compute = np.zeros(n_ticks)
        cpu = np.zeros(n_ticks)
        for k in range(n_ticks):
            pacer.wait(k)
            if _stop_requested(conn):
                return None
            a, a_cpu = time.perf_counter_ns(), time.thread_time_ns()
            report = self.app.tick()
            cpu[k] = (time.thread_time_ns() - a_cpu) * 1e-3
            compute[k] = (time.perf_counter_ns() - a) * 1e-3
            _firmware_row(rows[k], report)
        app = self.app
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
            uart=_serial_report(self.uart_description, self.uart),
            can_port=_port_counts(self.can),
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


class _WorldSide:
    """Plant, sensor and actuator nodes, the Jetson, the planner, the ground-station link."""

    def __init__(self, scn: Scenario, plan: LinkPlan, *, hub_port: int | None) -> None:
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
            raw = open_serial("device", url=plan.uart_url, baudrate=scn["link.uart.baud"])
            self._closers.append(getattr(raw, "close", lambda: None))
            self.uart_description = f"device {plan.uart_url}"
        self.slave_path = self.pair.slave_path if self.pair is not None else None
        self.uart = MeteredSerial(raw, self.clock, _meter_params(scn))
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
        url = scn["gcs.url"]
        self.gcs = GcsEndpoint(url) if url else None
        if self.gcs is not None:
            self._closers.append(self.gcs.close)
        self.planner = closed_loop.make_planner(scn)
        self.jetson = JetsonNode(
            self.planner,
            self.clock,
            self.uart,
            fil.signing_config(scn),
            gcs_out=self.gcs.forward if self.gcs is not None else None,
            gcs_in=self.gcs.poll if self.gcs is not None else None,
        )
        x0, y0, z0, th0 = closed_loop.initial_pose(scn, self.planner)
        plant = Plant(
            closed_loop.make_plant_params(scn),
            (x0, y0, z0, th0),
            closed_loop.make_disturbance(scn),
            substep_us=scn["plant.substep_us"],
        )
        sensors = closed_loop.make_sensors(scn)
        # one CAN connection carries the three plant nodes (a bench PC emulating them)
        self.node = PlantNode(
            plant,
            imu=sensors.imu,
            depth=sensors.depth,
            fix=sensors.position,
            act_port=self.act,
            imu_port=self.can,
            depth_port=self.can,
            ideal_actuators=scn["actuators"] == "ideal",
            on_fix=self.jetson.set_fix,
        )
        self.nominal = closed_loop.make_controller_params(scn).model

    def ready_info(self) -> dict[str, Any]:
        return {"slave_path": self.slave_path}

    def run(
        self,
        conn: Connection,
        *,
        t0_ns: int,
        n_ticks: int,
        spin_us: int,
        release_slave: bool,
    ) -> WorldReport | None:
        self.clock.start(t0_ns)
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
            if _stop_requested(conn):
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
            if (k + 1) * PROGRESS_STEPS // n_ticks != k * PROGRESS_STEPS // n_ticks:
                conn.send(("progress", k + 1))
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
            uart=_serial_report(self.uart_description, self.uart),
            can_port=_port_counts(self.can),
            can_description=self.can_description,
            gcs=asdict(self.gcs.stats) if self.gcs is not None else None,
        )

    def _fill_row(
        self, ts: TimeSeries, k: int, t_us: int, s: Any, tau_act: tuple[float, float, float]
    ) -> None:
        """Truth, reference, errors, τ acting and the true lumped disturbance (as fil)."""
        ref = self.planner.reference(t_us)
        row = ts.data[k]
        c = ts.index
        row[c["t_s"]] = t_us * 1e-6
        row[c["x"] : c["x"] + 7] = (s.x, s.y, s.z, s.theta, s.u, s.r, s.w)
        row[c["x_r"] : c["x_r"] + 7] = (ref.x, ref.y, ref.z, ref.theta, ref.u, ref.r, ref.w)
        e = body_errors(Pose(ref.x, ref.y, ref.z, ref.theta), Pose(s.x, s.y, s.z, s.theta))
        row[c["x_e"] : c["x_e"] + 4] = (e.x_e, e.y_e, e.z_e, e.theta_e)
        row[c["tau_u_act"] : c["tau_u_act"] + 3] = tau_act
        plant = self.node.plant
        omega = plant.disturbance.omega(t_us)
        water = plant.disturbance.water_velocity(t_us)
        du, dr, dw = accelerations(plant.params, s, tau_act, omega, water)
        n = self.nominal
        # true lumped disturbance: true acceleration − b_nom·τ (Eq. 12 channels)
        row[c["f_u"] : c["f_u"] + 3] = (
            du - n.a3 * tau_act[0],
            dr - n.b3 * tau_act[2],
            dw - n.c3 * tau_act[1],
        )
        ts.rows = k + 1

    def close(self) -> None:
        for closer in reversed(self._closers):
            with contextlib.suppress(Exception):
                closer()


def _recv(conn: Connection, timeout_s: float) -> tuple[Any, ...]:
    if not conn.poll(timeout_s):
        raise RealtimeError(f"no word from the coordinator within {timeout_s:g} s")
    msg: tuple[Any, ...] = conn.recv()
    return msg


def _quiet_partial_reads(record: logging.LogRecord) -> bool:
    # python-can's socketcand client warns whenever one recv() ends inside a frame, which
    # is routine on a busy bus; its other warnings stay
    return not record.getMessage().startswith("Got incomplete message")


def _child_main(conn: Connection, role: str, scn: Scenario, plan: LinkPlan) -> None:
    """Entry point of a real-time process: config → ready → go → done → close."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the coordinator stops us
    logging.getLogger("can.interfaces.socketcand.socketcand").addFilter(_quiet_partial_reads)
    side: _FirmwareSide | _WorldSide | None = None
    try:
        msg = _recv(conn, READY_TIMEOUT_S)
        if msg[0] != "config":
            return
        if role == FIRMWARE:
            side = _FirmwareSide(scn, plan, **msg[1])
        else:
            side = _WorldSide(scn, plan, **msg[1])
        conn.send(("ready", side.ready_info()))
        msg = _recv(conn, READY_TIMEOUT_S)
        if msg[0] != "go":
            return
        report = side.run(conn, **msg[1])
        if report is None:
            return
        conn.send(("done", report))
        _recv(conn, CLOSE_TIMEOUT_S)  # "close": the other process is done with the links
    except BaseException as exc:
        with contextlib.suppress(OSError, ValueError):
            conn.send(("error", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
        raise SystemExit(1) from None
    finally:
        if side is not None:
            side.close()
        conn.close()


# --- the coordinator ------------------------------------------------------------------------


@dataclass
class _Child:
    name: str
    proc: Any  # multiprocessing.context.SpawnProcess
    conn: Connection
    error: str | None = None
    eof: bool = False
    finished: bool = False  # sent what was waited for last


@dataclass
class _Supervisor:
    """Starts the processes, routes their messages, and stops them whatever happens."""

    ctx: Any
    children: dict[str, _Child] = field(default_factory=dict)

    def spawn(self, name: str, scn: Scenario, plan: LinkPlan) -> None:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(
            target=_child_main, args=(child, name, scn, plan), name=f"tasr-fil-{name}", daemon=True
        )
        proc.start()
        child.close()
        self.children[name] = _Child(name, proc, parent)

    def send(self, name: str, msg: tuple[Any, ...]) -> None:
        c = self.children[name]
        try:
            c.conn.send(msg)
        except (OSError, ValueError):
            self._fail(c)

    def wait_for(
        self,
        kind: str,
        names: list[str],
        timeout_s: float,
        on_progress: Callable[[int], None] | None = None,
    ) -> dict[str, Any]:
        """Wait until every process in ``names`` has sent ``kind``; fail on any death."""
        got: dict[str, Any] = {}
        deadline = time.monotonic() + timeout_s
        while len(got) < len(names):
            left = deadline - time.monotonic()
            if left <= 0:
                missing = ", ".join(n for n in names if n not in got)
                raise RealtimeError(
                    f"timed out after {timeout_s:g} s waiting for the {missing} process "
                    f"to be {kind}"
                )
            objects: dict[Any, tuple[_Child, bool]] = {}
            for c in self.children.values():
                if not c.eof:
                    objects[c.conn] = (c, True)
                if not c.finished:
                    objects[c.proc.sentinel] = (c, False)
            for obj in mp_wait(list(objects), timeout=min(left, 1.0)):
                c, is_conn = objects[obj]
                if not is_conn:
                    self._fail(c)  # it exited before sending what it owed
                try:
                    msg = c.conn.recv()
                except (EOFError, OSError):
                    c.eof = True
                    continue  # its sentinel tells the rest
                if msg[0] == "error":
                    c.error = msg[1]
                    self._fail(c)
                elif msg[0] == "progress" and on_progress is not None:
                    on_progress(int(msg[1]))
                elif msg[0] == kind and c.name in names:
                    got[c.name] = msg[1]
                    c.finished = kind == "done"
        return got

    def _drain_errors(self, c: _Child) -> None:
        with contextlib.suppress(EOFError, OSError):
            while not c.eof and c.conn.poll():
                msg = c.conn.recv()
                if msg[0] == "error":
                    c.error = msg[1]

    def _fail(self, first: _Child) -> NoReturn:
        """Give the others a moment to report, then raise naming the process(es)."""
        end = time.monotonic() + SETTLE_S
        while time.monotonic() < end:
            for c in self.children.values():
                self._drain_errors(c)
            if all(c.proc.exitcode is not None for c in self.children.values()):
                break
            time.sleep(0.02)
        failed = [
            c
            for c in self.children.values()
            if c.error is not None or c.proc.exitcode not in (None, 0)
        ]
        if first not in failed:
            failed.insert(0, first)
        # the one that died without a word is the cause; the others saw its link close
        failed.sort(key=lambda c: (c.error is not None, c is not first))
        head, rest = failed[0], failed[1:]
        detail = head.error or "ended without reporting an error"
        others = "; ".join(
            f"the {c.name} process (exit code {c.proc.exitcode}): "
            f"{c.error or 'ended without reporting an error'}"
            for c in rest
        )
        raise RealtimeChildError(head.name, head.proc.exitcode, detail, others)

    def close_all(self) -> None:
        """Tell the finished processes to close their links, and wait for them."""
        for c in self.children.values():
            with contextlib.suppress(OSError, ValueError):
                c.conn.send(("close",))
        end = time.monotonic() + STOP_TIMEOUT_S
        for c in self.children.values():
            c.proc.join(max(0.0, end - time.monotonic()))

    def shutdown(self) -> None:
        """Stop every process still running: ask, then SIGTERM, then SIGKILL."""
        alive = [c for c in self.children.values() if c.proc.is_alive()]
        for c in alive:
            with contextlib.suppress(OSError, ValueError):
                c.conn.send(("stop",))
        end = time.monotonic() + STOP_TIMEOUT_S
        for c in alive:
            c.proc.join(max(0.0, end - time.monotonic()))
        for c in alive:
            if c.proc.is_alive():
                c.proc.terminate()
                c.proc.join(1.0)
            if c.proc.is_alive():
                c.proc.kill()
                c.proc.join(1.0)
        for c in self.children.values():
            c.conn.close()
            with contextlib.suppress(ValueError):
                c.proc.close()


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """In the main thread, the first SIGTERM raises RunInterrupted; later ones are ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    fired = False

    def handler(signum: int, frame: FrameType | None) -> None:
        nonlocal fired
        if not fired:  # once: a second SIGTERM must not interrupt the cleanup
            fired = True
            raise RunInterrupted(signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@dataclass
class RealtimeResult:
    """A real-time run."""

    run: RunResult
    fatal_violations: list[str]
    files: list[Path]


@dataclass
class _Collected:
    world: WorldReport
    firmware: FirmwareReport | None
    hub_frames: list[HubFrame]
    hub_stats: dict[str, Any] | None
    wall_s: float


def run(
    scn: Scenario,
    progress: ProgressFn | None = None,
    out_dir: Path | None = None,
    *,
    spin_us: int = DEFAULT_SPIN_US,
) -> RealtimeResult:
    """Run the scenario in real time (see the module doc); write files into ``out_dir``."""
    check_realtime(scn)
    fil.check_fatal(scn)
    fil.signing_config(scn)  # a bad key is refused before any process starts
    plan = plan_links(scn)
    n_ticks = closed_loop.make_planner(scn).tick_count
    collected = _run_processes(scn, plan, n_ticks, progress, spin_us)
    ts = _merge(collected, n_ticks)
    summary = closed_loop.summarize(scn, ts)
    summary["mode"] = "realtime"
    timing, fatal = _timing_section(scn, plan, collected, spin_us)
    summary["timing"] = timing
    summary["links"] = _link_section(collected)
    fw = collected.firmware
    if fw is not None:
        states = fw.rows[:, 0]
        summary["firmware_state"] = {
            "final": fw.final_state,
            "failsafe_entries": fw.counters["failsafe_entries"],
            "arm_refused": fw.counters["arm_refused"],
            "tracking_ticks": int((states == int(State.TRACKING)).sum()),
        }
    files: list[Path] = []
    if out_dir is not None and scn["output.mcap"]:
        files = _record(scn, out_dir, ts, collected)
    result = RunResult(scn, ts, summary, collected.wall_s)
    return RealtimeResult(result, fatal, files)


def _run_processes(
    scn: Scenario, plan: LinkPlan, n_ticks: int, progress: ProgressFn | None, spin_us: int
) -> _Collected:
    sup = _Supervisor(mp.get_context("spawn"))
    hub: SocketcandHub | None = None
    hub_clock = WallClock()
    names = [WORLD, FIRMWARE] if plan.firmware_process else [WORLD]
    with contextlib.ExitStack() as stack:
        stack.enter_context(_sigterm_raises())
        if plan.can == "socketcand":
            # Unpaced: the hub's paced mode waits in epoll, whose timeout is whole ms, so it
            # relays about one frame per ms (135 µs is an 8-byte frame at 1 Mbit/s). Bus
            # load is charged per tick from the frames' bit lengths instead.
            hub = SocketcandHub(channels=(plan.can_channel,), bitrate=None, clock=hub_clock)
            stack.enter_context(_hub_running(hub))
        stack.callback(sup.shutdown)
        for name in names:
            sup.spawn(name, scn, plan)
        hub_port = hub.port if hub is not None else None
        sup.send(WORLD, ("config", {"hub_port": hub_port}))
        info = sup.wait_for("ready", [WORLD], READY_TIMEOUT_S)[WORLD]
        if plan.firmware_process:
            assert hub_port is not None
            sup.send(FIRMWARE, ("config", {"slave_path": info["slave_path"], "hub_port": hub_port}))
            sup.wait_for("ready", [FIRMWARE], READY_TIMEOUT_S)
        t0 = time.monotonic_ns() + START_MARGIN_NS
        hub_clock.start(t0)
        sup.send(
            WORLD,
            (
                "go",
                {
                    "t0_ns": t0,
                    "n_ticks": n_ticks,
                    "spin_us": spin_us,
                    "release_slave": plan.firmware_process,
                },
            ),
        )
        if plan.firmware_process:
            sup.send(FIRMWARE, ("go", {"t0_ns": t0, "n_ticks": n_ticks, "spin_us": spin_us}))
        on_progress = None if progress is None else (lambda k: progress(k, n_ticks))
        timeout = n_ticks * CONTROL_PERIOD_US * 1e-6 + START_MARGIN_NS * 1e-9 + END_MARGIN_S
        reports = sup.wait_for("done", names, timeout, on_progress)
        wall = (time.monotonic_ns() - t0) * 1e-9
        sup.close_all()
        frames = hub.drain_log() if hub is not None else []
        hub_stats = asdict(hub.stats()) if hub is not None else None
    return _Collected(reports[WORLD], reports.get(FIRMWARE), frames, hub_stats, wall)


@contextlib.contextmanager
def _hub_running(hub: SocketcandHub) -> Iterator[SocketcandHub]:
    """The hub's thread for the block; a hub failure is raised only if nothing else was."""
    hub.start()
    try:
        yield hub
    except BaseException:
        with contextlib.suppress(BridgeError):
            hub.stop()
        raise
    hub.stop()


# --- results --------------------------------------------------------------------------------


def _merge(c: _Collected, n_ticks: int) -> TimeSeries:
    """World rows plus the firmware's internals and τ, tick by tick (tick k ↔ t_k)."""
    ts = TimeSeries(n_ticks)
    ts.data[:] = c.world.data
    ts.rows = c.world.rows
    fw = c.firmware
    if fw is None:
        return ts
    n = min(ts.rows, fw.rows.shape[0])
    base = 1 + len(AGE_COLUMNS)
    ctl = fw.rows[:n, base:]
    u_d, tau_u = ts.index["u_d"], ts.index["tau_u"]
    n_td = COLUMNS.index("z3w") + 1 - COLUMNS.index("u_d")
    ts.data[:n, u_d : u_d + n_td] = ctl[:, :n_td]
    # a tick without a control result applied zero τ (as the lockstep run records it)
    ts.data[:n, tau_u : tau_u + 6] = np.nan_to_num(ctl[:, n_td:], nan=0.0)
    return ts


def _tick_counts(values: dict[int, int], n_ticks: int) -> list[int]:
    return [values.get(k, 0) for k in range(n_ticks)]


def _can_bits(frames: list[HubFrame]) -> dict[int, int]:
    bits: dict[int, int] = {}
    for f in frames:
        k = f.t_us // CONTROL_PERIOD_US
        bits[k] = bits.get(k, 0) + can_frame_bits(len(f.data), f.extended)
    return bits


def _pct(values: list[int], q: float) -> int | None:
    return int(np.percentile(values, q)) if values else None


def _timing_section(
    scn: Scenario, plan: LinkPlan, c: _Collected, spin_us: int
) -> tuple[dict[str, Any], list[str]]:
    """The lockstep-shaped ``timing`` section plus ``timing.realtime``; the fatal list."""
    w, fw = c.world, c.firmware
    n = w.rows
    inputs = ("reference", "fix", "yaw", "depth")
    freshness: dict[str, Any] = {}
    for i, name in enumerate(inputs):
        if fw is None:
            freshness[name] = {
                "stale_ticks": None,
                "stale_limit_us": None,
                "failsafe_limit_us": None,
                "age_p50_us": None,
                "age_max_us": None,
            }
            continue
        tracking = fw.rows[:, 0] == int(State.TRACKING)
        ages = fw.rows[tracking, 1 + i]
        ages_l = [int(a) for a in ages[~np.isnan(ages)]]
        freshness[name] = {
            "stale_ticks": fw.counters["stale"][name],
            "stale_limit_us": fw.stale_limits_us[i],
            "failsafe_limit_us": fw.failsafe_limits_us[i],
            "age_p50_us": _pct(ages_l, 50),
            "age_max_us": max(ages_l) if ages_l else None,
        }
    baud = scn["link.uart.baud"]
    uart_budget = uart_budget_bytes(baud)
    static = budget.budget_report(
        budget.LinkConfig(
            baud=baud,
            can_bitrate=scn["link.can.bitrate"],
            profile=scn["link.telemetry"],
            signing=scn["link.signing"],
        )
    )
    uart: dict[str, Any] = {}
    for direction, rep in (
        ("jetson_to_stm32", w.uart),
        ("stm32_to_jetson", fw.uart if fw is not None else None),
    ):
        per_tick = _tick_counts(rep.tick_bytes, n) if rep is not None else []
        uart[direction] = {
            "budget_bytes_per_tick": uart_budget,
            "max_bytes_per_tick": max(per_tick) if per_tick else 0,
            "mean_bytes_per_tick": float(np.mean(per_tick)) if per_tick else 0.0,
            "over_budget_ticks": sum(1 for b in per_tick if b > uart_budget),
            "dropped_bytes": (rep.dropped + rep.os_dropped) if rep is not None else 0,
            "measured": rep is not None,
        }
    for u in static.uart:
        d = uart[u.direction.value]
        d["schedule_worst_tick_bytes"] = u.worst_tick_bytes
        d["schedule_fits"] = u.fits
        d["does_not_fit"] = list(u.not_fitting)
    can_budget = can_budget_bits(scn["link.can.bitrate"])
    bits = _can_bits(c.hub_frames)
    per_tick_bits = _tick_counts(bits, n)
    can_over = sum(1 for b in per_tick_bits if b > can_budget)
    measured_can = c.hub_stats is not None
    can = {
        "budget_bits_per_tick": can_budget,
        "max_bits_per_tick": max(per_tick_bits) if per_tick_bits else 0,
        "max_load": (max(per_tick_bits) / can_budget) if per_tick_bits else 0.0,
        "mean_load": (sum(per_tick_bits) / (can_budget * n)) if n else 0.0,
        "over_budget_ticks": can_over,
        "schedule_worst_tick_bits": static.can.worst_tick_bits,
        "schedule_fits": static.can.fits,
        "does_not_fit": list(static.can.not_fitting),
        "measured": measured_can,
    }
    world_jit = jitter_stats(w.lateness_us[:n])
    fw_jit = jitter_stats(fw.lateness_us) if fw is not None else None
    missed = world_jit.missed_periods + (fw_jit.missed_periods if fw_jit is not None else 0)
    deadline = {
        "pwm_deadline_misses": w.plant["deadline_misses"],
        "pwm_ticks_received": w.plant["pwm_ticks"],
        "ticks_checked": w.plant["ticks_checked"],
        "missed_periods": missed,
    }
    stale_total = sum(int(v["stale_ticks"] or 0) for v in freshness.values())
    failsafe = fw.counters["failsafe_entries"] if fw is not None else 0
    violations = {
        "freshness": stale_total + failsafe,
        "budget": sum(d["over_budget_ticks"] for d in uart.values()) + can_over,
        "deadline": w.plant["deadline_misses"] + missed,
    }
    checks = fil.check_fatal(scn)
    fatal = [f"{k}: {violations[k]} violation(s)" for k in checks if violations[k] > 0]
    realtime: dict[str, Any] = {
        "firmware_process": fw is not None,
        "links": {
            "uart": plan.uart,
            "uart_world": w.uart.description,
            "uart_stm32": fw.uart.description if fw is not None else None,
            "can": plan.can,
            "can_world": w.can_description,
            "can_channel": plan.can_channel,
        },
        "start_margin_ms": START_MARGIN_NS / 1e6,
        "spin_us": spin_us,
        "stm32_phase_us": scn["link.stm32_phase_us"],
        "world": {
            **world_jit.as_dict(),
            "compute_us": spread(w.compute_us[:n]),
            "compute_cpu_us": spread(w.cpu_us[:n]),
        },
        "stm32": (
            {
                **fw_jit.as_dict(),
                "compute_us": spread(fw.compute_us),
                "compute_cpu_us": spread(fw.cpu_us),
            }
            if fw is not None and fw_jit is not None
            else None
        ),
        "wall_s": c.wall_s,
    }
    section = {
        "freshness": freshness,
        "uart": uart,
        "can": can,
        "deadline": deadline,
        "violations": violations,
        "fatal": list(checks),
        "realtime": realtime,
    }
    return section, fatal


def _nonzero(counts: dict[str, int]) -> dict[str, int]:
    return {k: v for k, v in counts.items() if k != "frames_ok" and v}


def _link_section(c: _Collected) -> dict[str, Any]:
    """Bytes and frames per link direction, receiver errors by kind, hub and GCS counters."""
    w, fw = c.world, c.firmware
    out: dict[str, Any] = {
        "uart_jetson_to_stm32": {
            "bytes_written": w.uart.bytes_written,
            "bytes_dropped": w.uart.dropped + w.uart.os_dropped,
            "frames_ok": fw.mavlink_rx["frames_ok"] if fw is not None else None,
            "errors": _nonzero(fw.mavlink_rx) if fw is not None else None,
            "receiver": fw.mavlink_rx if fw is not None else None,
        },
        "uart_stm32_to_jetson": {
            "bytes_written": fw.uart.bytes_written if fw is not None else None,
            "bytes_dropped": (fw.uart.dropped + fw.uart.os_dropped) if fw is not None else None,
            "frames_ok": w.jetson_rx["frames_ok"],
            "errors": _nonzero(w.jetson_rx),
            "receiver": w.jetson_rx,
        },
        "can": {
            "hub": c.hub_stats,
            "plant_port": w.can_port,
            "stm32_port": fw.can_port if fw is not None else None,
            "stm32_rx_frames_ok": fw.can_rx["frames_ok"] if fw is not None else None,
            "stm32_rx_errors": _nonzero(fw.can_rx) if fw is not None else None,
            "plant_rx_errors": w.plant_rx_errors,
        },
        "jetson": w.jetson,
        "gcs": w.gcs,
    }
    return out


# --- recording ------------------------------------------------------------------------------

RT_TIMING_SCHEMA = {
    "title": "tasr.RealtimeTickTiming",
    "type": "object",
    "description": "Per-tick wall-clock timing of a real-time run and link use against budgets",
    "properties": {
        "tick": {"type": "integer"},
        "world_lateness_us": {"type": "integer"},
        "stm32_lateness_us": {"type": ["integer", "null"]},
        "stm32_compute_us": {"type": ["number", "null"], "description": "wall time of the tick"},
        "stm32_cpu_us": {"type": ["number", "null"], "description": "CPU time of the tick"},
        "world_compute_us": {"type": "number"},
        "world_cpu_us": {"type": "number"},
        "uart_jetson_to_stm32_bytes": {"type": "integer"},
        "uart_stm32_to_jetson_bytes": {"type": ["integer", "null"]},
        "uart_budget_bytes": {"type": "integer"},
        "can_bits": {"type": "integer"},
        "can_budget_bits": {"type": "integer"},
    },
}
HUB_FRAME_SCHEMA = {
    "title": "tasr.HubCanFrame",
    "type": "object",
    "description": "A CAN frame relayed by the socketcand hub (stamped at relay, wall µs)",
    "properties": {
        "t_us": {"type": "integer"},
        "sender": {"type": "string"},
        "id": {"type": "integer"},
        "extended": {"type": "boolean"},
        "data_hex": {"type": "string"},
        "receivers": {"type": "integer"},
    },
}


_TRUTH = ("x", "y", "z", "theta", "u", "r", "w")
_REF = ("x_r", "y_r", "z_r", "theta_ref", "u_ref", "r_ref", "w_ref")


def _num(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def _record(scn: Scenario, out_dir: Path, ts: TimeSeries, c: _Collected) -> list[Path]:
    """run.mcap (/tick, /timing/realtime, /can/frames) and run.log (candump of the hub)."""
    mcap_path = out_dir / "run.mcap"
    files = [mcap_path]
    meta = {"scenario": {"json": json.dumps(scn.to_dict(), sort_keys=True), "source": scn.source}}
    w, fw = c.world, c.firmware
    n = ts.rows
    bits = _can_bits(c.hub_frames)
    budget_b = uart_budget_bytes(scn["link.uart.baud"])
    can_budget = can_budget_bits(scn["link.can.bitrate"])
    col = ts.index
    with Recorder(mcap_path, metadata=meta) as rec:
        rec.channel("/tick", fil.TICK_SCHEMA)
        rec.channel("/timing/realtime", RT_TIMING_SCHEMA)
        rec.channel("/can/frames", HUB_FRAME_SCHEMA)
        for k in range(n):
            row = ts.data[k]
            t_ns = k * CONTROL_PERIOD_US * 1000
            state = "UNKNOWN"
            firmware: dict[str, float | None] = {}
            if fw is not None and k < fw.rows.shape[0]:
                state = State(int(fw.rows[k, 0])).name
                firmware = {
                    name: _num(fw.rows[k, 1 + len(AGE_COLUMNS) + i])
                    for i, name in enumerate(CONTROL_COLUMNS)
                }
            rec.write(
                "/tick",
                t_ns,
                {
                    "t_s": float(row[col["t_s"]]),
                    "state": state,
                    "truth": {n_: _num(row[col[n_]]) for n_ in _TRUTH},
                    "reference": {
                        n_: _num(row[col[c_]]) for n_, c_ in zip(_TRUTH, _REF, strict=True)
                    },
                    "errors": {n_: _num(row[col[n_]]) for n_ in ("x_e", "y_e", "z_e", "theta_e")},
                    "firmware": firmware,
                    "tau_acting": [
                        _num(row[col[n_]]) for n_ in ("tau_u_act", "tau_w_act", "tau_r_act")
                    ],
                },
            )
            rec.write(
                "/timing/realtime",
                t_ns,
                {
                    "tick": k,
                    "world_lateness_us": int(w.lateness_us[k]),
                    "stm32_lateness_us": int(fw.lateness_us[k]) if fw is not None else None,
                    "stm32_compute_us": float(fw.compute_us[k]) if fw is not None else None,
                    "stm32_cpu_us": float(fw.cpu_us[k]) if fw is not None else None,
                    "world_compute_us": float(w.compute_us[k]),
                    "world_cpu_us": float(w.cpu_us[k]),
                    "uart_jetson_to_stm32_bytes": w.uart.tick_bytes.get(k, 0),
                    "uart_stm32_to_jetson_bytes": (
                        fw.uart.tick_bytes.get(k, 0) if fw is not None else None
                    ),
                    "uart_budget_bytes": budget_b,
                    "can_bits": bits.get(k, 0),
                    "can_budget_bits": can_budget,
                },
            )
        for f in c.hub_frames:
            if f.t_us < 0:
                continue
            rec.write(
                "/can/frames",
                f.t_us * 1000,
                {
                    "t_us": f.t_us,
                    "sender": f.sender,
                    "id": f.arbitration_id,
                    "extended": f.extended,
                    "data_hex": f.data.hex(),
                    "receivers": f.receivers,
                },
            )
    if c.hub_frames:
        log_path = out_dir / "run.log"
        with CandumpWriter(log_path, scn["link.can.channel"]) as candump:
            for f in c.hub_frames:
                if f.t_us >= 0 and not f.extended:
                    candump.write(f.t_us, f.arbitration_id, f.data)
        files.append(log_path)
    return files


__all__ = [
    "FW_COLUMNS",
    "LOCKSTEP_ONLY",
    "FirmwareReport",
    "HorizonCanPort",
    "LinkPlan",
    "RealtimeResult",
    "WorldReport",
    "check_realtime",
    "plan_links",
    "run",
]
