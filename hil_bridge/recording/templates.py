"""Pre-built JSON templates of the per-tick messages: the recorder's text, built directly.

The recorder writes each message as the compact JSON of its dict (``json.JSONEncoder(
separators=(",", ":"), allow_nan=False)``, ASCII). For the dozen messages of every tick,
building the dict and walking it costs more than the values' own formatting, so these
functions format the same text from the values: keys and constant strings are baked into
templates, floats are ``float.__repr__`` (what ``json`` writes), integers ``int.__repr__``.

Each function returns None when a value is not what its template expects (an int where a
float goes, a NaN or infinity, ...): the caller then builds the dict and lets ``json``
write it (or refuse it), so the bytes are always those of the dict path. The builders of
:mod:`~hil_bridge.recording.messages` and :mod:`~hil_bridge.recording.foxglove_messages`
stay the definition of every layout; ``tests/hil_bridge/test_recording_templates.py``
checks each template against them. No I/O.
"""

from __future__ import annotations

import binascii
import json
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from hil_bridge.recording.messages import physical_values
from hil_bridge.recording.schemas import FIRMWARE_FIELDS

if TYPE_CHECKING:
    from hil_bridge.ports.can_faults import BusFrame
    from hil_bridge.ports.taps import TickIo
    from hil_bridge.ports.uart_emulated import UartChunk
    from protocols.can_codec import DecodedCanFrame

__all__ = [
    "FIRMWARE_NAMES",
    "can_decoded_item",
    "can_frames",
    "frame_transform",
    "frames_of_tick",
    "io_message",
    "tick",
    "timing",
    "uart_chunk",
]

_FLOAT = float.__repr__  # json's own float formatting (TypeError for anything else)
_STR = json.encoder.encode_basestring_ascii  # a quoted JSON string, as json writes keys
_ISFINITE = math.isfinite
_NS_PER_S = 1_000_000_000


_POSE = ",".join(f'"{n}":%s' for n in ("x", "y", "z", "theta", "u", "r", "w"))
_ERRORS = ",".join(f'"{n}":%s' for n in ("x_e", "y_e", "z_e", "theta_e"))
FIRMWARE_NAMES = tuple(name for name, _, _ in FIRMWARE_FIELDS)
# the firmware record: its first field is the tick time (an int), every other a float
_FIRMWARE = '"t_us":%s,' + ",".join(f'"{n}":%s' for n in FIRMWARE_NAMES[1:])
_TICK_HEAD = '{"t_s":%s,"state":%s,"truth":{' + _POSE + '},"reference":{' + _POSE + "}"
_TICK_ERRORS = ',"errors":{' + _ERRORS + "}"
_AGES = '"ages_us":{"reference":%s,"fix":%s,"yaw":%s,"depth":%s}'


def _int_or_null(v: int | None) -> str:
    return "null" if v is None else int.__repr__(v)


def tick(
    t_s: float,
    state: str,
    *,
    truth: Sequence[float],
    reference: Sequence[float],
    errors: Sequence[float],
    firmware: Sequence[Any] | None,
    tau_acting: Sequence[float],
    ages_us: Sequence[int | None] | None,
    pwm_us: Sequence[int] | None,
) -> str | None:
    """``tick_message`` as text; ``firmware`` is the control output's fields in
    ``FIRMWARE_FIELDS`` order (None: the empty record of a tick without a result)."""
    try:
        floats = (t_s, *truth, *reference, *errors, *tau_acting)
        if firmware is not None:
            floats += tuple(firmware[1:])
        if not _ISFINITE(sum(floats)):
            return None
        f = tuple(map(_FLOAT, floats))
        n_pose = 1 + len(truth) + len(reference)
        head = _TICK_HEAD % (f[0], _STR(state), *f[1:n_pose])
        n_err = n_pose + len(errors)
        parts = [head, _TICK_ERRORS % f[n_pose:n_err]]
        n_tau = n_err + len(tau_acting)
        if firmware is None:
            parts.append(',"firmware":{}')
        else:
            record = _FIRMWARE % (int.__repr__(firmware[0]), *f[n_tau:])
            parts.append(',"firmware":{' + record + "}")
        if ages_us is not None:
            parts.append("," + _AGES % tuple(map(_int_or_null, ages_us)))
        if pwm_us is not None:
            parts.append(',"pwm_us":[' + ",".join(map(int.__repr__, pwm_us)) + "]")
        parts.append(',"tau_acting":[' + ",".join(f[n_err:n_tau]) + "]}")
        return "".join(parts)
    except (TypeError, ValueError):
        return None


_TF = (
    '{"timestamp":{"sec":%s,"nsec":%s},"parent_frame_id":"world","child_frame_id":%s,'
    '"translation":{"x":%s,"y":%s,"z":%s},"rotation":{"x":0.0,"y":0.0,"z":%s,"w":%s}}'
)


def frame_transform(
    t_ns: int, child: str, position: tuple[float, float, float], theta: float
) -> str | None:
    """``foxglove_messages.frame_transform`` as text."""
    try:
        x, y, z = position
        half = 0.5 * theta
        floats = (x, y, z, math.sin(half), math.cos(half))
        if not _ISFINITE(sum(floats)):
            return None
        sec, nsec = divmod(t_ns, _NS_PER_S)
        return _TF % (int.__repr__(sec), int.__repr__(nsec), _STR(child), *map(_FLOAT, floats))
    except (TypeError, ValueError):
        return None


def _json_int(v: object) -> str:
    """An int (or None) as json writes it; TypeError for anything else (a bool included)."""
    if v is None:
        return "null"
    if type(v) is not int:
        raise TypeError(v)
    return int.__repr__(v)


_TIMING = (
    '{"tick":%s,"uart_jetson_to_stm32_bytes":%s,"uart_stm32_to_jetson_bytes":%s,'
    '"uart_budget_bytes":%s,"can_bits":%s,"can_budget_bits":%s,"pwm_arrival_after_tick_us":%s}'
)


def timing(*values: int | None) -> str | None:
    """``timing_message`` as text, from its seven values in field order."""
    try:
        return _TIMING % tuple(map(_json_int, values))
    except TypeError:
        return None


def _b64(data: bytes) -> str:
    return binascii.b2a_base64(data, newline=False).decode("ascii")


def uart_chunk(chunk: UartChunk, link: str) -> str | None:
    """``uart_chunk_message`` as text."""
    try:
        return (
            f'{{"t_us":{_json_int(chunk.t_us)},"link":{_STR(link)},"data":"{_b64(chunk.data)}",'
            f'"dropped":{_json_int(chunk.dropped)},"start_ns":{_json_int(chunk.start_ns)},'
            f'"end_ns":{_json_int(chunk.end_ns)}}}'
        )
    except TypeError:
        return None


def frames_of_tick(tick: int, items: Sequence[str]) -> str:
    """``frames_of_tick`` as text, from its items as text."""
    return f'{{"tick":{_json_int(tick)},"frames":[{",".join(items)}]}}'


_SENDERS: dict[str, str] = {}  # a node name → its JSON string


def can_frames(tick: int, frames: Sequence[BusFrame]) -> str | None:
    """``frames_of_tick(tick, [can_frame_message(f) for f in frames])`` as text."""
    try:
        items = []
        for f in frames:
            sender = _SENDERS.get(f.sender)
            if sender is None:
                sender = _SENDERS[f.sender] = _STR(f.sender)
            faults = "[]" if not f.faults else "[" + ",".join(map(_STR, f.faults)) + "]"
            # the bus's times, ids and bit counts are ints it computed: formatted as they are
            items.append(
                f'{{"start_ns":{f.start_ns},"end_ns":{f.end_ns},"sender":{sender},'
                f'"arbitration_id":{f.arbitration_id},"dlc":{len(f.data)},'
                f'"data":"{_b64(f.data)}","bits":{f.bits},"faults":{faults}}}'
            )
        return frames_of_tick(tick, items)
    except TypeError:
        return None


def _bool(v: object) -> str:
    if v is True:
        return "true"
    if v is False:
        return "false"
    raise TypeError(v)


def io_message(io: TickIo) -> str | None:
    """``io.to_json()`` as text."""
    t_us, uart_in, uart_out = io.t_us, io.uart_in, io.uart_out
    can_in, can_out, pwm = io.can_in, io.can_out, io.pwm
    # the taps record the HAL's own ints (times, ids, pulse widths): formatted as they are
    try:
        cin = ",".join([f'[{t},{i},"{d.hex()}"]' for t, i, d in can_in])
        cout = ",".join([f'[{i},"{d.hex()}",{_bool(ok)}]' for i, d, ok in can_out])
        return (
            f'{{"t_us":{_json_int(t_us)},"uart_in":"{uart_in.hex()}",'
            f'"uart_out":"{uart_out.hex()}","can_in":[{cin}],"can_out":[{cout}],'
            f'"pwm":[{",".join(map(int.__repr__, pwm))}]}}'
        )
    except TypeError:
        return None


# (link, message name, raw values) → the item's text after its time; a tick brings the same
# pulses, heartbeats and states again and again
_DECODED: dict[tuple[str, str, tuple[int, ...]], str] = {}
_DECODED_MAX = 4096  # entries kept (the cache starts again when full)


def can_decoded_item(node: str, frame: DecodedCanFrame) -> str | None:
    """``can_decoded_record(node, frame)`` as text."""
    raw = frame.raw
    try:
        key = (node, frame.name, tuple(raw.values()))
        tail = _DECODED.get(key)
        if tail is None:
            fields = ",".join(f"{_STR(k)}:{_json_int(v)}" for k, v in raw.items())
            phys = physical_values(frame.name, raw)
            values = tuple(phys.values())
            if not _ISFINITE(sum(values)):
                return None
            physical = ",".join(f"{_STR(k)}:{_FLOAT(v)}" for k, v in zip(phys, values, strict=True))
            tail = (
                f',"link":{_STR("can:" + node)},"name":{_STR(frame.name)},'
                f'"fields":{{{fields}}},"physical":{{{physical}}}}}'
            )
            if len(_DECODED) >= _DECODED_MAX:
                _DECODED.clear()
            _DECODED[key] = tail
        return f'{{"t_us":{frame.timestamp_us}' + tail  # the receiver's arrival time, an int
    except (TypeError, ValueError):
        return None
