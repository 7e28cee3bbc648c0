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
PWM frames and telemetry, exactly as in the lockstep mode
(:mod:`hil_bridge.modes.lockstep`), only over real transports. A pty does not pace bytes:
each side's UART writes are charged to a modelled line
(:class:`~hil_bridge.ports.metered_serial.MeteredSerial`), which gives the same per-tick
budget check and transmit-buffer drops as lockstep; the bytes themselves arrive at once.

Bench rehearsal: ``link.uart.port`` names a device (``/dev/ttyUSB0``, any pyserial URL) for
the Jetson's UART and/or ``link.can.interface = "socketcan"`` puts the plant nodes on a
real interface (``link.can.channel``). Then the real board is the firmware and no firmware
process is started (see :func:`hil_bridge.processes.plan.plan_links`).

Measured: start lateness of each process's ticks (p50, p99, max), missed periods (a tick
that started more than 20 ms late), the plant's PWM-before-next-tick check, firmware
compute time per tick, UART bytes per tick against the budget, CAN bits per tick (hub).
Ctrl-C and SIGTERM stop the processes, close the hub, and propagate (SIGTERM as
:class:`~hil_bridge.errors.RunInterrupted`); a process that dies ends the run with
:class:`~hil_bridge.errors.RealtimeChildError` naming it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import multiprocessing as mp
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.app import State
from hil_bridge import assembly, hostload
from hil_bridge.config import Config
from hil_bridge.faults.records import Detection, FaultRecord, fault_records
from hil_bridge.pacer import DEFAULT_SPIN_US
from hil_bridge.ports import qemu
from hil_bridge.ports.socketcand_hub import HubFrame, SocketcandHub
from hil_bridge.ports.wallclock import WallClock, signing_time_at
from hil_bridge.processes.child import FIRMWARE, READY_TIMEOUT_S, WORLD
from hil_bridge.processes.plan import LinkPlan, plan_links
from hil_bridge.processes.reports import AGE_COLUMNS, CONTROL_COLUMNS
from hil_bridge.processes.results import (
    Collected,
    allocation_facts,
    can_bits,
    link_section,
    merge,
    timing_section,
)
from hil_bridge.processes.supervisor import Supervisor, hub_running, sigterm_raises
from hil_bridge.recording import CandumpWriter, ChannelWriter, Recorder, TickView, TlogWriter
from hil_bridge.recording import channels as ch
from hil_bridge.recording.events import Freshness
from hil_bridge.recording.messages import (
    can_decoded_record,
    frames_of_tick,
    hub_frame_message,
    rt_timing_message,
    timing_message,
)
from hil_bridge.summary import FirmwareState, RunResult, summarize
from hil_bridge.timeseries import TimeSeries
from protocols.can_codec import CanReceiver
from protocols.signing_time import datetime_of
from protocols.timing import can_budget_bits, uart_budget_bytes

ProgressFn = Callable[[int, int], None]

START_MARGIN_NS = 200_000_000  # [ns] from "go" to the first tick (every process waiting)
END_MARGIN_S = 30.0  # [s] past the run's length before a silent process counts as hung


@dataclass
class RealtimeResult:
    """A real-time run."""

    run: RunResult
    fatal_violations: list[str]
    files: list[Path]


def run(
    cfg: Config,
    progress: ProgressFn | None = None,
    out_dir: Path | None = None,
    *,
    spin_us: int = DEFAULT_SPIN_US,
) -> RealtimeResult:
    """Run the scenario in real time (see the module doc); write files into ``out_dir``."""
    plan = plan_links(cfg)
    n_ticks = assembly.make_planner(cfg).tick_count
    if cfg.firmware == "qemu" and plan.firmware_process:
        qemu.build_image(cfg)  # before any process starts: a missing tool is one line
    collected = _run_processes(cfg, plan, n_ticks, progress, spin_us)
    cfg = with_session_start(cfg, collected.session_rtc)
    ts = merge(collected, n_ticks)
    summary = summarize(cfg, ts, "realtime")
    timing, timing_facts = timing_section(cfg, plan, collected, spin_us, START_MARGIN_NS)
    links, link_facts = link_section(collected)
    summary.timing, summary.links = timing, links
    summary.realtime = {"timing": timing_facts, "links": link_facts}
    summary.allocation, demand = allocation_facts(collected, ts, cfg)
    fw = collected.firmware
    if fw is not None:
        states = fw.rows[:, 0]
        summary.firmware_state = FirmwareState(
            final=fw.final_state,
            failsafe_entries=fw.counters["failsafe_entries"],
            arm_refused=fw.counters["arm_refused"],
            tracking_ticks=int((states == int(State.TRACKING)).sum()),
        )
    if collected.world.faults:
        summary.faults = _fault_records(cfg, collected)
    files: list[Path] = []
    if out_dir is not None and cfg.output.mcap:
        files = _record(cfg, out_dir, ts, collected)
    result = RunResult(cfg, ts, summary, collected.wall_s, demand)
    return RealtimeResult(result, timing.violations.fatal_lines(cfg.timing.fatal), files)


def _fault_records(cfg: Config, c: Collected) -> list[FaultRecord]:
    """The faults the world applied, judged by the firmware's states and detections."""
    fw = c.firmware
    if fw is None:  # a real board is the firmware: its reactions are not observed here
        return fault_records(c.world.faults, [], [])
    phase = cfg.link.stm32_phase_us
    states = [
        (k * CONTROL_PERIOD_US + phase, State(int(row[0])).name)
        for k, row in enumerate(fw.rows)
        if not np.isnan(row[0])
    ]
    return fault_records(c.world.faults, states, [Detection(*d) for d in fw.detections])


def with_session_start(cfg: Config, rtc: int) -> Config:
    """The config with ``clock.start`` the session's start the run used (the real time at its
    common start when the scenario gave none): the summary, the recording and a replay
    carry the time the nodes signed with."""
    if cfg.clock.start:
        return cfg
    start = datetime_of(rtc).isoformat(timespec="microseconds")
    return dataclasses.replace(cfg, clock=dataclasses.replace(cfg.clock, start=start))


def _run_processes(
    cfg: Config, plan: LinkPlan, n_ticks: int, progress: ProgressFn | None, spin_us: int
) -> Collected:
    before = hostload.snapshot()
    sup = Supervisor(mp.get_context("spawn"))
    hub: SocketcandHub | None = None
    hub_clock = WallClock()
    names = [WORLD, FIRMWARE] if plan.firmware_process else [WORLD]
    with contextlib.ExitStack() as stack:
        stack.enter_context(sigterm_raises())
        if plan.can == "socketcand":
            # Unpaced: the hub's paced mode waits in epoll, whose timeout is whole ms, so it
            # relays about one frame per ms (135 µs is an 8-byte frame at 1 Mbit/s). Bus
            # load is charged per tick from the frames' bit lengths instead.
            hub = SocketcandHub(channels=(plan.can_channel,), bitrate=None, clock=hub_clock)
            stack.enter_context(hub_running(hub))
        stack.callback(sup.shutdown)
        for name in names:
            sup.spawn(name, cfg, plan)
        hub_port = hub.port if hub is not None else None
        sup.send(WORLD, ("config", {"hub_port": hub_port}))
        info = sup.wait_for("ready", [WORLD], READY_TIMEOUT_S)[WORLD]
        phase_us = cfg.link.stm32_phase_us  # until the world's tick has been measured
        measured: dict[str, int] = {}
        if plan.firmware_process:
            assert hub_port is not None
            sup.send(FIRMWARE, ("config", {"slave_path": info["slave_path"], "hub_port": hub_port}))
            sup.wait_for("ready", [FIRMWARE], READY_TIMEOUT_S)
        t0 = time.monotonic_ns() + START_MARGIN_NS
        hub_clock.start(t0)
        # the session's time at the common start: one value for both processes
        rtc = assembly.session_start(cfg) if cfg.clock.start else signing_time_at(t0)
        go = {"t0_ns": t0, "n_ticks": n_ticks, "spin_us": spin_us, "session_rtc": rtc}
        sup.send(WORLD, ("go", {**go, "release_slave": plan.firmware_process}))
        if plan.firmware_process:
            sup.send(FIRMWARE, ("go", {**go, "phase_us": phase_us}))

        def on_message(process: str, kind: str, payload: Any) -> None:
            if process == WORLD and kind == "measured":
                measured.update(payload)
                new = choose_phase_us(cfg, payload["tick_p95_us"])
                if plan.firmware_process and new != phase_us:
                    sup.send(FIRMWARE, ("phase", new))

        on_progress = None if progress is None else (lambda k: progress(k, n_ticks))
        timeout = n_ticks * CONTROL_PERIOD_US * 1e-6 + START_MARGIN_NS * 1e-9 + END_MARGIN_S
        reports = sup.wait_for("done", names, timeout, on_progress, on_message)
        wall = (time.monotonic_ns() - t0) * 1e-9
        sup.close_all()
        frames = hub.drain_log() if hub is not None else []
        hub_stats = asdict(hub.stats()) if hub is not None else None
    # after the processes are reaped: their CPU time (QEMU's too) is the run's own
    load = hostload.between(before, hostload.snapshot())
    return Collected(
        reports[WORLD],
        reports.get(FIRMWARE),
        frames,
        hub_stats,
        wall,
        can_budget_bits(cfg.link.can.bitrate),
        measured.get("tick_p95_us"),
        rtc,
        load.as_dict() if load is not None else None,
    )


PHASE_MARGIN_US = 1_000  # [µs] past the world's p95 tick: the hub's relay and the pty
PHASE_MAX_US = 15_000  # [µs] the firmware's tick must still finish before t_k + 20 ms
PHASE_MIN_US = 1_000  # [µs] the sensor frames' hop through the socketcand hub


def choose_phase_us(cfg: Config, world_tick_p95_us: int) -> int:
    """The firmware's tick offset after the world's [µs].

    ``realtime.stm32_phase = "auto"``: the world's tick p95 over its ticks 10..109 (2 s)
    plus a margin, rounded up to 100 µs, so the firmware finds the fix and the sensor
    frames of t_k (the firmware switches to it from its next tick); at least 1 ms, at most
    15 ms. The pty carries the fix at once (lockstep's 5 ms phase waits for its 3.9 ms on a
    115200 baud wire), so the measured phase is the earliest that sees it. With
    ``firmware = "qemu"`` it adds ``realtime.qemu_input_us``: the image's USART takes the
    tick's bytes one per turn of QEMU's main loop (on a 30 s spiral a 4 ms phase gave
    settled errors 4-10x the fixed firmware's, 8-10 ms within 1.5x). ``"fixed"``:
    ``link.stm32_phase_us`` throughout (also the phase before the first measurement).
    """
    if cfg.realtime.stm32_phase == "fixed":
        return cfg.link.stm32_phase_us
    # the image under QEMU takes its input a byte per turn of QEMU's main loop
    image_input_us = cfg.realtime.qemu_input_us if cfg.firmware == "qemu" else 0
    want = -(-(world_tick_p95_us + PHASE_MARGIN_US + image_input_us) // 100) * 100
    return min(PHASE_MAX_US, max(PHASE_MIN_US, want))


# --- recording ------------------------------------------------------------------------------

_TRUTH = ("x", "y", "z", "theta", "u", "r", "w")
_REF = ("x_r", "y_r", "z_r", "theta_ref", "u_ref", "r_ref", "w_ref")
_ERRORS = ("x_e", "y_e", "z_e", "theta_e")
_TAU_ACTING = ("tau_u_act", "tau_w_act", "tau_r_act")


def _frames_by_tick(
    frames: list[HubFrame], n_ticks: int, phase_us: int
) -> dict[int, list[HubFrame]]:
    """The hub's frames grouped as the lockstep run drains its bus: tick k holds those
    relayed after firmware tick k − 1 up to firmware tick k (t_k + phase); the last tick
    also takes the frames relayed after it."""
    out: dict[int, list[HubFrame]] = {}
    for f in frames:
        if f.t_us >= 0:
            k = -(-(f.t_us - phase_us) // CONTROL_PERIOD_US)  # ceil
            out.setdefault(min(max(k, 0), n_ticks - 1), []).append(f)
    return out


def _pwm_after_tick(arrivals: list[int], sampled_ticks: int) -> dict[int, int]:
    """[µs] after t_k of the last PWM frame of firmware tick k (as lockstep's /timing).

    The world checks, at each of its last ``len(arrivals)`` ticks, the frames of the
    firmware tick before it; −1 is a tick without any.
    """
    first = sampled_ticks - len(arrivals) - 1  # the firmware tick the first check is for
    return {
        first + i: a - (first + i) * CONTROL_PERIOD_US for i, a in enumerate(arrivals) if a >= 0
    }


def _record(scn: Config, out_dir: Path, ts: TimeSeries, c: Collected) -> list[Path]:
    """run.mcap on the channels of every mode (:mod:`hil_bridge.recording.channels`) and
    run.log (candump of the hub).

    /stm32/io is what crossed the firmware process's HAL each tick (its taps; replay
    feeds it back), and run.tlog every MAVLink frame the two receivers accepted, at its
    receive time. Not observed here, so left empty: /uart/*, /mavlink/decoded and /tf/leso
    (the firmware process reports no position fix). /can/decoded is the hub's frames
    through a receiver that accepts every DBC message (link ``can:hub``).
    """
    mcap_path = out_dir / "run.mcap"
    files = [mcap_path]
    meta = {"scenario": {"json": json.dumps(scn.to_dict(), sort_keys=True), "source": scn.source}}
    w, fw = c.world, c.firmware
    n = ts.rows
    bits = can_bits(c.hub_frames)
    budget_b = uart_budget_bytes(scn.link.uart.baud)
    can_budget = can_budget_bits(scn.link.can.bitrate)
    col = ts.index
    phase = c.final_phase_us(scn.link.stm32_phase_us)
    frames = _frames_by_tick(c.hub_frames, n, phase)
    pwm_late = _pwm_after_tick(w.pwm_arrival_us, w.rows)
    limits = None if fw is None else Freshness(fw.stale_limits_us, fw.failsafe_limits_us)
    hub_rx = CanReceiver()
    ctl = 1 + len(AGE_COLUMNS)  # first control column of a firmware row
    with Recorder(mcap_path, metadata=meta) as rec:
        out = ChannelWriter(rec, limits)
        ref_xyz = ts.data[:n, [col["x_r"], col["y_r"], col["z_r"]]]
        out.scene(0, [(x, y, z) for x, y, z in ref_xyz.tolist()])
        for k in range(n):
            row = ts.data[k]
            t_us = k * CONTROL_PERIOD_US
            state, log_t_us = "UNKNOWN", t_us
            firmware: dict[str, float] = {}
            ages: tuple[int | None, ...] | None = None
            if fw is not None and k < fw.rows.shape[0] and not np.isnan(fw.rows[k, 0]):
                r = fw.rows[k]
                state, log_t_us = State(int(r[0])).name, t_us + phase
                ages = tuple(None if np.isnan(a) else int(a) for a in r[1:ctl])
                if not np.isnan(r[ctl:]).any():  # a tick with a control result
                    firmware = dict(zip(CONTROL_COLUMNS, r[ctl:].tolist(), strict=True))
            out.tick(
                TickView(
                    k=k,
                    t_us=t_us,
                    log_t_us=log_t_us,
                    state=state,
                    truth=[float(row[col[name]]) for name in _TRUTH],
                    reference=[float(row[col[name]]) for name in _REF],
                    errors=[float(row[col[name]]) for name in _ERRORS],
                    firmware=firmware,
                    tau_acting=[float(row[col[name]]) for name in _TAU_ACTING],
                    ages_us=ages,
                )
            )
            t_ns = log_t_us * 1000
            if fw is not None and k < len(fw.io_ticks):
                io = fw.io_ticks[k]
                out.write(ch.IO, int(str(io["t_us"])) * 1000, io)
            group = frames.get(k, [])
            if group:
                t_group = max(t_ns, max(f.t_us for f in group) * 1000)  # the last tick's tail
                out.write(ch.CAN_FRAMES, t_group, frames_of_tick(k, map(hub_frame_message, group)))
                decoded = [
                    can_decoded_record("hub", d)
                    for f in group
                    if not f.extended
                    and (d := hub_rx.feed_raw(f.arbitration_id, f.data, f.t_us)) is not None
                ]
                if decoded:
                    out.write(ch.CAN_DECODED, t_group, frames_of_tick(k, decoded))
            stm32 = None
            if fw is not None:
                stm32 = (int(fw.lateness_us[k]), float(fw.compute_us[k]), float(fw.cpu_us[k]))
            out.write(
                ch.RT_TIMING,
                t_ns,
                rt_timing_message(
                    k,
                    world_lateness_us=int(w.lateness_us[k]),
                    world_compute_us=float(w.compute_us[k]),
                    world_cpu_us=float(w.cpu_us[k]),
                    stm32=stm32,
                ),
            )
            out.write(
                ch.TIMING,
                (t_us + CONTROL_PERIOD_US) * 1000,  # once the tick is over, as lockstep
                timing_message(
                    k,
                    uart_jetson_to_stm32_bytes=w.uart.tick_bytes.get(k, 0),
                    uart_stm32_to_jetson_bytes=(
                        fw.uart.tick_bytes.get(k, 0) if fw is not None else None
                    ),
                    uart_budget_bytes=budget_b,
                    can_bits=bits.get(k, 0),
                    can_budget_bits=can_budget,
                    pwm_arrival_after_tick_us=pwm_late.get(k),
                ),
            )
    tlog_path = out_dir / "run.tlog"
    received = sorted(
        [*(fw.mavlink_frames if fw is not None else []), *w.mavlink_frames],
        key=lambda item: item[0],
    )
    with TlogWriter(tlog_path) as tlog:
        for t_rx, frame in received:
            tlog.write(max(0, t_rx), frame)
    files.append(tlog_path)
    if c.hub_frames:
        log_path = out_dir / "run.log"
        with CandumpWriter(log_path, scn.link.can.channel) as candump:
            for f in c.hub_frames:
                if f.t_us >= 0 and not f.extended:
                    candump.write(f.t_us, f.arbitration_id, f.data)
        files.append(log_path)
    return files


__all__ = ["RealtimeResult", "run"]
