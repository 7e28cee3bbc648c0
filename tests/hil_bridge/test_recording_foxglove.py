"""Our Foxglove schemas are Foxglove's own: checked against what the foxglove-sdk ships.

The SDK exposes each well-known message's definition as ``foxglove.messages.<Name>.
get_schema()``: a protobuf ``FileDescriptorSet`` (schema encoding ``protobuf``). It is
read here with a small wire-format parser (the SDK needs no protobuf runtime, and neither
do we), and compared with our JSON schema under Foxglove's JSON mapping: message → object
titled with the message's full name, ``google.protobuf.Timestamp`` / ``Duration`` →
``{sec, nsec}`` objects titled ``time`` / ``duration``, enum → ``oneOf`` of integer
constants, ``bytes`` → base64 string, ``repeated`` → array, unsigned → integer ≥ 0.
Then the messages our builders write are rebuilt as SDK objects (whose constructors
refuse unknown fields and wrong types) and encoded.
"""

from __future__ import annotations

import base64
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import pytest

from hil_bridge.recording import channels
from hil_bridge.recording.foxglove_messages import (
    TRUTH_FRAME,
    decimate,
    frame_transform,
    log_message,
    scene_update,
    timestamp,
    yaw_quaternion,
)
from hil_bridge.recording.foxglove_schemas import (
    FRAME_TRANSFORM_SCHEMA,
    LOG_SCHEMA,
    SCENE_UPDATE_SCHEMA,
)
from tests.hil_bridge.recording_checks import assert_valid

with warnings.catch_warnings():  # a development dependency (foxglove-sdk): imported, not skipped
    warnings.simplefilter("ignore", DeprecationWarning)
    import foxglove.messages as fox

OURS = {s["title"]: s for s in (FRAME_TRANSFORM_SCHEMA, SCENE_UPDATE_SCHEMA, LOG_SCHEMA)}

# --- a FileDescriptorSet reader: just the fields a message definition needs ---------------

WIRE_VARINT, WIRE_64, WIRE_LEN, WIRE_32 = 0, 1, 2, 5
LABEL_REPEATED = 3
# FieldDescriptorProto.Type → Foxglove's JSON type
PROTO_JSON_TYPE = {
    1: "number",  # double
    2: "number",  # float
    3: "integer",  # int64
    4: "uint",  # uint64
    5: "integer",  # int32
    6: "uint",  # fixed64
    7: "uint",  # fixed32
    8: "boolean",
    9: "string",
    12: "bytes",
    13: "uint",  # uint32
    15: "integer",  # sfixed32
    16: "integer",  # sfixed64
    17: "integer",  # sint32
    18: "integer",  # sint64
}
TYPE_MESSAGE, TYPE_ENUM = 11, 14
WELL_KNOWN_TIMES = {"google.protobuf.Timestamp": "time", "google.protobuf.Duration": "duration"}


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        byte = buf[i]
        i += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return value, i


def _records(buf: bytes) -> list[tuple[int, Any]]:
    """(field number, value) of a serialized protobuf message, in order."""
    out: list[tuple[int, Any]] = []
    i = 0
    while i < len(buf):
        key, i = _varint(buf, i)
        number, wire = key >> 3, key & 7
        value: int | bytes
        if wire == WIRE_VARINT:
            value, i = _varint(buf, i)
        elif wire == WIRE_LEN:
            n, i = _varint(buf, i)
            value, i = buf[i : i + n], i + n
        elif wire == WIRE_64:
            value, i = buf[i : i + 8], i + 8
        elif wire == WIRE_32:
            value, i = buf[i : i + 4], i + 4
        else:
            raise ValueError(f"wire type {wire} at byte {i}")
        out.append((number, value))
    return out


def _text(records: list[tuple[int, Any]], number: int) -> str:
    return next((bytes(v).decode() for n, v in records if n == number), "")


@dataclass(frozen=True)
class ProtoField:
    name: str
    repeated: bool
    type: int
    type_name: str  # full name of a message or enum type


@dataclass
class Definitions:
    messages: dict[str, list[ProtoField]]
    enums: dict[str, dict[str, int]]


def _add_enum(defs: Definitions, prefix: str, data: bytes) -> None:
    rec = _records(data)
    values = {}
    for n, v in rec:
        if n == 2:  # EnumValueDescriptorProto: name 1, number 2
            value = _records(bytes(v))
            number = next((int(x) for k, x in value if k == 2), 0)
            values[_text(value, 1)] = number
    defs.enums[f"{prefix}.{_text(rec, 1)}"] = values


def _add_message(defs: Definitions, prefix: str, data: bytes) -> None:
    rec = _records(data)
    full = f"{prefix}.{_text(rec, 1)}"
    fields = []
    for n, v in rec:
        if n == 2:  # FieldDescriptorProto: name 1, label 4, type 5, type_name 6
            f = dict(_records(bytes(v)))
            type_name = bytes(f.get(6, b"")).decode().lstrip(".")
            name = bytes(f[1]).decode()
            fields.append(ProtoField(name, f.get(4) == LABEL_REPEATED, int(f[5]), type_name))
        elif n == 3:  # nested message
            _add_message(defs, full, bytes(v))
        elif n == 4:  # nested enum
            _add_enum(defs, full, bytes(v))
    defs.messages[full] = fields


def parse_descriptor_set(data: bytes) -> Definitions:
    """Messages and enums of a FileDescriptorSet, by full name."""
    defs = Definitions({}, {})
    for n, file_data in _records(data):
        if n != 1:  # FileDescriptorSet.file
            continue
        rec = _records(bytes(file_data))
        package = _text(rec, 2)
        for k, v in rec:
            if k == 4:  # FileDescriptorProto.message_type
                _add_message(defs, package, bytes(v))
            elif k == 5:  # FileDescriptorProto.enum_type
                _add_enum(defs, package, bytes(v))
    return defs


# --- both definitions as one comparable shape --------------------------------------------


def sdk_shape(defs: Definitions, name: str) -> Any:
    """Foxglove's JSON shape of message ``name`` from the SDK's definitions."""
    if name in WELL_KNOWN_TIMES:
        return WELL_KNOWN_TIMES[name]
    shape: dict[str, Any] = {}
    for f in defs.messages[name]:
        if f.type == TYPE_MESSAGE:
            item: Any = sdk_shape(defs, f.type_name)
        elif f.type == TYPE_ENUM:
            item = ("enum", tuple(sorted(defs.enums[f.type_name].items())))
        else:
            item = PROTO_JSON_TYPE[f.type]
        shape[f.name] = ("array", item) if f.repeated else item
    return (name, shape)


def json_shape(schema: Mapping[str, Any], where: str = "$") -> Any:
    """The same shape from one of our JSON schemas (asserting Foxglove's conventions)."""
    if "oneOf" in schema:
        return ("enum", tuple(sorted((alt["title"], alt["const"]) for alt in schema["oneOf"])))
    kind = schema["type"]
    if kind == "object" and schema.get("title") in ("time", "duration"):
        props = schema["properties"]
        assert set(props) == {"sec", "nsec"}, where
        assert props["nsec"] == {"type": "integer", "minimum": 0, "maximum": 999_999_999}
        sec_min = {"minimum": 0} if schema["title"] == "time" else {}
        assert props["sec"] == {"type": "integer", **sec_min}, where
        return schema["title"]
    if kind == "object":
        props = schema["properties"]
        assert schema.get("required") == list(props), f"{where}: every field is required"
        return (schema["title"], {k: json_shape(v, f"{where}.{k}") for k, v in props.items()})
    if kind == "array":
        return ("array", json_shape(schema["items"], f"{where}[]"))
    if kind == "string" and schema.get("contentEncoding") == "base64":
        return "bytes"
    if kind == "integer" and schema.get("minimum") == 0:
        return "uint"
    assert kind in ("number", "string", "boolean", "integer"), where
    return kind


def differences(ours: Any, sdk: Any, where: str) -> list[str]:
    """Where two shapes differ: names, missing or extra fields, types."""
    if isinstance(sdk, tuple) and len(sdk) == 2 and isinstance(sdk[1], dict):
        if not (isinstance(ours, tuple) and isinstance(ours[1], dict)):
            return [f"{where}: {ours!r:.60} is not the message {sdk[0]}"]
        out = [] if ours[0] == sdk[0] else [f"{where}: titled {ours[0]}, not {sdk[0]}"]
        for name in sdk[1].keys() - ours[1].keys():
            out.append(f"{where}.{name}: in Foxglove's definition, missing here")
        for name in ours[1].keys() - sdk[1].keys():
            out.append(f"{where}.{name}: not in Foxglove's definition")
        for name in sdk[1].keys() & ours[1].keys():
            out += differences(ours[1][name], sdk[1][name], f"{where}.{name}")
        return out
    if isinstance(sdk, tuple) and sdk[0] == "array":
        if not (isinstance(ours, tuple) and ours[0] == "array"):
            return [f"{where}: not an array"]
        return differences(ours[1], sdk[1], f"{where}[]")
    return [] if ours == sdk else [f"{where}: {ours!r} here, {sdk!r} in Foxglove's definition"]


def sdk_definition(title: str) -> tuple[str, Definitions]:
    schema = getattr(fox, title.removeprefix("foxglove.")).get_schema()
    assert schema.encoding == "protobuf"
    return schema.name, parse_descriptor_set(bytes(schema.data))


@pytest.mark.parametrize("title", sorted(OURS))
def test_schema_is_foxglove_definition(title: str) -> None:
    name, defs = sdk_definition(title)
    assert name == title  # the MCAP schema name Foxglove dispatches on
    diffs = differences(json_shape(OURS[title]), sdk_shape(defs, name), title)
    assert not diffs, "\n".join(diffs)


def test_the_parser_reads_a_known_definition() -> None:
    # guards the comparison itself: FrameTransform as the Foxglove docs give it
    _, defs = sdk_definition("foxglove.FrameTransform")
    fields = {f.name: (f.type, f.type_name) for f in defs.messages["foxglove.FrameTransform"]}
    assert fields == {
        "timestamp": (TYPE_MESSAGE, "google.protobuf.Timestamp"),
        "parent_frame_id": (9, ""),
        "child_frame_id": (9, ""),
        "translation": (TYPE_MESSAGE, "foxglove.Vector3"),
        "rotation": (TYPE_MESSAGE, "foxglove.Quaternion"),
    }
    _, log = sdk_definition("foxglove.Log")
    assert log.enums["foxglove.Log.Level"]["ERROR"] == 4


def test_every_foxglove_channel_uses_a_checked_schema() -> None:
    used = {c.schema_name for c in channels.CHANNELS if c.schema_name.startswith("foxglove.")}
    assert used == set(OURS)
    for c in channels.CHANNELS:
        if c.schema_name.startswith("foxglove."):
            assert c.schema is OURS[c.schema_name]


# --- the messages we write, rebuilt by the SDK --------------------------------------------

ENUMS = {
    "foxglove.LogLevel": "LogLevel",
    "foxglove.LineType": "LinePrimitiveLineType",
    "foxglove.SceneEntityDeletionType": "SceneEntityDeletionType",
}


def to_sdk(schema: Mapping[str, Any], value: Any) -> Any:
    """Our JSON message as the SDK's object (TypeError on a field or type it refuses)."""
    if "oneOf" in schema:
        enum = getattr(fox, ENUMS[schema["title"]])
        members = [getattr(enum, a) for a in dir(enum) if a[:1].isupper()]
        return next(m for m in members if m.value == value)
    title = schema.get("title")
    if title == "time":
        return fox.Timestamp(sec=value["sec"], nsec=value["nsec"])
    if title == "duration":
        return fox.Duration(sec=value["sec"], nsec=value["nsec"])
    kind = schema["type"]
    if kind == "object":
        cls = getattr(fox, str(title).removeprefix("foxglove."))
        props = schema["properties"]
        return cls(**{k: to_sdk(props[k], v) for k, v in value.items()})
    if kind == "array":
        return [to_sdk(schema["items"], v) for v in value]
    if schema.get("contentEncoding") == "base64":
        return base64.b64decode(value)
    return value


def sample_messages() -> list[tuple[Mapping[str, Any], dict[str, Any]]]:
    path = decimate([(0.1 * k, -1.5 + 0.01 * k, -0.001 * k) for k in range(5000)])
    return [
        (FRAME_TRANSFORM_SCHEMA, frame_transform(21_000_000, TRUTH_FRAME, (0.5, -1.5, -0.2), 0.8)),
        (SCENE_UPDATE_SCHEMA, scene_update(0, path)),
        (LOG_SCHEMA, log_message(3_041_000_000, "ERROR", "firmware TRACKING → FAILSAFE", "x")),
    ]


@pytest.mark.parametrize("n", range(3))
def test_written_messages_are_accepted_by_the_sdk(n: int) -> None:
    schema, msg = sample_messages()[n]
    assert_valid(schema, msg, schema["title"])
    sdk_msg = to_sdk(schema, msg)
    assert type(sdk_msg).__name__ == schema["title"].removeprefix("foxglove.")
    assert len(sdk_msg.encode()) > 10


def test_time_and_yaw() -> None:
    assert timestamp(3_041_000_123) == {"sec": 3, "nsec": 41_000_123}
    assert timestamp(0) == {"sec": 0, "nsec": 0}
    q = yaw_quaternion(1.5707963267948966)  # 90° about +z
    assert q["x"] == q["y"] == 0.0
    assert q["z"] == pytest.approx(0.7071067811865476) and q["w"] == pytest.approx(q["z"])
    ft = frame_transform(0, TRUTH_FRAME, (1.0, 2.0, -3.0), -0.5)
    assert (ft["parent_frame_id"], ft["child_frame_id"]) == ("world", "truth")
    assert ft["translation"] == {"x": 1.0, "y": 2.0, "z": -3.0}  # z up, as the world frame


def test_path_is_decimated_keeping_both_ends() -> None:
    pts = [(float(k), 0.0, 0.0) for k in range(11_000)]
    out = decimate(pts, 2000)
    assert len(out) <= 2001 and out[0] == pts[0] and out[-1] == pts[-1]
    assert decimate(pts[:10], 2000) == pts[:10]
    with pytest.raises(ValueError, match="max_points"):
        decimate(pts, 1)
