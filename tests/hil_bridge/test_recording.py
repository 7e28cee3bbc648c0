"""Recorder round trip, summary, schemas, error handling, link record helpers."""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from hil_bridge.errors import RecordingError
from hil_bridge.ports.can_emulated import EmulatedCanBus
from hil_bridge.ports.uart_emulated import EmulatedUartLink
from hil_bridge.recording import (
    CAN_FRAME_SCHEMA,
    UART_CHUNK_SCHEMA,
    Recorder,
    b64,
    can_frame_message,
    read_messages,
    summarize,
    uart_chunk_message,
)
from hil_bridge.scheduler import VirtualClock

STATE_SCHEMA = {
    "title": "tasr.PlantState",
    "type": "object",
    "properties": {"x": {"type": "number"}, "tick": {"type": "integer"}},
}


def sample_messages() -> list[tuple[str, int, dict[str, Any]]]:
    out: list[tuple[str, int, dict[str, Any]]] = []
    for k in range(3_000):
        t_ns = k * 20_000_000
        out.append(("/plant/state", t_ns, {"x": k * 0.001, "tick": k, "name": "spiral"}))
        if k % 3 == 0:
            out.append(
                ("/uart/raw", t_ns + 5, {"t_us": t_ns // 1000, "data": b64(bytes([k % 256]) * 17)})
            )
    return out


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_round_trip_message_by_message(tmp_path: Path, compression: str) -> None:
    path = tmp_path / "run.mcap"
    msgs = sample_messages()
    with Recorder(path, compression=compression) as rec:
        assert rec.channel("/plant/state", STATE_SCHEMA) == 1
        assert rec.channel("/uart/raw", UART_CHUNK_SCHEMA) == 2
        assert rec.channel("/plant/state", STATE_SCHEMA) == 1  # registered once
        for topic, t_ns, m in msgs:
            rec.write(topic, t_ns, m)
    assert rec.closed
    assert list(read_messages(path)) == msgs
    only_uart = list(read_messages(path, topics=["/uart/raw"]))
    assert only_uart == [m for m in msgs if m[0] == "/uart/raw"]
    assert base64.b64decode(only_uart[1][2]["data"]) == bytes([3]) * 17


def test_summary(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    msgs = sample_messages()
    with Recorder(path) as rec:
        rec.channel("/plant/state", STATE_SCHEMA)
        rec.channel("/uart/raw", UART_CHUNK_SCHEMA)
        for topic, t_ns, m in msgs:
            rec.write(topic, t_ns, m)
    s = summarize(path)
    assert s["message_count"] == len(msgs)
    assert s["topics"]["/plant/state"]["count"] == 3_000
    assert s["topics"]["/uart/raw"] == {
        "count": 1_000,
        "schema": "tasr.UartChunk",
        "message_encoding": "json",
    }
    assert s["start_ns"] == 0 and s["end_ns"] == 2_999 * 20_000_000
    assert s["schemas"] == ["tasr.PlantState", "tasr.UartChunk"]
    assert s["chunks"] >= 2  # 64 KiB chunks


def test_file_is_foxglove_style_json_schema(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with Recorder(path) as rec:
        rec.channel("/uart/raw", UART_CHUNK_SCHEMA)
        rec.write("/uart/raw", 42, {"data": b64(b"\x00\xff")})
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        (schema,) = summary.schemas.values()
        (channel,) = summary.channels.values()
        (_, _, message) = next(iter(reader.iter_messages()))
    assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
    assert json.loads(schema.data)["properties"]["data"]["contentEncoding"] == "base64"
    assert message.log_time == message.publish_time == 42
    assert message.sequence == 0


def test_misuse_is_refused(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "x.mcap")
    rec.channel("/a", STATE_SCHEMA)
    with pytest.raises(RecordingError, match="another schema"):
        rec.channel("/a", {"title": "other", "type": "object"})
    with pytest.raises(RecordingError, match=r"not registered.*/a"):
        rec.write("/b", 0, {})
    with pytest.raises(RecordingError, match="t_ns"):
        rec.write("/a", -1, {})
    with pytest.raises(RecordingError, match="t_ns"):
        rec.write("/a", 1.5, {})  # type: ignore[arg-type]
    with pytest.raises(RecordingError, match="JSON"):
        rec.write("/a", 0, {"x": float("nan")})
    with pytest.raises(RecordingError, match="JSON"):
        rec.write("/a", 0, {"x": b"raw bytes"})
    rec.close()
    rec.close()  # idempotent
    with pytest.raises(RecordingError, match="closed"):
        rec.write("/a", 0, {})
    with pytest.raises(RecordingError, match="compression"):
        Recorder(tmp_path / "y.mcap", compression="gzip")
    with pytest.raises(RecordingError, match="cannot open"):
        list(read_messages(tmp_path / "missing.mcap"))


def test_link_records(tmp_path: Path) -> None:
    clock = VirtualClock()
    link = EmulatedUartLink(115200, tx_buffer_bytes=8, clock=clock)
    link.tx.write(b"0123456789")
    bus = EmulatedCanBus(clock=clock)
    node = bus.attach("fw")
    bus.attach("plant")
    node.send(0x101, b"\xde\xad")
    clock.set(1_000)
    path = tmp_path / "links.mcap"
    with Recorder(path) as rec:
        rec.channel("/uart/jetson_to_stm32", UART_CHUNK_SCHEMA)
        rec.channel("/can/frames", CAN_FRAME_SCHEMA)
        for chunk in link.drain_chunks():
            rec.write("/uart/jetson_to_stm32", chunk.t_us * 1000, uart_chunk_message(chunk, "j2s"))
        for frame in bus.drain_frames():
            rec.write("/can/frames", frame.end_ns, can_frame_message(frame))
    (uart, can_msg) = list(read_messages(path))
    assert base64.b64decode(uart[2]["data"]) == b"01234567"
    assert uart[2]["dropped"] == 2 and uart[2]["link"] == "j2s"
    assert can_msg[2]["arbitration_id"] == 0x101 and can_msg[2]["dlc"] == 2
    assert base64.b64decode(can_msg[2]["data"]) == b"\xde\xad"
    assert can_msg[1] == can_msg[2]["end_ns"]
