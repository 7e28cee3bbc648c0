"""The firmware-in-the-loop run in lockstep: planner → UART/MAVLink → STM32 → CAN → plant.

One integer-µs scheduler owns time. Every 20 ms tick, in this order:

1. t_k, priority 0 — the plant's nodes: the actuator node applies the PWM (or τ) frames
   that have arrived, the plant is integrated to t_k, the IMU and depth nodes sample it and
   send their CAN frames, the global locating system hands its fix to the Jetson;
2. t_k, priority 1 — the Jetson: reference for t_k + 20 ms, position fix, heartbeat,
   commands, over the UART;
3. t_k + ``link.stm32_phase_us``, priority 2 — the STM32 firmware tick (:mod:`firmware_py.
   stm32.app`), which writes its PWM frames to the CAN bus and its telemetry to the UART.

Links deliver bytes and frames when serialization and latency allow (:mod:`hil_bridge.
links`). With ``link.ideal`` and a zero phase, everything arrives at once and the run
reproduces the in-process closed loop. The same scenario and seed give a bit-identical
recording.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from firmware_py.jetson.node import JetsonNode
from firmware_py.jetson.planner import Planner
from firmware_py.reference.backstepping import BodyErrors, Pose, body_errors
from firmware_py.signals import CONTROL_PERIOD_S, CONTROL_PERIOD_US, Reference
from firmware_py.stm32.app import AppConfig, FirmwareApp, State, TickReport
from firmware_py.stm32.hal import Hal
from firmware_py.tick import TickFirmware
from hil_bridge import closed_loop, metrics
from hil_bridge.closed_loop import RunResult
from hil_bridge.config import Config
from hil_bridge.errors import ScenarioError
from hil_bridge.plant_node import PlantNode
from hil_bridge.ports.can_emulated import EmulatedCanBus
from hil_bridge.ports.can_faults import CanFault, FaultKind
from hil_bridge.ports.gcs import GcsEndpoint
from hil_bridge.ports.taps import CapturePwm, TapCan, TapSerial, TickIo
from hil_bridge.ports.uart_emulated import UartPair
from hil_bridge.recording import CandumpWriter, ChannelWriter, Recorder, TickView, TlogWriter
from hil_bridge.recording import channels as ch
from hil_bridge.recording.events import Freshness
from hil_bridge.recording.messages import (
    can_decoded_record,
    can_frame_message,
    control_fields,
    frames_of_tick,
    mavlink_decoded_record,
    timing_message,
    uart_chunk_message,
)
from hil_bridge.scheduler import Scheduler
from hil_bridge.timeseries import TimeSeries
from protocols import budget
from protocols.can_codec import DecodedCanFrame
from protocols.mavlink_codec import DEFAULT_SIGNING_KEY, Received, SigningConfig
from protocols.timing import can_budget_bits, uart_budget_bytes
from sim_plant.dynamics import accelerations
from sim_plant.plant import Plant

ProgressFn = Callable[[int, int], None]
TIMING_CHECKS = ("freshness", "budget", "deadline")
SENSOR_NODES = ("act", "imu", "depth")


def signing_config(scn: Config) -> SigningConfig | None:
    """The link's signing configuration (None when signing is off)."""
    if not scn.link.signing:
        return None
    text = scn.link.signing_key
    if not text:
        return SigningConfig(key=DEFAULT_SIGNING_KEY)
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise ScenarioError("link.signing_key", text, "64 hex digits (a 32-byte key) or ''")
    return SigningConfig(key=key)


def check_fatal(scn: Config) -> tuple[str, ...]:
    """The timing checks the scenario makes fatal (validated by the config)."""
    return scn.timing.fatal


def app_config(scn: Config) -> AppConfig:
    """The firmware configuration a scenario gives (the lockstep run and replay share it)."""
    return AppConfig(
        telemetry_profile=scn.link.telemetry,
        signing=signing_config(scn),
        send_tau_frame=scn.actuators == "ideal",
    )


def control_factory(scn: Config) -> Callable[[], TickFirmware]:
    """A fresh control law each time the firmware enters TRACKING."""
    return lambda: closed_loop.make_firmware(scn)


# --- recording ----------------------------------------------------------------------------

# The channels and their schemas are the table of hil_bridge.recording.channels.


def _record_fields(rec: Any) -> dict[str, Any]:
    """A dataclass record's fields as a JSON-ready dict (ClassVars excluded)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(rec):
        v = getattr(rec, f.name)
        out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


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
class FilOutputs:
    """Files of one FIL run."""

    mcap: Path | None = None
    tlog: Path | None = None
    candump: Path | None = None


@dataclass
class Fil:
    """Everything a lockstep run is made of."""

    scn: Config
    sched: Scheduler
    uart: UartPair
    bus: EmulatedCanBus
    jetson: JetsonNode
    app: FirmwareApp
    plant_node: PlantNode
    io: TickIo
    pwm: CapturePwm
    planner: Any
    reports: list[TickReport] = field(default_factory=list)
    compute_us: list[float] = field(default_factory=list)
    nominal: Any = None  # the controller's nominal model (for the true lumped disturbance)
    gcs: GcsEndpoint | None = None
    decoded_mavlink: list[dict[str, Any]] = field(default_factory=list)  # this tick's
    decoded_can: list[dict[str, Any]] = field(default_factory=list)


def build(scn: Config) -> Fil:
    """Wire planner, Jetson, links, firmware and plant for one lockstep run."""
    check_fatal(scn)
    sched = Scheduler()
    clock = sched.clock
    seed = scn.seed
    ideal = scn.link.ideal
    uart = UartPair(
        scn.link.uart.baud,
        latency_us=scn.link.uart.latency_us,
        tx_buffer_bytes=scn.link.uart.tx_buffer_bytes,
        jitter_us=scn.link.uart.jitter_us,
        seed=seed * 8 + 6,
        ideal=ideal,
        clock=clock,
    )
    bus = EmulatedCanBus(
        scn.link.can.bitrate,
        latency_us=scn.link.can.latency_us,
        ideal=ideal,
        clock=clock,
        seed=seed * 8 + 7,
    )
    fifo = scn.link.can.rx_fifo_frames
    # a software transmit queue in front of the 3 bxCAN mailboxes: one tick's frames fit
    stm32_can = bus.attach("stm32", rx_fifo_frames=fifo, tx_mailboxes=16)
    act = bus.attach("act", rx_fifo_frames=fifo, tx_mailboxes=16)
    imu_port = bus.attach("imu", rx_fifo_frames=fifo, tx_mailboxes=16)
    depth_port = bus.attach("depth", rx_fifo_frames=fifo, tx_mailboxes=16)
    for n, entry in enumerate(scn.link.can.extra_traffic):
        fid, dlc, period = entry[:3]
        bus.add_traffic(f"extra{n}", fid, dlc, period, phase_us=entry[3] if len(entry) > 3 else 0)
    _faults(scn, bus)

    signing = signing_config(scn)
    planner = closed_loop.make_planner(scn)
    # the ground-station endpoint (loopback only): telemetry out, commands relayed to the STM32
    gcs = GcsEndpoint(scn.gcs.url) if scn.gcs.url else None
    jetson = JetsonNode(
        planner, clock, uart.a, signing,
        gcs_out=gcs.forward if gcs is not None else None,
        gcs_in=gcs.poll if gcs is not None else None,
    )  # fmt: skip
    io = TickIo()
    pwm = CapturePwm(io)
    hal = Hal(clock, TapSerial(uart.b, io), TapCan(stm32_can, io), pwm)
    ideal_act = scn.actuators == "ideal"
    app = FirmwareApp(hal, control_factory(scn), app_config(scn))
    x0, y0, z0, th0 = closed_loop.initial_pose(scn, planner)
    plant = Plant(
        closed_loop.make_plant_params(scn),
        (x0, y0, z0, th0),
        closed_loop.make_disturbance(scn),
        substep_us=scn.plant.substep_us,
    )
    sensors = closed_loop.make_sensors(scn)
    node = PlantNode(
        plant,
        imu=sensors.imu,
        depth=sensors.depth,
        fix=sensors.position,
        act_port=act,
        imu_port=imu_port,
        depth_port=depth_port,
        ideal_actuators=ideal_act,
        on_fix=jetson.set_fix,
    )
    nominal = closed_loop.make_controller_params(scn).model
    return Fil(scn, sched, uart, bus, jetson, app, node, io, pwm, planner, nominal=nominal, gcs=gcs)


def _faults(scn: Config, bus: EmulatedCanBus) -> None:
    ids = frozenset({0x110, 0x120, 0x200, 0x201, 0x202, 0x203, 0x204, 0x205})
    drop = scn.faults.can_drop_probability
    if drop > 0.0:
        bus.inject(CanFault(FaultKind.DROP, probability=drop, arbitration_ids=ids))
    corrupt = scn.faults.can_corrupt_probability
    if corrupt > 0.0:
        bus.inject(
            CanFault(
                FaultKind.CORRUPT,
                probability=corrupt,
                arbitration_ids=ids,
                byte_index=3,
                xor_mask=0x10,
            )
        )


@dataclass
class FilResult:
    """A lockstep run: the common run result plus the FIL-only sections."""

    run: RunResult
    fil: Fil
    outputs: FilOutputs
    fatal_violations: list[str]


def run(
    scn: Config, progress: ProgressFn | None = None, out_dir: Path | None = None
) -> FilResult:
    """Run one lockstep FIL scenario; write the recording into ``out_dir`` if given."""
    fil = build(scn)
    n_ticks = fil.planner.tick_count
    ts = TimeSeries(n_ticks)
    outputs = FilOutputs()
    rec: Recorder | None = None
    writer: ChannelWriter | None = None  # the recording's channels, on ``rec``
    tlog: TlogWriter | None = None
    candump: CandumpWriter | None = None
    if out_dir is not None and scn.output.mcap:
        mcap_path = out_dir / "run.mcap"
        tlog_path = out_dir / "run.tlog"
        log_path = out_dir / "run.log"
        outputs = FilOutputs(mcap_path, tlog_path, log_path)
        rec = Recorder(
            mcap_path,
            metadata={
                "scenario": {
                    "json": json.dumps(scn.to_dict(), sort_keys=True),
                    "source": scn.source,
                }
            },
        )
        tlog = TlogWriter(tlog_path)
        candump = CandumpWriter(log_path, scn.link.can.channel)
        writer = record_start(rec, fil.planner, fil.app.config)
    stop_after = scn.faults.stop_after_s
    outage = scn.faults.uart_outage
    truth: dict[int, Any] = {}
    wall0 = time.perf_counter()
    stm32_phase = 0 if scn.link.ideal else scn.link.stm32_phase_us
    rx_hook_install(fil, tlog)

    def plant_task(now: int) -> None:
        s = fil.plant_node.sample(now)
        # The Jetson sent the reference for this instant one tick ago: the planner is pure,
        # so that sample is the one the planner gives for now (computed again after an
        # outage, when the Jetson sent none).
        sent = fil.jetson.reference_sent
        ref = sent if sent is not None and sent.t_us == now else fil.planner.reference(now)
        truth[now] = (s, fil.plant_node.tau_acting(), ref)

    def jetson_task(now: int) -> None:
        if outage and outage[0] * 1e6 <= now < outage[1] * 1e6:
            return  # the cable is cut: nothing sent, nothing read
        fil.jetson.tick()

    def stm32_task(now: int) -> None:
        k = (now - stm32_phase) // CONTROL_PERIOD_US
        if k >= n_ticks:
            return  # the tail of the run only lets the last tick's frames finish
        if stop_after is not None and now >= stop_after * 1e6:
            raise RuntimeError(f"run stopped at t = {now / 1e6:g} s (faults.stop_after_s)")
        io = fil.io
        io.t_us, io.uart_in, io.uart_out = now, bytearray(), bytearray()
        io.can_in, io.can_out, io.pwm = [], [], []
        t0 = time.perf_counter()
        report = fil.app.tick()
        fil.compute_us.append(1e6 * (time.perf_counter() - t0))
        if report.state is not State.BOOT and not fil.plant_node._started:
            fil.plant_node.mark_started()
        fil.reports.append(report)
        t_k = now - stm32_phase
        s, tau_act, ref = truth.pop(t_k)
        errors = body_errors(Pose(ref.x, ref.y, ref.z, ref.theta), Pose(s.x, s.y, s.z, s.theta))
        sample = TickSample(k, t_k, s, tau_act, report, ref, errors)
        _fill_row(fil, ts, sample)
        if writer is not None:
            _record_tick(fil, writer, candump, sample)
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
        if writer is not None and fil.reports:
            # let the last tick's frames finish on the bus before they are drained
            fil.sched.run_until(end + CONTROL_PERIOD_US - stm32_phase - 1)
            _record_end(fil, writer, candump, len(fil.reports) - 1)
    wall = time.perf_counter() - wall0
    summary = closed_loop.summarize(scn, ts)
    summary["mode"] = "lockstep"
    timing, fatal = timing_section(fil, scn)
    summary["timing"] = timing
    summary["links"] = link_section(fil)
    summary["firmware_state"] = {
        "final": fil.app.state.name,
        "failsafe_entries": fil.app.counters.failsafe_entries,
        "arm_refused": fil.app.counters.arm_refused,
        "tracking_ticks": sum(1 for r in fil.reports if r.state is State.TRACKING),
    }
    result = RunResult(scn, ts, summary, wall)
    return FilResult(result, fil, outputs, fatal)


def rx_hook_install(fil: Fil, tlog: TlogWriter | None) -> None:
    """Listen on the receivers: every MAVLink frame that passes goes to the tlog (receive
    time), and every decoded MAVLink record and CAN frame to the tick's /mavlink/decoded
    and /can/decoded messages."""
    if tlog is None:
        return
    clock = fil.sched.clock
    for link, receiver in (("jetson_to_stm32", fil.app.rx), ("stm32_to_jetson", fil.jetson.rx)):

        def logged(r: Received, _link: str = link) -> None:
            now = clock.micros()
            tlog.write(now, r.frame)
            fil.decoded_mavlink.append(
                mavlink_decoded_record(now, _link, r.message.msg_name(), _record_fields(r.message))
            )

        receiver.add_listener(logged)
    for node, can_rx in (("stm32", fil.app.can_rx), ("act", fil.plant_node.rx)):

        def can_logged(d: DecodedCanFrame, _node: str = node) -> None:
            fil.decoded_can.append(can_decoded_record(_node, d))  # raw and physical values

        can_rx.add_listener(can_logged)


def _fill_row(fil: Fil, ts: TimeSeries, sample: TickSample) -> None:
    k, t_us, s, tau_act, report, ref, e = (
        sample.k,
        sample.t_us,
        sample.state,
        sample.tau_act,
        sample.report,
        sample.ref,
        sample.errors,
    )
    row = ts.data[k]
    c = ts.index
    row[c["t_s"]] = t_us * 1e-6
    row[c["x"] : c["x"] + 7] = (s.x, s.y, s.z, s.theta, s.u, s.r, s.w)
    row[c["x_r"] : c["x_r"] + 7] = (ref.x, ref.y, ref.z, ref.theta, ref.u, ref.r, ref.w)
    row[c["x_e"] : c["x_e"] + 4] = (e.x_e, e.y_e, e.z_e, e.theta_e)
    res = report.result
    if res is not None:
        o = res.control
        row[c["u_d"]: c["u_d"] + 17] = (
            o.u_d, o.r_d, o.w_d, o.u_d_dot, o.r_d_dot, o.w_d_dot, o.td_u_v1, o.td_r_v1,
            o.z1u, o.z2u, o.z3u, o.z1r, o.z2r, o.z3r, o.z1w, o.z2w, o.z3w,
        )  # fmt: skip
        row[c["tau_u"]: c["tau_u"] + 6] = (
            o.tau_u, o.tau_w, o.tau_r, o.tau_u_cmd, o.tau_w_cmd, o.tau_r_cmd,
        )  # fmt: skip
    else:
        row[c["tau_u"] : c["tau_u"] + 6] = 0.0
    row[c["tau_u_act"] : c["tau_u_act"] + 3] = tau_act
    plant = fil.plant_node.plant
    nominal = fil.nominal
    omega = plant.disturbance.omega(t_us)
    water = plant.disturbance.water_velocity(t_us)
    du, dr, dw = accelerations(plant.params, s, tau_act, omega, water)
    row[c["f_u"] : c["f_u"] + 3] = (
        du - nominal.a3 * tau_act[0],
        dr - nominal.b3 * tau_act[2],
        dw - nominal.c3 * tau_act[1],
    )
    ts.rows = k + 1


def record_start(rec: Recorder, planner: Planner, cfg: AppConfig) -> ChannelWriter:
    """Register the channel table on ``rec`` and write the scene (the planned path);
    ``cfg`` gives the input age limits the /log events use."""
    writer = ChannelWriter(rec, Freshness(tuple(cfg.stale_us), tuple(cfg.failsafe_us)))
    refs = (planner.reference(k * CONTROL_PERIOD_US) for k in range(planner.tick_count))
    writer.scene(0, [(r.x, r.y, r.z) for r in refs])
    return writer


def _record_tick(
    fil: Fil, rec: ChannelWriter, candump: CandumpWriter | None, sample: TickSample
) -> None:
    k, t_us, s, tau_act, report, ref, e = (
        sample.k,
        sample.t_us,
        sample.state,
        sample.tau_act,
        sample.report,
        sample.ref,
        sample.errors,
    )
    t_ns = report.t_us * 1000
    res, meas = report.result, report.measurement
    rec.tick(
        TickView(
            k=k,
            t_us=t_us,
            log_t_us=report.t_us,
            state=report.state.name,
            truth=(s.x, s.y, s.z, s.theta, s.u, s.r, s.w),
            reference=(ref.x, ref.y, ref.z, ref.theta, ref.u, ref.r, ref.w),
            errors=(float(e.x_e), float(e.y_e), float(e.z_e), float(e.theta_e)),
            firmware=control_fields(res.control) if res is not None else {},
            tau_acting=tau_act,
            ages_us=report.ages_us,
            pwm_us=report.pulses_us,
            fix_xy=(meas.x, meas.y) if meas is not None else None,
        )
    )
    rec.write(ch.IO, t_ns, fil.io.to_json())
    for topic, decoded in (
        (ch.MAVLINK_DECODED, fil.decoded_mavlink),
        (ch.CAN_DECODED, fil.decoded_can),
    ):
        if decoded:
            rec.write(topic, t_ns, frames_of_tick(k, decoded))
            decoded.clear()
    for chunk in fil.uart.a_to_b.drain_chunks():
        rec.write(
            "/uart/jetson_to_stm32", chunk.t_us * 1000, uart_chunk_message(chunk, "jetson_to_stm32")
        )
    for chunk in fil.uart.b_to_a.drain_chunks():
        rec.write(
            "/uart/stm32_to_jetson", chunk.t_us * 1000, uart_chunk_message(chunk, "stm32_to_jetson")
        )
    frames = fil.bus.drain_frames()
    if frames:
        rec.write(ch.CAN_FRAMES, t_ns, frames_of_tick(k, [can_frame_message(f) for f in frames]))
        rec.can_faults(t_ns, frames)
        if candump is not None:
            for frame in frames:
                candump.write(frame.end_ns // 1000, frame.arbitration_id, frame.data)
    if k > 0:
        _record_timing(fil, rec, k - 1)  # the previous tick is complete on every link


def _record_timing(fil: Fil, rec: ChannelWriter, k: int) -> None:
    """/timing of tick k: bytes and bits that STARTED in it (call once tick k is over)."""
    # the PWM frames of tick k are checked at the sensor instant of tick k + 1
    arrival = fil.plant_node.stats.arrival_by_tick.get(k)
    late = None if arrival is None else arrival - k * CONTROL_PERIOD_US
    rec.write(
        ch.TIMING,
        (k * CONTROL_PERIOD_US + CONTROL_PERIOD_US) * 1000,
        timing_message(
            k,
            uart_jetson_to_stm32_bytes=fil.uart.a_to_b.bytes_in_tick(k),
            uart_stm32_to_jetson_bytes=fil.uart.b_to_a.bytes_in_tick(k),
            uart_budget_bytes=fil.uart.a_to_b.budget_bytes,
            can_bits=fil.bus.bits_in_tick(k),
            can_budget_bits=can_budget_bits(fil.scn.link.can.bitrate),
            pwm_arrival_after_tick_us=late,
        ),
    )


def _record_end(
    fil: Fil, rec: ChannelWriter, candump: CandumpWriter | None, last_tick: int
) -> None:
    """After the last tick: its frames and chunks still on the links, and its /timing."""
    t_end_ns = (last_tick + 1) * CONTROL_PERIOD_US * 1000
    for chunk in fil.uart.a_to_b.drain_chunks():
        rec.write(
            "/uart/jetson_to_stm32", chunk.t_us * 1000, uart_chunk_message(chunk, "jetson_to_stm32")
        )
    for chunk in fil.uart.b_to_a.drain_chunks():
        rec.write(
            "/uart/stm32_to_jetson", chunk.t_us * 1000, uart_chunk_message(chunk, "stm32_to_jetson")
        )
    frames = fil.bus.drain_frames()
    if frames:
        items = [can_frame_message(f) for f in frames]
        rec.write(ch.CAN_FRAMES, t_end_ns, frames_of_tick(last_tick, items))
        rec.can_faults(t_end_ns, frames)
        if candump is not None:
            for frame in frames:
                candump.write(frame.end_ns // 1000, frame.arbitration_id, frame.data)
    _record_timing(fil, rec, last_tick)


def _percentile(values: list[int], q: float) -> int | None:
    return int(np.percentile(values, q)) if values else None


def timing_section(fil: Fil, scn: Config) -> tuple[dict[str, Any], list[str]]:
    """The ``timing`` section of summary.json and the fatal violations."""
    cfg = fil.app.config
    ages: dict[str, list[int]] = {n: [] for n in ("reference", "fix", "yaw", "depth")}
    for r in fil.reports:
        if r.state is State.TRACKING:
            for name, a in zip(ages, r.ages_us, strict=True):
                if a is not None:
                    ages[name].append(a)
    freshness = {
        name: {
            "stale_ticks": fil.app.counters.stale[name],
            "stale_limit_us": cfg.stale_us[i],
            "failsafe_limit_us": cfg.failsafe_us[i],
            "age_p50_us": _percentile(ages[name], 50),
            "age_max_us": max(ages[name]) if ages[name] else None,
        }
        for i, name in enumerate(ages)
    }
    baud = scn.link.uart.baud
    uart_budget = uart_budget_bytes(baud)
    uart: dict[str, Any] = {}
    for direction, link in (
        ("jetson_to_stm32", fil.uart.a_to_b),
        ("stm32_to_jetson", fil.uart.b_to_a),
    ):
        per_tick = link.tick_bytes()
        over = link.over_budget_ticks()
        uart[direction] = {
            "budget_bytes_per_tick": uart_budget,
            "max_bytes_per_tick": max(per_tick.values()) if per_tick else 0,
            "over_budget_ticks": len(over),
            "dropped_bytes": link.stats().bytes_dropped,
        }
    extra = tuple(
        budget.ExtraCanTraffic(f"extra{n}", int(e[0]), int(e[1]), 1e6 / int(e[2]))
        for n, e in enumerate(scn.link.can.extra_traffic)
    )
    static = budget.budget_report(
        budget.LinkConfig(
            baud=baud,
            can_bitrate=scn.link.can.bitrate,
            profile=scn.link.telemetry,
            extra_can=extra,
            signing=scn.link.signing,
        )
    )
    for u in static.uart:
        d = uart[u.direction.value]
        d["schedule_worst_tick_bytes"] = u.worst_tick_bytes
        d["schedule_fits"] = u.fits
        d["does_not_fit"] = list(u.not_fitting)
    can_bits = fil.bus.tick_bits()
    can_budget = can_budget_bits(scn.link.can.bitrate)
    can_over = sum(1 for b in can_bits.values() if b > can_budget)
    can = {
        "budget_bits_per_tick": can_budget,
        "max_bits_per_tick": max(can_bits.values()) if can_bits else 0,
        "max_load": (max(can_bits.values()) / can_budget) if can_bits else 0.0,
        "mean_load": fil.bus.utilization(),
        "over_budget_ticks": can_over,
        "schedule_worst_tick_bits": static.can.worst_tick_bits,
        "schedule_fits": static.can.fits,
        "does_not_fit": list(static.can.not_fitting),
    }
    ps = fil.plant_node.stats
    deadline = {
        "pwm_deadline_misses": ps.deadline_misses,
        "pwm_ticks_received": ps.pwm_ticks,
        "ticks_checked": len(ps.last_pwm_arrival_us),
    }
    stale_total = sum(int(v["stale_ticks"] or 0) for v in freshness.values())
    # one violation per (link direction, tick) over its budget, and per tick with UART drops
    budget_total = sum(d["over_budget_ticks"] for d in uart.values()) + can_over
    violations = {
        "freshness": stale_total + fil.app.counters.failsafe_entries,
        "budget": budget_total,
        "deadline": ps.deadline_misses,
    }
    fatal = [
        f"{name}: {violations[name]} violation(s)"
        for name in check_fatal(scn)
        if violations[name] > 0
    ]
    section = {
        "freshness": freshness,
        "uart": uart,
        "can": can,
        "deadline": deadline,
        "violations": violations,
        "fatal": list(check_fatal(scn)),
    }
    return section, fatal


def link_section(fil: Fil) -> dict[str, Any]:
    """Link statistics: bytes and frames per direction, utilization, errors by kind."""
    out: dict[str, Any] = {}
    for direction, link, rx in (
        ("jetson_to_stm32", fil.uart.a_to_b, fil.app.rx),
        ("stm32_to_jetson", fil.uart.b_to_a, fil.jetson.rx),
    ):
        st = link.stats()
        out[f"uart_{direction}"] = {
            "bytes_written": st.bytes_written,
            "bytes_delivered": st.bytes_delivered,
            "bytes_dropped": st.bytes_dropped,
            "utilization": link.utilization(),
            "frames_ok": rx.counters.frames_ok,
            "errors": {k: v for k, v in rx.counters.as_dict().items() if k != "frames_ok" and v},
        }
    nodes = fil.bus.node_stats()
    out["can"] = {
        "utilization": fil.bus.utilization(),
        "nodes": {name: _record_fields(st) for name, st in nodes.items()},
        "stm32_rx_errors": {
            k: v for k, v in fil.app.can_rx.totals().as_dict().items() if k != "frames_ok" and v
        },
        "stm32_rx_frames_ok": fil.app.can_rx.totals().frames_ok,
        "plant_rx_errors": {
            k: v for k, v in fil.plant_node.rx.totals().as_dict().items() if k != "frames_ok" and v
        },
    }
    return out


def recording_digest(path: Path) -> str:
    """SHA-256 of a recording (two runs of one scenario and seed give the same)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


__all__ = ["CONTROL_PERIOD_S", "Fil", "FilResult", "build", "metrics", "run"]
