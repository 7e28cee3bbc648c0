"""The lockstep mode's recording: what its emulated links and HAL taps saw, per tick.

The lockstep mode hands each finished tick to :func:`record_tick`; this writes the shared
channels through the :class:`~hil_bridge.recording.writer.ChannelWriter` (``/tick``, the
Foxglove frames, ``/log``) and the lockstep-only ones from the rig's ports: ``/stm32/io``
(the HAL taps), ``/uart/*`` chunks and ``/can/frames`` drained from the emulated links,
the decoded records the receivers' listeners collected, the candump log and ``/timing``
(written once a tick is over on every link). :func:`listen` registers those listeners.
"""

from __future__ import annotations

import dataclasses
import json
from typing import TYPE_CHECKING, Any, Protocol

from firmware_py.jetson.node import JetsonNode
from firmware_py.jetson.planner import Planner
from firmware_py.reference.backstepping import BodyErrors
from firmware_py.signals import CONTROL_PERIOD_US, Reference
from firmware_py.stm32.app import AppConfig, FirmwareApp, TickReport
from hil_bridge.config import Config
from hil_bridge.plant_node import PlantNode
from hil_bridge.ports.can_emulated import EmulatedCanBus
from hil_bridge.ports.taps import TickIo
from hil_bridge.ports.uart_emulated import UartPair
from hil_bridge.recording import channels as ch
from hil_bridge.recording import templates
from hil_bridge.recording.events import Freshness
from hil_bridge.recording.logs import CandumpWriter, TlogWriter
from hil_bridge.recording.messages import (
    can_decoded_record,
    can_frame_message,
    control_fields,
    frames_of_tick,
    mavlink_decoded_record,
    timing_message,
    uart_chunk_message,
)
from hil_bridge.recording.recorder import MESSAGE_JSON, Recorder
from hil_bridge.recording.writer import ChannelWriter, TickView
from hil_bridge.scheduler import Scheduler
from protocols.can_codec import DecodedCanFrame
from protocols.mavlink_codec import Received
from protocols.timing import can_budget_bits
from sim_plant.dynamics import PlantState

if TYPE_CHECKING:
    from hil_bridge.ports.can_faults import BusFrame


class Rig(Protocol):
    """What the recording reads of a lockstep rig (``modes.lockstep.LockstepRig``)."""

    scn: Config
    sched: Scheduler
    uart: UartPair
    bus: EmulatedCanBus
    jetson: JetsonNode
    app: FirmwareApp
    plant_node: PlantNode
    io: TickIo
    decoded_mavlink: list[dict[str, Any] | str]  # items as dicts, or as their JSON text
    decoded_can: list[dict[str, Any] | str]


class Sample(Protocol):
    """One finished tick (``modes.lockstep.TickSample``, a frozen record)."""

    @property
    def k(self) -> int: ...
    @property
    def t_us(self) -> int: ...
    @property
    def state(self) -> PlantState: ...
    @property
    def tau_act(self) -> tuple[float, float, float]: ...
    @property
    def report(self) -> TickReport: ...
    @property
    def ref(self) -> Reference: ...
    @property
    def errors(self) -> BodyErrors: ...


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}  # a record class → its field names


def record_fields(rec: Any) -> dict[str, Any]:
    """A dataclass record's fields as a JSON-ready dict (ClassVars excluded)."""
    names = _FIELD_NAMES.get(type(rec))
    if names is None:
        names = _FIELD_NAMES[type(rec)] = tuple(f.name for f in dataclasses.fields(rec))
    out: dict[str, Any] = {}
    for name in names:
        v = getattr(rec, name)
        out[name] = list(v) if isinstance(v, tuple) else v
    return out


def _as_text(item: dict[str, Any]) -> dict[str, Any] | str:
    """An item of a tick's decoded list as its JSON text now (the dict if it has none:
    the recorder then refuses it as before)."""
    try:
        return MESSAGE_JSON.encode(item)
    except (TypeError, ValueError):
        return item


def _can_item(node: str, d: DecodedCanFrame) -> dict[str, Any] | str:
    text = templates.can_decoded_item(node, d)
    return text if text is not None else can_decoded_record(node, d)


def _write_items(
    rec: ChannelWriter, topic: str, t_ns: int, k: int, items: list[dict[str, Any] | str]
) -> None:
    """A tick's decoded items as one message: as text when every item is text."""
    if rec.takes_text and all(type(i) is str for i in items):
        rec.write_text(topic, t_ns, templates.frames_of_tick(k, items), dict)  # type: ignore[arg-type]
    else:
        dicts = [json.loads(i) if isinstance(i, str) else i for i in items]
        rec.write(topic, t_ns, frames_of_tick(k, dicts))


def listen(fil: Rig, tlog: TlogWriter | None) -> None:
    """Listen on the receivers: every MAVLink frame that passes goes to the tlog (receive
    time), and every decoded MAVLink record and CAN frame to the tick's /mavlink/decoded
    and /can/decoded messages."""
    if tlog is None:
        return
    listen_firmware(fil, fil.app, tlog)
    listen_jetson(fil, fil.jetson, tlog)

    def can_logged(d: DecodedCanFrame) -> None:
        fil.decoded_can.append(_can_item("act", d))  # raw and physical values

    fil.plant_node.rx.add_listener(can_logged)


def _mavlink_logger(fil: Rig, tlog: TlogWriter, link: str) -> Any:
    clock = fil.sched.clock

    def logged(r: Received) -> None:
        now = clock.micros()
        tlog.write(now, r.frame)
        fil.decoded_mavlink.append(
            _as_text(
                mavlink_decoded_record(now, link, r.message.msg_name(), record_fields(r.message))
            )
        )

    return logged


def listen_firmware(fil: Rig, app: FirmwareApp, tlog: TlogWriter) -> None:
    """Listen on the receivers of firmware ``app`` (again after a reset gives a fresh one)."""
    app.rx.add_listener(_mavlink_logger(fil, tlog, "jetson_to_stm32"))

    def can_logged(d: DecodedCanFrame) -> None:
        fil.decoded_can.append(_can_item("stm32", d))  # raw and physical values

    app.can_rx.add_listener(can_logged)


def listen_jetson(fil: Rig, jetson: JetsonNode, tlog: TlogWriter) -> None:
    """Listen on the receiver of ``jetson`` (again after a restart gives a fresh one)."""
    jetson.rx.add_listener(_mavlink_logger(fil, tlog, "stm32_to_jetson"))


def record_start(rec: Recorder, planner: Planner, cfg: AppConfig) -> ChannelWriter:
    """Register the channel table on ``rec`` and write the scene (the planned path);
    ``cfg`` gives the input age limits the /log events use."""
    writer = ChannelWriter(rec, Freshness(tuple(cfg.stale_us), tuple(cfg.failsafe_us)))
    refs = (planner.reference(k * CONTROL_PERIOD_US) for k in range(planner.tick_count))
    writer.scene(0, [(r.x, r.y, r.z) for r in refs])
    return writer


def record_tick(
    fil: Rig, rec: ChannelWriter, candump: CandumpWriter | None, sample: Sample
) -> None:
    """Write tick ``sample.k`` (and the /timing of the tick before it, now complete)."""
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
    io = fil.io
    text = rec.takes_text
    rec.write_text(ch.IO, t_ns, templates.io_message(io) if text else None, io.to_json)
    for topic, decoded in (
        (ch.MAVLINK_DECODED, fil.decoded_mavlink),
        (ch.CAN_DECODED, fil.decoded_can),
    ):
        if decoded:
            _write_items(rec, topic, t_ns, k, decoded)
            decoded.clear()
    _record_chunks(fil, rec)
    frames = fil.bus.drain_frames()
    if frames:
        _record_frames(rec, candump, t_ns, k, frames)
    if k > 0:
        _record_timing(fil, rec, k - 1)  # the previous tick is complete on every link


def _record_chunks(fil: Rig, rec: ChannelWriter) -> None:
    """The UART writes of both directions since the last call (/uart/*)."""
    text = rec.takes_text
    for link, chunks in (
        ("jetson_to_stm32", fil.uart.a_to_b.drain_chunks()),
        ("stm32_to_jetson", fil.uart.b_to_a.drain_chunks()),
    ):
        topic = "/uart/" + link
        for chunk in chunks:
            rec.write_text(
                topic,
                chunk.t_us * 1000,
                templates.uart_chunk(chunk, link) if text else None,
                lambda c=chunk, link=link: uart_chunk_message(c, link),  # type: ignore[misc]
            )


def _record_frames(
    rec: ChannelWriter, candump: CandumpWriter | None, t_ns: int, k: int, frames: list[BusFrame]
) -> None:
    """The bus frames completed since the last call: /can/frames, their fault events, the
    candump log."""
    rec.write_text(
        ch.CAN_FRAMES,
        t_ns,
        templates.can_frames(k, frames) if rec.takes_text else None,
        lambda: frames_of_tick(k, [can_frame_message(f) for f in frames]),
    )
    rec.can_faults(t_ns, frames)
    if candump is not None:
        candump.write_frames([(f.end_ns // 1000, f.arbitration_id, f.data) for f in frames])


def _record_timing(fil: Rig, rec: ChannelWriter, k: int) -> None:
    """/timing of tick k: bytes and bits that STARTED in it (call once tick k is over)."""
    # the PWM frames of tick k are checked at the sensor instant of tick k + 1
    arrival = fil.plant_node.stats.arrival_by_tick.get(k)
    late = None if arrival is None else arrival - k * CONTROL_PERIOD_US
    values = (
        k,
        fil.uart.a_to_b.bytes_in_tick(k),
        fil.uart.b_to_a.bytes_in_tick(k),
        fil.uart.a_to_b.budget_bytes,
        fil.bus.bits_in_tick(k),
        can_budget_bits(fil.scn.link.can.bitrate),
        late,
    )
    rec.write_text(
        ch.TIMING,
        (k * CONTROL_PERIOD_US + CONTROL_PERIOD_US) * 1000,
        templates.timing(*values) if rec.takes_text else None,
        lambda: timing_message(
            k,
            uart_jetson_to_stm32_bytes=values[1],
            uart_stm32_to_jetson_bytes=values[2],
            uart_budget_bytes=values[3],
            can_bits=values[4],
            can_budget_bits=values[5],
            pwm_arrival_after_tick_us=late,
        ),
    )


def record_end(fil: Rig, rec: ChannelWriter, candump: CandumpWriter | None, last_tick: int) -> None:
    """After the last tick: its frames and chunks still on the links, and its /timing."""
    t_end_ns = (last_tick + 1) * CONTROL_PERIOD_US * 1000
    _record_chunks(fil, rec)
    frames = fil.bus.drain_frames()
    if frames:
        _record_frames(rec, candump, t_end_ns, last_tick, frames)
    _record_timing(fil, rec, last_tick)
