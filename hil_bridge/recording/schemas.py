"""JSON schemas of the project's own recording channels (``tasr.*``).

Every nested record declares its fields, with the type and the unit in the description:
Foxglove's plot panel lists the fields a schema declares. Binary payloads are base64
strings declared with ``"contentEncoding": "base64"``. The Foxglove well-known schemas are
in :mod:`hil_bridge.recording.foxglove_schemas`; which topic carries which schema is
:mod:`hil_bridge.recording.channels`.
"""

from __future__ import annotations

import functools
from typing import Any

from protocols.can_codec import load_database

__all__ = [
    "AGES",
    "CAN_FRAME_SCHEMA",
    "CAN_TICK_SCHEMA",
    "DECODED_SCHEMA",
    "ERRORS",
    "FIRMWARE_FIELDS",
    "POSE_FIELDS",
    "RT_TIMING_SCHEMA",
    "TICK_SCHEMA",
    "TIMING_SCHEMA",
    "UART_CHUNK_SCHEMA",
    "bytes_field",
    "can_decoded_schema",
]

JsonSchema = dict[str, Any]


def _num(description: str) -> JsonSchema:
    return {"type": "number", "description": description}


def _int(description: str) -> JsonSchema:
    return {"type": "integer", "description": description}


def _int_or_null(description: str) -> JsonSchema:
    return {"type": ["integer", "null"], "description": description}


def _object(description: str, properties: dict[str, JsonSchema]) -> JsonSchema:
    return {"type": "object", "description": description, "properties": properties}


def bytes_field(description: str) -> dict[str, str]:
    """JSON-schema property for a binary payload (Foxglove decodes it as bytes)."""
    return {"type": "string", "contentEncoding": "base64", "description": description}


# --- /tick --------------------------------------------------------------------------------

# (name, unit, meaning) of the plant state and of the reference: world frame, z up, yaw
# counter-clockwise from +x; u, r, w in the body frame (Eq. 1).
POSE_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("x", "m", "position x"),
    ("y", "m", "position y"),
    ("z", "m", "position z (up; depth = −z)"),
    ("theta", "rad", "yaw, continuous"),
    ("u", "m/s", "surge velocity"),
    ("r", "rad/s", "yaw rate"),
    ("w", "m/s", "heave velocity"),
)
ERRORS: tuple[tuple[str, str], ...] = (
    ("x_e", "m"),
    ("y_e", "m"),
    ("z_e", "m"),
    ("theta_e", "rad"),
)
AGES = ("reference", "fix", "yaw", "depth")  # the firmware's inputs, in TickReport order
# Every field of firmware_py.reference.controller.ControlOutput, in declaration order, with
# its unit (a test checks this table against the dataclass).
FIRMWARE_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("t_us", "µs", "firmware tick time"),
    ("tau_u", "N", "surge force command, saturated"),
    ("tau_w", "N", "heave force command, saturated"),
    ("tau_r", "N·m", "yaw moment command, saturated"),
    ("tau_u_cmd", "N", "surge force before saturation"),
    ("tau_w_cmd", "N", "heave force before saturation"),
    ("tau_r_cmd", "N·m", "yaw moment before saturation"),
    ("x_e", "m", "body-frame error x (Eq. 15, measured pose)"),
    ("y_e", "m", "body-frame error y (Eq. 15)"),
    ("z_e", "m", "depth error (Eq. 15)"),
    ("theta_e", "rad", "yaw error (Eq. 15)"),
    ("x_bar", "m", "x̄ of the virtual surge law"),
    ("u_d", "m/s", "desired surge velocity (Eq. 24a)"),
    ("r_d", "rad/s", "desired yaw rate (Eq. 24b)"),
    ("w_d", "m/s", "desired heave velocity (Eq. 24c)"),
    ("u_d_dot", "m/s²", "derivative of u_d used (TD v2, or difference)"),
    ("r_d_dot", "rad/s²", "derivative of r_d used"),
    ("w_d_dot", "m/s²", "derivative of w_d used"),
    ("td_u_v1", "m/s", "TD tracking of u_d"),
    ("td_r_v1", "rad/s", "TD tracking of r_d"),
    ("z1u", "m", "LESO surge: arc length s"),
    ("z2u", "m/s", "LESO surge: u"),
    ("z3u", "m/s²", "LESO surge: lumped disturbance"),
    ("z1r", "rad", "LESO yaw: θ"),
    ("z2r", "rad/s", "LESO yaw: r"),
    ("z3r", "rad/s²", "LESO yaw: lumped disturbance"),
    ("z1w", "m", "LESO heave: z"),
    ("z2w", "m/s", "LESO heave: w"),
    ("z3w", "m/s²", "LESO heave: lumped disturbance"),
    ("theta", "rad", "continuous yaw the firmware measured"),
    ("s", "m", "arc length the firmware measured"),
)


def _pose(description: str) -> JsonSchema:
    return _object(description, {n: _num(f"{what} [{unit}]") for n, unit, what in POSE_FIELDS})


TICK_SCHEMA: JsonSchema = {
    "title": "tasr.Tick",
    "type": "object",
    "description": "One control tick: plant truth, reference, firmware internals, τ, PWM",
    "properties": {
        "t_s": _num("sensor instant t_k of the tick [s]"),
        "state": {
            "type": "string",
            "description": "firmware state after the tick: BOOT, ARMED, TRACKING, FAILSAFE "
            "(UNKNOWN: a real board, not observed)",
        },
        "truth": _pose("the plant's true state at t_k"),
        "reference": _pose("the planner's reference for t_k"),
        "errors": _object(
            "Eq. 15 body-frame errors of the truth against the reference",
            {n: _num(f"{n} [{unit}]") for n, unit in ERRORS},
        ),
        "firmware": _object(
            "the control law's output record (empty outside TRACKING)",
            {
                n: (_int if unit == "µs" else _num)(f"{what} [{unit}]")
                for n, unit, what in FIRMWARE_FIELDS
            },
        ),
        "ages_us": _object(
            "age of each firmware input at the tick (null: none received yet)",
            {n: _int_or_null(f"age of the {n} input [µs]") for n in AGES},
        ),
        "pwm_us": {
            "type": "array",
            "items": {"type": "integer"},
            "description": "the 18 committed pulse widths, channel order [µs]",
        },
        "tau_acting": {
            "type": "array",
            "items": {"type": "number"},
            "description": "τ acting on the plant at t_k: τu [N], τw [N], τr [N·m]",
        },
    },
}

# --- /timing, /timing/realtime --------------------------------------------------------------

TIMING_SCHEMA: JsonSchema = {
    "title": "tasr.TickTiming",
    "type": "object",
    "description": "Per-tick link use against the 0.02 s budgets (written once the tick is over)",
    "properties": {
        "tick": _int("tick index k"),
        "uart_jetson_to_stm32_bytes": _int("bytes that started on the line in the tick [B]"),
        "uart_stm32_to_jetson_bytes": _int_or_null(
            "bytes that started on the line in the tick [B] (null: a real board's side)"
        ),
        "uart_budget_bytes": _int("bytes the line carries in one tick [B]"),
        "can_bits": _int("worst-case bits of the frames charged to the tick [bit]"),
        "can_budget_bits": _int("bits the bus carries in one tick [bit]"),
        "pwm_arrival_after_tick_us": _int_or_null(
            "arrival of the tick's last PWM frame after t_k [µs] (null: none arrived)"
        ),
    },
}
RT_TIMING_SCHEMA: JsonSchema = {
    "title": "tasr.RealtimeTickTiming",
    "type": "object",
    "description": "Per-tick wall-clock timing of a real-time run (link use is on /timing)",
    "properties": {
        "tick": _int("tick index k"),
        "world_lateness_us": _int("start of the world's tick after its due time [µs]"),
        "stm32_lateness_us": _int_or_null("start of the firmware's tick after due [µs]"),
        "stm32_compute_us": {
            "type": ["number", "null"],
            "description": "wall time of the firmware's tick [µs]",
        },
        "stm32_cpu_us": {
            "type": ["number", "null"],
            "description": "CPU time of the firmware's tick [µs]",
        },
        "world_compute_us": _num("wall time of the world's tick [µs]"),
        "world_cpu_us": _num("CPU time of the world's tick [µs]"),
    },
}

# --- /uart/*, /can/frames -----------------------------------------------------------------

UART_CHUNK_SCHEMA: JsonSchema = {
    "title": "tasr.UartChunk",
    "type": "object",
    "properties": {
        "t_us": _int("write time [µs]"),
        "link": {"type": "string", "description": "direction, e.g. jetson_to_stm32"},
        "data": bytes_field("bytes accepted into the transmit buffer"),
        "dropped": _int("bytes dropped, buffer full [B]"),
        "start_ns": _int("serialization start [ns]"),
        "end_ns": _int("serialization end [ns]"),
    },
}
CAN_FRAME_SCHEMA: JsonSchema = {
    "title": "tasr.CanFrame",
    "type": "object",
    "properties": {
        "start_ns": _int("start of frame [ns] (real time: the hub's relay stamp)"),
        "end_ns": _int("end of frame [ns] (real time: the hub's relay stamp)"),
        "sender": {"type": "string", "description": "node name (real time: hub client)"},
        "arbitration_id": {"type": "integer"},
        "dlc": _int("payload length [B]"),
        "data": bytes_field("payload as delivered"),
        "bits": _int("worst-case frame length [bit]"),
        "faults": {
            "type": "array",
            "items": {"type": "string"},
            "description": "injected faults applied to the frame, in order",
        },
        "extended": {
            "type": "boolean",
            "description": "29-bit identifier (present only when true)",
        },
    },
}
CAN_TICK_SCHEMA: JsonSchema = {
    "title": "tasr.CanFramesOfTick",
    "type": "object",
    "description": "Every CAN frame that completed on the bus since the previous firmware tick",
    "properties": {
        "tick": _int("tick index k"),
        "frames": {"type": "array", "items": CAN_FRAME_SCHEMA},
    },
}

# --- /mavlink/decoded, /can/decoded --------------------------------------------------------

_DECODED_COMMON: dict[str, JsonSchema] = {
    "t_us": _int("receive time [µs]"),
    "link": {"type": "string", "description": "receiver: UART direction or can:<node>"},
    "name": {"type": "string", "description": "message name"},
}
DECODED_SCHEMA: JsonSchema = {
    "title": "tasr.DecodedMavlinkOfTick",
    "type": "object",
    "description": "The MAVLink messages that passed every receiver check in one tick, "
    "decoded (NED, MAVLink units)",
    "properties": {
        "tick": _int("tick index k"),
        "frames": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    **_DECODED_COMMON,
                    "fields": {"type": "object", "description": "the message's fields"},
                },
            },
        },
    },
}


@functools.cache
def can_decoded_schema() -> JsonSchema:
    """Schema of /can/decoded: raw signal values and, per DBC signal, the physical value.

    The ``physical`` properties are every payload signal of ``protocols/tasr.dbc`` with its
    unit and scaling (a name shared by several messages, e.g. the heartbeats' ``State``,
    is one property).
    """
    raw: dict[str, JsonSchema] = {}
    physical: dict[str, JsonSchema] = {}
    for msg in load_database().messages:
        for sig in msg.signals:
            if sig.name in physical:
                for prop in (raw[sig.name], physical[sig.name]):
                    prop["description"] = f"{msg.name}, " + prop["description"]
                continue
            unit = f" [{sig.unit}]" if sig.unit else ""
            raw[sig.name] = _int(f"{msg.name}.{sig.name} raw [{sig.raw_min}, {sig.raw_max}]")
            physical[sig.name] = _num(
                f"{msg.name}.{sig.name}{unit} = raw · {sig.scale:g} + {sig.offset:g}"
            )
    return {
        "title": "tasr.DecodedCanOfTick",
        "type": "object",
        "description": "The CAN frames that passed every receiver check (DLC, E2E CRC, "
        "counter, range) in one tick, decoded with protocols/tasr.dbc",
        "properties": {
            "tick": _int("tick index k"),
            "frames": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        **_DECODED_COMMON,
                        "fields": _object("raw integer of each signal", raw),
                        "physical": _object("scaled value of each signal", physical),
                    },
                },
            },
        },
    }
