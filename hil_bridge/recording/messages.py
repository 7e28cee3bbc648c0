"""Message builders of the ``tasr.*`` channels: values in, JSON-ready dicts out, no I/O.

Both run modes build their messages here, so a topic has one layout whatever wrote it.
Each builder names the schema of :mod:`hil_bridge.recording.schemas` it fills.
"""

from __future__ import annotations

import binascii
import functools
import operator
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from hil_bridge.recording.schemas import AGES, FIRMWARE_FIELDS
from protocols.can_codec import load_database
from protocols.timing import can_frame_bits

if TYPE_CHECKING:
    from hil_bridge.ports.can_faults import BusFrame
    from hil_bridge.ports.socketcand_hub import HubFrame
    from hil_bridge.ports.uart_emulated import UartChunk
    from protocols.can_codec import DecodedCanFrame

__all__ = [
    "b64",
    "can_decoded_record",
    "can_frame_message",
    "control_fields",
    "frames_of_tick",
    "hub_frame_message",
    "mavlink_decoded_record",
    "physical_values",
    "rt_timing_message",
    "tick_message",
    "timing_message",
    "uart_chunk_message",
]

NS_PER_US = 1000
_FIRMWARE_NAMES = tuple(name for name, _, _ in FIRMWARE_FIELDS)


def b64(data: bytes) -> str:
    """Binary payload as the base64 text a ``contentEncoding: base64`` field holds."""
    return binascii.b2a_base64(data, newline=False).decode("ascii")  # = base64.b64encode


# --- /tick --------------------------------------------------------------------------------


_FIRMWARE_VALUES = operator.attrgetter(*_FIRMWARE_NAMES)


def control_fields(control: Any) -> dict[str, Any]:
    """The ``firmware`` record of /tick from a ``ControlOutput`` (every field, in order)."""
    return dict(zip(_FIRMWARE_NAMES, _FIRMWARE_VALUES(control), strict=True))


def _pose(values: Sequence[float]) -> dict[str, float]:
    x, y, z, theta, u, r, w = values
    return {"x": x, "y": y, "z": z, "theta": theta, "u": u, "r": r, "w": w}


def tick_message(
    t_s: float,
    state: str,
    *,
    truth: Sequence[float],
    reference: Sequence[float],
    errors: Sequence[float],
    firmware: Mapping[str, Any],
    tau_acting: Sequence[float],
    ages_us: Sequence[int | None] | None = None,
    pwm_us: Sequence[int] | None = None,
) -> dict[str, Any]:
    """Message of ``TICK_SCHEMA``.

    ``truth`` and ``reference`` are (x, y, z, θ, u, r, w), ``errors`` (x_e, y_e, z_e, θ_e),
    ``ages_us`` per input (reference, fix, yaw, depth); ``ages_us`` and ``pwm_us`` are
    left out when the run did not observe them.
    """
    x_e, y_e, z_e, theta_e = errors
    msg: dict[str, Any] = {
        "t_s": t_s,
        "state": state,
        "truth": _pose(truth),
        "reference": _pose(reference),
        "errors": {"x_e": x_e, "y_e": y_e, "z_e": z_e, "theta_e": theta_e},
        "firmware": dict(firmware),
    }
    if ages_us is not None:
        msg["ages_us"] = dict(zip(AGES, ages_us, strict=True))
    if pwm_us is not None:
        msg["pwm_us"] = list(pwm_us)
    msg["tau_acting"] = list(tau_acting)
    return msg


# --- /timing, /timing/realtime --------------------------------------------------------------


def timing_message(
    tick: int,
    *,
    uart_jetson_to_stm32_bytes: int,
    uart_stm32_to_jetson_bytes: int | None,
    uart_budget_bytes: int,
    can_bits: int,
    can_budget_bits: int,
    pwm_arrival_after_tick_us: int | None,
) -> dict[str, Any]:
    """Message of ``TIMING_SCHEMA`` (bytes and bits that started in tick ``tick``)."""
    return {
        "tick": tick,
        "uart_jetson_to_stm32_bytes": uart_jetson_to_stm32_bytes,
        "uart_stm32_to_jetson_bytes": uart_stm32_to_jetson_bytes,
        "uart_budget_bytes": uart_budget_bytes,
        "can_bits": can_bits,
        "can_budget_bits": can_budget_bits,
        "pwm_arrival_after_tick_us": pwm_arrival_after_tick_us,
    }


def rt_timing_message(
    tick: int,
    *,
    world_lateness_us: int,
    world_compute_us: float,
    world_cpu_us: float,
    stm32: tuple[int, float, float] | None,
) -> dict[str, Any]:
    """Message of ``RT_TIMING_SCHEMA``; ``stm32`` is (lateness [µs], wall [µs], CPU [µs])
    of the firmware's tick, None without a firmware process."""
    lateness, compute, cpu = stm32 if stm32 is not None else (None, None, None)
    return {
        "tick": tick,
        "world_lateness_us": world_lateness_us,
        "stm32_lateness_us": lateness,
        "stm32_compute_us": compute,
        "stm32_cpu_us": cpu,
        "world_compute_us": world_compute_us,
        "world_cpu_us": world_cpu_us,
    }


# --- /uart/*, /can/frames -----------------------------------------------------------------


def uart_chunk_message(chunk: UartChunk, link: str) -> dict[str, Any]:
    """Message of ``UART_CHUNK_SCHEMA``."""
    return {
        "t_us": chunk.t_us,
        "link": link,
        "data": b64(chunk.data),
        "dropped": chunk.dropped,
        "start_ns": chunk.start_ns,
        "end_ns": chunk.end_ns,
    }


def can_frame_message(frame: BusFrame) -> dict[str, Any]:
    """Item of ``CAN_FRAME_SCHEMA`` for a frame of the emulated bus."""
    return {
        "start_ns": frame.start_ns,
        "end_ns": frame.end_ns,
        "sender": frame.sender,
        "arbitration_id": frame.arbitration_id,
        "dlc": len(frame.data),
        "data": b64(frame.data),
        "bits": frame.bits,
        "faults": list(frame.faults),
    }


def hub_frame_message(frame: HubFrame) -> dict[str, Any]:
    """Item of ``CAN_FRAME_SCHEMA`` for a frame the socketcand hub relayed.

    The hub stamps a frame once, when it relays it: that stamp is its start and its end.
    ``bits`` is the worst-case length, as the emulated bus charges it.
    """
    t_ns = frame.t_us * NS_PER_US
    msg: dict[str, Any] = {
        "start_ns": t_ns,
        "end_ns": t_ns,
        "sender": frame.sender,
        "arbitration_id": frame.arbitration_id,
        "dlc": len(frame.data),
        "data": b64(frame.data),
        "bits": can_frame_bits(len(frame.data), frame.extended),
        "faults": [],
    }
    if frame.extended:
        msg["extended"] = True
    return msg


def frames_of_tick(tick: int, frames: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Message of ``CAN_TICK_SCHEMA``, ``DECODED_SCHEMA`` or ``can_decoded_schema()``."""
    return {"tick": tick, "frames": list(frames)}


# --- /mavlink/decoded, /can/decoded --------------------------------------------------------


def mavlink_decoded_record(
    t_us: int, link: str, name: str, fields: Mapping[str, Any]
) -> dict[str, Any]:
    """One item of /mavlink/decoded: a MAVLink message that passed the receiver."""
    return {"t_us": t_us, "link": link, "name": name, "fields": dict(fields)}


@functools.cache
def _scaling() -> dict[str, tuple[tuple[str, float, float], ...]]:
    # (signal, factor, offset) of every message of the DBC, computed once
    return {
        m.name: tuple((s.name, s.scale, s.offset) for s in m.signals)
        for m in load_database().messages
    }


def physical_values(name: str, raw: Mapping[str, int]) -> dict[str, float]:
    """Physical value of each signal of DBC message ``name``: raw · factor + offset."""
    return {sig: raw[sig] * factor + offset for sig, factor, offset in _scaling()[name]}


def can_decoded_record(node: str, frame: DecodedCanFrame) -> dict[str, Any]:
    """One item of /can/decoded: a frame that passed ``node``'s receiver checks."""
    return {
        "t_us": frame.timestamp_us,
        "link": f"can:{node}",
        "name": frame.name,
        "fields": dict(frame.raw),
        "physical": physical_values(frame.name, frame.raw),
    }
