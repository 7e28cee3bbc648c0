"""Lockstep mode: firmware-in-the-loop over emulated UART and CAN in virtual time.

Planner → UART/MAVLink → STM32 → CAN → plant. One integer-µs scheduler owns time. Every
20 ms tick, in this order:

1. t_k, priority 0 — the plant's nodes: the actuator node applies the PWM (or τ) frames
   that have arrived, the plant is integrated to t_k, the IMU, depth and DVL nodes sample it and
   send their CAN frames, the global locating system hands its fix to the Jetson;
2. t_k, priority 1 — the Jetson: reference for t_k + 20 ms, position fix, heartbeat,
   commands, over the UART;
3. t_k + ``link.stm32_phase_us``, priority 2 — the STM32 firmware tick (:mod:`firmware_py.
   stm32.app`), which writes its PWM frames to the CAN bus and its telemetry to the UART.

The ports are the emulated links of :mod:`hil_bridge.ports` (bytes and frames delivered
when serialization and latency allow) and the HAL taps that record the firmware's I/O; the
rig is built by :mod:`hil_bridge.assembly`. With ``link.ideal`` and a zero phase,
everything arrives at once and the run reproduces the in-process loop. The same scenario
and seed give a bit-identical recording.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from firmware_py.jetson.node import JetsonNode
from firmware_py.jetson.planner import Planner
from firmware_py.reference.backstepping import BodyErrors, Pose, body_errors
from firmware_py.reference.params import NominalModel
from firmware_py.signals import CONTROL_PERIOD_US, Reference
from firmware_py.stm32.app import FirmwareApp, State, TickReport, failsafe_pulses
from firmware_py.stm32.hal import Hal
from hil_bridge import assembly
from hil_bridge.config import Config
from hil_bridge.errors import RunAborted
from hil_bridge.faults.runtime import FaultRuntime
from hil_bridge.full_chain import LawLog
from hil_bridge.lockstep_sections import allocation_section, link_section, timing_section
from hil_bridge.plant_node import PlantNode
from hil_bridge.ports.can_emulated import EmulatedCanBus
from hil_bridge.ports.gcs import GcsEndpoint
from hil_bridge.ports.nvstorage import MemoryNvStorage
from hil_bridge.ports.taps import CapturePwm, TapCan, TapSerial, TickIo
from hil_bridge.ports.uart_emulated import UartPair
from hil_bridge.recording import CandumpWriter, ChannelWriter, Recorder, TlogWriter
from hil_bridge.recording.lockstep import (
    listen,
    listen_firmware,
    listen_jetson,
    record_end,
    record_start,
    record_tick,
)
from hil_bridge.scheduler import Scheduler
from hil_bridge.summary import (
    FirmwareState,
    RunResult,
    summarize,
)
from hil_bridge.timeseries import TimeSeries, write_control_row, write_world_row
from protocols.can_codec import acceptance_filters, receiving_messages

ProgressFn = Callable[[int, int], None]
SENSOR_NODES = ("act", "imu", "depth", "dvl")
STORAGE_METADATA = "stm32_storage"  # the recording's metadata record of the STM32's storage


def storage_records(nv: object) -> dict[str, str]:
    """A node's persistent-storage records as hex strings (empty for a storage that cannot
    be listed)."""
    return {k: v.hex() for k, v in nv.snapshot().items()} if isinstance(nv, MemoryNvStorage) else {}


@dataclass(frozen=True, slots=True)
class TickSample:
    """One tick's plant truth (at the sensor instant), reference and firmware report."""

    k: int
    t_us: int  # [µs] sensor instant t_k
    state: Any  # PlantState
    tau_act: tuple[float, float, float]  # τ acting on the plant at t_k
    report: TickReport
    ref: Reference  # the planner's reference for t_k
    errors: BodyErrors  # Eq. 15 body-frame errors of the truth against ``ref``


@dataclass
class LockstepOutputs:
    """Files of one lockstep run."""

    mcap: Path | None = None
    tlog: Path | None = None
    candump: Path | None = None


@dataclass
class LockstepRig:
    """Everything a lockstep run is made of: the ports and time, and the assembled rig."""

    scn: Config
    sched: Scheduler
    uart: UartPair
    bus: EmulatedCanBus
    jetson: JetsonNode
    app: FirmwareApp
    plant_node: PlantNode
    io: TickIo
    pwm: CapturePwm
    planner: Planner
    nominal: NominalModel  # the controller's nominal model (for the true lumped disturbance)
    reports: list[TickReport] = field(default_factory=list)
    compute_us: list[float] = field(default_factory=list)
    gcs: GcsEndpoint | None = None
    decoded_mavlink: list[dict[str, Any] | str] = field(default_factory=list)  # this tick's
    decoded_can: list[dict[str, Any] | str] = field(default_factory=list)
    faults: FaultRuntime | None = None  # the run's faults (None: it has none)
    tlog: TlogWriter | None = None  # the recording's MAVLink log, while recording
    laws: LawLog = field(default_factory=LawLog)  # every control law the firmware started

    def replace_app(self, app: FirmwareApp) -> None:
        """A fresh firmware after a reset (a brown-out fault), listened to as the first."""
        self.app = app
        self.laws.watch(app)
        if self.tlog is not None:
            listen_firmware(self, app, self.tlog)

    def replace_jetson(self, jetson: JetsonNode) -> None:
        """A fresh Jetson after a restart (a Jetson fault), listened to as the first."""
        self.jetson = jetson
        if self.tlog is not None:
            listen_jetson(self, jetson, self.tlog)


def build(cfg: Config, *, record: bool = True) -> LockstepRig:
    """Pick the emulated ports in virtual time and assemble the rig on them.

    ``record=False``: nothing is kept for a recording (the links log no chunks or frames,
    the firmware's HAL has no taps), so an unrecorded run pays nothing for one."""
    sched = Scheduler()
    clock = sched.clock
    seed, ideal = cfg.seed, cfg.link.ideal
    u, c = cfg.link.uart, cfg.link.can
    uart = UartPair(
        u.baud,
        latency_us=u.latency_us,
        tx_buffer_bytes=u.tx_buffer_bytes,
        jitter_us=u.jitter_us,
        seed=seed * 8 + 6,
        ideal=ideal,
        clock=clock,
        log_chunks=record,
    )
    bus = EmulatedCanBus(
        c.bitrate,
        latency_us=c.latency_us,
        ideal=ideal,
        clock=clock,
        seed=seed * 8 + 7,
        log_frames=record,
    )
    # a software transmit queue in front of the 3 bxCAN mailboxes: one tick's frames fit
    stm32_can = bus.attach("stm32", rx_fifo_frames=c.rx_fifo_frames, tx_mailboxes=16)
    act, imu, depth, dvl = (
        # each plant node's filter banks pass its DBC receive list (the STM32 sets its own)
        bus.attach(
            name,
            rx_fifo_frames=c.rx_fifo_frames,
            tx_mailboxes=16,
            filters=acceptance_filters(receiving_messages(name.upper())),
        )
        for name in SENSOR_NODES
    )
    for n, (fid, dlc, period, *start) in enumerate(c.extra_traffic):
        bus.add_traffic(f"extra{n}", fid, dlc, period, phase_us=start[0] if start else 0)
    gcs = assembly.make_gcs(cfg)
    faults = FaultRuntime.for_config(cfg)
    world = assembly.build_world(
        cfg, assembly.WorldPorts(clock, uart.a, act, imu, depth, gcs, dvl_can=dvl), faults
    )
    io = TickIo()
    pwm = CapturePwm(io if record else None)
    stm32_clock = faults.wrap_stm32_clock(clock) if faults is not None else clock
    if record:  # the taps keep what crosses the HAL for /stm32/io
        hal = Hal(stm32_clock, TapSerial(uart.b, io), TapCan(stm32_can, io), pwm)
    else:
        hal = Hal(stm32_clock, uart.b, stm32_can, pwm)
    app = assembly.build_firmware(cfg, hal)
    rig = LockstepRig(
        cfg, sched, uart, bus, world.jetson, app, world.plant_node, io, pwm, world.planner,
        world.nominal, gcs=gcs, faults=faults,
    )  # fmt: skip
    rig.laws.watch(app)
    if faults is not None:
        faults.attach_lockstep(rig)  # bus faults, extra nodes, node events
    return rig


def stalled(last: TickReport | None, t_us: int) -> TickReport:
    """The report of a tick that did not start (an overrun fault): the state and pulses of
    the last tick, no input read, no control computed (before any tick: BOOT, no pulse)."""
    if last is None:
        return TickReport(t_us, State.BOOT, (None, None, None, None), None, None, None,
                          (0,) * len(failsafe_pulses()), 0, 0)  # fmt: skip
    return dataclasses.replace(
        last, t_us=t_us, measurement=None, result=None, uart_rx_bytes=0, can_rx_frames=0,
        detections=(),
    )  # fmt: skip


@dataclass
class LockstepResult:
    """A lockstep run: the common run result, the rig it ran on, its files."""

    run: RunResult
    rig: LockstepRig
    outputs: LockstepOutputs
    fatal_violations: list[str]


def run(
    cfg: Config, progress: ProgressFn | None = None, out_dir: Path | None = None
) -> LockstepResult:
    """Run one lockstep FIL scenario; write the recording into ``out_dir`` if given."""
    scn = cfg
    recording = out_dir is not None and scn.output.mcap
    fil = build(cfg, record=recording)
    n_ticks = fil.planner.tick_count
    ts = TimeSeries(n_ticks)
    outputs = LockstepOutputs()
    rec: Recorder | None = None
    writer: ChannelWriter | None = None  # the recording's channels, on ``rec``
    tlog: TlogWriter | None = None
    candump: CandumpWriter | None = None
    if out_dir is not None and recording:
        mcap_path = out_dir / "run.mcap"
        tlog_path = out_dir / "run.tlog"
        log_path = out_dir / "run.log"
        outputs = LockstepOutputs(mcap_path, tlog_path, log_path)
        rec = Recorder(
            mcap_path,
            metadata={
                "scenario": {
                    "json": json.dumps(scn.to_dict(), sort_keys=True),
                    "source": scn.source,
                },
                # what the STM32's persistent storage held at boot: replay boots from it
                STORAGE_METADATA: storage_records(fil.app.nv),
            },
        )
        tlog = TlogWriter(tlog_path)
        candump = CandumpWriter(log_path, scn.link.can.channel)
        # the channel table of every mode, and the scene
        writer = record_start(rec, fil.planner, fil.app.config)
    faults = fil.faults
    truth: dict[int, Any] = {}
    wall0 = time.perf_counter()
    stm32_phase = 0 if scn.link.ideal else scn.link.stm32_phase_us
    fil.tlog = tlog
    listen(fil, tlog)

    def plant_task(now: int) -> None:
        s = fil.plant_node.sample(now)
        # The Jetson sent the reference for this instant one tick ago: the planner is pure,
        # so that sample is the one the planner gives for now (computed again after an
        # outage, when the Jetson sent none).
        sent = fil.jetson.reference_sent
        ref = sent if sent is not None and sent.t_us == now else fil.planner.reference(now)
        truth[now] = (s, fil.plant_node.tau_acting(), ref)

    def jetson_task(now: int) -> None:
        if faults is not None and faults.node_down("jetson", now):
            return  # crashed: nothing sent, nothing read
        fil.jetson.tick()

    def stm32_task(now: int) -> None:
        k = (now - stm32_phase) // CONTROL_PERIOD_US
        if k >= n_ticks:
            return  # the tail of the run only lets the last tick's frames finish
        if faults is not None and (reason := faults.abort_message(now)) is not None:
            raise RunAborted(reason)
        if writer is not None:
            io = fil.io
            io.t_us, io.uart_in, io.uart_out = now, bytearray(), bytearray()
            io.can_in, io.can_out, io.pwm = [], [], []
        t0 = time.perf_counter()
        if faults is None or faults.stm32_tick_starts(now):
            report = fil.app.tick()
        else:  # the tick before still runs: the timers repeat its pulses, nothing else happens
            report = stalled(fil.reports[-1] if fil.reports else None, now)
        fil.compute_us.append(1e6 * (time.perf_counter() - t0))
        if report.state is not State.BOOT and not fil.plant_node._started:
            fil.plant_node.mark_started()
        fil.reports.append(report)
        t_k = now - stm32_phase
        s, tau_act, ref = truth.pop(t_k)
        errors = body_errors(Pose(ref.x, ref.y, ref.z, ref.theta), Pose(s.x, s.y, s.z, s.theta))
        sample = TickSample(k, t_k, s, tau_act, report, ref, errors)
        write_world_row(
            ts, k, t_us=t_k, s=s, ref=ref, errors=errors, tau_act=tau_act,
            plant=fil.plant_node.plant, nominal=fil.nominal,
        )  # fmt: skip
        write_control_row(ts, k, report.result.control if report.result is not None else None)
        if writer is not None:
            record_tick(fil, writer, candump, sample)
        if progress is not None and (k % max(1, n_ticks // 50) == 0 or k == n_ticks - 1):
            progress(k + 1, n_ticks)

    fil.sched.every(CONTROL_PERIOD_US, plant_task, phase_us=0, priority=0, name="plant")
    fil.sched.every(CONTROL_PERIOD_US, jetson_task, phase_us=0, priority=1, name="jetson")
    fil.sched.every(CONTROL_PERIOD_US, stm32_task, phase_us=stm32_phase, priority=2, name="stm32")
    with contextlib.ExitStack() as stack:
        # the recorder finishes its file on SIGTERM/SIGINT and on any exception (a crash
        # leaves a readable recording up to the last tick written)
        for closer in (tlog, candump):
            if closer is not None:
                stack.callback(closer.close)
        if fil.gcs is not None:
            stack.callback(fil.gcs.close)
        if rec is not None:
            stack.enter_context(rec)
        end = (n_ticks - 1) * CONTROL_PERIOD_US + stm32_phase + 1
        fil.sched.run_until(end)
        if fil.reports:
            # let the last tick's frames finish on the bus, recorded or not: the summary's
            # link and deadline figures must not depend on whether the run is recorded
            fil.sched.run_until(end + CONTROL_PERIOD_US - stm32_phase - 1)
            if writer is not None:
                record_end(fil, writer, candump, len(fil.reports) - 1)
        # an orderly end: the nodes store their signing time (a crash above does not)
        fil.app.shutdown()
        fil.jetson.shutdown()
        fil.plant_node.shutdown(fil.sched.clock.micros())
    wall = time.perf_counter() - wall0
    summary = summarize(scn, ts, "lockstep")
    summary.timing = timing_section(fil)
    summary.links = link_section(fil)
    summary.allocation, demand = allocation_section(fil, ts)
    summary.firmware_state = FirmwareState(
        final=fil.app.state.name,
        failsafe_entries=fil.app.counters.failsafe_entries,
        arm_refused=fil.app.counters.arm_refused,
        tracking_ticks=sum(1 for r in fil.reports if r.state is State.TRACKING),
    )
    if fil.faults is not None:
        states = [(r.t_us, r.state.name) for r in fil.reports]
        summary.faults = fil.faults.records(states, fil.faults.firmware_apps())
    fatal = summary.timing.violations.fatal_lines(scn.timing.fatal)
    return LockstepResult(RunResult(scn, ts, summary, wall, demand), fil, outputs, fatal)
