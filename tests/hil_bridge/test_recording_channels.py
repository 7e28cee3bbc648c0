"""The channel table, the tasr.* schemas and builders, the /log events (no run needed)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from firmware_py.reference.controller import ControlOutput
from hil_bridge.ports.can_faults import BusFrame
from hil_bridge.ports.socketcand_hub import HubFrame
from hil_bridge.recording import ChannelWriter, Recorder, TickView, channels, summarize
from hil_bridge.recording.events import EventState, Freshness, can_fault_events, firmware_events
from hil_bridge.recording.messages import (
    can_decoded_record,
    frames_of_tick,
    hub_frame_message,
    physical_values,
    rt_timing_message,
    tick_message,
    timing_message,
)
from hil_bridge.recording.schemas import (
    AGES,
    FIRMWARE_FIELDS,
    POSE_FIELDS,
    RT_TIMING_SCHEMA,
    TICK_SCHEMA,
    TIMING_SCHEMA,
    can_decoded_schema,
)
from protocols.can_codec import CanReceiver, CanTransmitter, load_cantools_database, load_database
from tests.hil_bridge.recording_checks import assert_valid, schema_errors

LIMITS = Freshness(stale_us=(40_000, 60_000, 40_000, 40_000), failsafe_us=(200_000,) * 4)
FRESH = (1_000, 21_000, 800, 700)  # [µs] input ages of a healthy tick


def test_table_has_the_channels_of_every_mode() -> None:
    topics = [c.topic for c in channels.CHANNELS]
    assert len(topics) == len(set(topics))
    assert topics[:2] == ["/tick", "/timing"]  # registration order = channel ids
    for topic in ("/stm32/io", "/uart/jetson_to_stm32", "/uart/stm32_to_jetson", "/can/frames"):
        assert topic in topics
    names = {c.topic: c.schema_name for c in channels.CHANNELS}
    assert names["/can/decoded"] == "tasr.DecodedCanOfTick"
    assert names["/tf/truth"] == names["/tf/leso"] == "foxglove.FrameTransform"
    assert names["/scene"] == "foxglove.SceneUpdate" and names["/log"] == "foxglove.Log"
    assert channels.schema_of("/tick") is TICK_SCHEMA
    with pytest.raises(KeyError, match="not a recording channel"):
        channels.schema_of("/nope")


def test_register_channels_declares_the_table(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with Recorder(path) as rec:
        channels.register_channels(rec)
        channels.register_channels(rec)  # again: the same ids, no error
    info = summarize(path)
    assert {t: d["schema"] for t, d in info["topics"].items()} == {
        c.topic: c.schema_name for c in channels.CHANNELS
    }
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    encodings = {s.name: s.encoding for s in summary.schemas.values()}
    assert set(encodings.values()) == {"jsonschema"}
    for s in summary.schemas.values():
        assert json.loads(s.data)["title"] == s.name


def test_firmware_fields_are_the_control_output_record() -> None:
    assert [n for n, _, _ in FIRMWARE_FIELDS] == [f.name for f in dataclasses.fields(ControlOutput)]


def _leaves(schema: dict[str, Any], path: str = "") -> list[tuple[str, dict[str, Any]]]:
    if schema.get("type") == "object" and "properties" in schema:
        out = []
        for k, v in schema["properties"].items():
            out += _leaves(v, f"{path}.{k}")
        return out
    return [(path, schema)]


def test_tick_schema_declares_every_nested_field_with_its_unit() -> None:
    props = TICK_SCHEMA["properties"]
    pose = [n for n, _, _ in POSE_FIELDS]
    assert list(props["truth"]["properties"]) == pose == ["x", "y", "z", "theta", "u", "r", "w"]
    assert list(props["reference"]["properties"]) == pose
    assert list(props["errors"]["properties"]) == ["x_e", "y_e", "z_e", "theta_e"]
    assert list(props["ages_us"]["properties"]) == list(AGES)
    assert props["ages_us"]["properties"]["fix"]["type"] == ["integer", "null"]
    assert len(props["firmware"]["properties"]) == len(dataclasses.fields(ControlOutput))
    for path, leaf in _leaves(TICK_SCHEMA):
        assert "type" in leaf, path
        if path.count(".") > 1:  # nested fields carry their unit
            assert "[" in leaf["description"], path


def test_tick_and_timing_messages_validate() -> None:
    truth = (0.1, -1.5, -0.2, 0.78, 0.3, 0.01, -0.02)
    fw = {n: (21_000 if n == "t_us" else 0.5) for n, _, _ in FIRMWARE_FIELDS}
    msg = tick_message(
        0.02, "TRACKING", truth=truth, reference=truth, errors=(0.0, 0.1, 0.0, -0.1),
        firmware=fw, tau_acting=(1.0, 0.0, 0.1), ages_us=(1_000, None, 800, 700),
        pwm_us=[1500] * 18,
    )  # fmt: skip
    assert_valid(TICK_SCHEMA, msg, "/tick")
    assert msg["ages_us"] == {"reference": 1_000, "fix": None, "yaw": 800, "depth": 700}
    bare = tick_message(
        0.0, "BOOT", truth=truth, reference=truth, errors=(0, 0, 0, 0), firmware={},
        tau_acting=(0, 0, 0),
    )  # fmt: skip
    assert "ages_us" not in bare and "pwm_us" not in bare
    assert_valid(TICK_SCHEMA, bare, "/tick")
    assert schema_errors(TICK_SCHEMA, {**msg, "extra": 1}) == [
        "$: field 'extra' is not declared in the schema"
    ]
    timing = timing_message(
        3, uart_jetson_to_stm32_bytes=197, uart_stm32_to_jetson_bytes=None,
        uart_budget_bytes=230, can_bits=1400, can_budget_bits=20_000,
        pwm_arrival_after_tick_us=1_500,
    )  # fmt: skip
    assert_valid(TIMING_SCHEMA, timing, "/timing")
    rt = rt_timing_message(3, world_lateness_us=12, world_compute_us=900.5, world_cpu_us=880.0,
                           stm32=(4, 1000.0, 950.0))  # fmt: skip
    assert_valid(RT_TIMING_SCHEMA, rt, "/timing/realtime")
    assert rt["stm32_lateness_us"] == 4
    assert rt_timing_message(0, world_lateness_us=0, world_compute_us=1.0, world_cpu_us=1.0,
                             stm32=None)["stm32_cpu_us"] is None  # fmt: skip


def test_hub_frames_take_the_lockstep_frame_layout() -> None:
    frame = HubFrame(41_250, "can0", "127.0.0.1:5000", 0x110, False, bytes(6), 2)
    item = hub_frame_message(frame)
    assert item["start_ns"] == item["end_ns"] == 41_250_000
    assert item["dlc"] == 6 and item["bits"] > 6 * 8 and "extended" not in item
    ext = hub_frame_message(HubFrame(0, "can0", "x", 0x1ABCDE, True, b"\x01", 1))
    assert ext["extended"] is True
    assert_valid(channels.schema_of("/can/frames"), frames_of_tick(2, [item, ext]))


def test_can_decoded_carries_physical_values_from_the_dbc() -> None:
    tx, rx = CanTransmitter(), CanReceiver()
    fid, data = tx.frame("IMU_YAW", {"Yaw": 7854, "YawRate": -100})
    decoded = rx.feed_raw(fid, data, 41_000)
    assert decoded is not None
    item = can_decoded_record("stm32", decoded)
    assert item["link"] == "can:stm32" and item["t_us"] == 41_000
    assert item["fields"] == {"Yaw": 7854, "YawRate": -100}
    assert item["physical"] == pytest.approx({"Yaw": 0.7854, "YawRate": -0.01})
    assert_valid(can_decoded_schema(), frames_of_tick(2, [item]), "/can/decoded")
    physical = can_decoded_schema()["properties"]["frames"]["items"]["properties"]["physical"]
    assert "[rad]" in physical["properties"]["Yaw"]["description"]


def test_physical_values_equal_cantools_scaling() -> None:
    db = load_cantools_database()
    for layout in load_database().messages:
        raw = {s.name: s.raw_max if k % 2 else s.raw_min for k, s in enumerate(layout.signals)}
        _, data = CanTransmitter().frame(layout.name, raw)
        expected = db.decode_message(layout.frame_id, data, scaling=True, decode_choices=False)
        got = physical_values(layout.name, raw)
        assert got == pytest.approx({k: expected[k] for k in got}), layout.name


def test_state_changes_and_stale_inputs_are_logged() -> None:
    ticks: list[tuple[str, tuple[int | None, ...]]] = [
        ("BOOT", (None, None, None, None)),
        ("BOOT", (None, 21_000, 800, 700)),
        ("ARMED", (None, 21_000, 800, 700)),  # no reference yet: not checked while ARMED
        ("TRACKING", FRESH),
        ("TRACKING", (1_000, 21_000, 45_000, 700)),  # yaw stale
        ("TRACKING", (1_000, 21_000, 65_000, 700)),  # still stale: said once
        ("TRACKING", FRESH),
        ("FAILSAFE", (1_000, 21_000, 210_000, 700)),
        ("BOOT", FRESH),
    ]
    state, logs = EventState(), []
    for k, (name, ages) in enumerate(ticks):
        state, new = firmware_events(state, k * 20_000_000, name, ages, LIMITS)
        logs += new
    got = [(m["level"], m["message"]) for m in logs]
    assert got == [
        (2, "firmware in BOOT after its first tick"),
        (2, "firmware BOOT → ARMED"),
        (2, "firmware ARMED → TRACKING"),
        (3, "yaw input stale: 45000 µs old (limit 40000 µs)"),
        (2, "yaw input fresh again: 800 µs old"),
        (4, "firmware TRACKING → FAILSAFE: yaw 210000 µs old (failsafe limit 200000 µs)"),
        (3, "firmware FAILSAFE → BOOT (disarmed)"),
    ]
    assert logs[3]["timestamp"] == {"sec": 0, "nsec": 80_000_000}
    assert {m["name"] for m in logs} == {"stm32"}
    for m in logs:
        assert_valid(channels.schema_of("/log"), m, "/log")


def test_without_ages_only_state_changes_are_logged() -> None:
    state, logs = firmware_events(EventState(), 0, "UNKNOWN")
    assert [m["message"] for m in logs] == ["firmware in UNKNOWN after its first tick"]
    state, logs = firmware_events(state, 20_000_000, "UNKNOWN")
    assert logs == []
    _, logs = firmware_events(EventState("TRACKING"), 0, "FAILSAFE")
    assert [m["message"] for m in logs] == ["firmware TRACKING → FAILSAFE"]


def test_injected_can_faults_are_logged() -> None:
    frames = [
        BusFrame(0, 135_000, "imu", 0x110, bytes(6), 120, ("drop",)),
        BusFrame(200_000, 335_000, "depth", 0x120, bytes(5), 100),
        BusFrame(400_000, 535_000, "x", 0x7AB, bytes(1), 60, ("corrupt", "delay")),
    ]
    logs = can_fault_events(frames)
    assert [(m["level"], m["message"]) for m in logs] == [
        (3, "CAN 0x110 IMU_YAW from imu: drop"),
        (3, "CAN 0x7AB from x: corrupt, delay"),
    ]
    assert logs[0]["timestamp"] == {"sec": 0, "nsec": 135_000} and logs[0]["name"] == "can"


class ListRecorder:
    """Records what a ChannelWriter writes (the Recorder's two methods)."""

    def __init__(self) -> None:
        self.schemas: dict[str, Any] = {}
        self.messages: list[tuple[str, int, Any]] = []

    def channel(self, topic: str, schema: Any) -> int:
        self.schemas.setdefault(topic, schema)
        return list(self.schemas).index(topic) + 1

    def write(self, topic: str, t_ns: int, message: Any) -> None:
        assert topic in self.schemas
        self.messages.append((topic, t_ns, message))


def test_channel_writer_writes_tick_frames_and_events() -> None:
    rec = ListRecorder()
    w = ChannelWriter(rec, LIMITS)
    assert list(rec.schemas) == [c.topic for c in channels.CHANNELS]
    w.scene(0, [(0.0, 0.0, -1.0), (1.0, 0.0, -1.0)])
    truth = (0.5, -1.5, -0.2, 0.78, 0.3, 0.01, -0.02)
    fw = {n: (21_000 if n == "t_us" else 0.25) for n, _, _ in FIRMWARE_FIELDS}
    for k, (state, firmware) in enumerate((("BOOT", {}), ("TRACKING", fw))):
        w.tick(
            TickView(
                k, k * 20_000, k * 20_000 + 1_000, state, truth, truth, (0.0, 0.0, 0.0, 0.0),
                firmware, (0.0, 0.0, 0.0), FRESH, [1500] * 18, (0.49, -1.51),
            )
        )  # fmt: skip
    topics = [t for t, _, _ in rec.messages]
    assert topics == [
        "/scene",
        "/tick", "/tf/truth", "/tf/reference", "/log",  # BOOT: no control result, no /tf/leso
        "/tick", "/tf/truth", "/tf/reference", "/tf/leso", "/log",
    ]  # fmt: skip
    for topic, _, msg in rec.messages:
        assert_valid(rec.schemas[topic], msg, topic)
    leso = next(m for t, _, m in rec.messages if t == "/tf/leso")
    assert leso["translation"] == {"x": 0.49, "y": -1.51, "z": 0.25}
    assert leso["timestamp"] == {"sec": 0, "nsec": 21_000_000}  # the firmware's tick
    truth_tf = [m for t, _, m in rec.messages if t == "/tf/truth"][1]
    assert truth_tf["timestamp"] == {"sec": 0, "nsec": 20_000_000}  # the sensor instant
    assert [m["message"] for t, _, m in rec.messages if t == "/log"] == [
        "firmware in BOOT after its first tick",
        "firmware BOOT → TRACKING",
    ]
    w.can_faults(21_000_000, [BusFrame(0, 135_000, "imu", 0x110, bytes(6), 120, ("drop",))])
    topic, t_ns, log = rec.messages[-1]
    assert (topic, t_ns, log["timestamp"]) == ("/log", 21_000_000, {"sec": 0, "nsec": 135_000})
