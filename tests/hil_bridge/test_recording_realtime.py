"""A real-time run's run.mcap has the lockstep run's channels, schemas and layouts.

One short real-time run (two processes, a pty, the socketcand hub) and one lockstep run of
the same scenario; ``inspect`` reads both.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from hil_bridge.cli import main
from hil_bridge.commands.inspect import inspect
from hil_bridge.commands.replay import replay
from hil_bridge.recording import channels, read_messages
from tests.hil_bridge.realtime_checks import skip_if_starved
from tests.hil_bridge.recording_checks import schema_errors

pytestmark = [pytest.mark.realtime, pytest.mark.slow]

TICKS = 100  # 2 s
COMMON = ["--quiet", "--set", "duration_s=2", "--set", "output.figures=false"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("recording_realtime")
    out = {}
    for mode in ("realtime", "lockstep"):
        argv = ["run", "spiral", "--out", str(root / mode), *COMMON, "--set", f"mode={mode}"]
        assert main(argv) == 0
        out[mode] = root / mode / "run.mcap"
    return out


def declared(path: Path) -> list[tuple[str, str, str, bytes]]:
    """(topic, message encoding, schema name, schema data) of every channel, in id order."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return [
        (c.topic, c.message_encoding, summary.schemas[c.schema_id].name,
         summary.schemas[c.schema_id].data)
        for _, c in sorted(summary.channels.items())
    ]  # fmt: skip


def test_both_modes_declare_the_same_channels_and_schemas(runs: dict[str, Path]) -> None:
    rt, ls = declared(runs["realtime"]), declared(runs["lockstep"])
    assert rt == ls
    assert [d[0] for d in rt] == [c.topic for c in channels.CHANNELS]


def test_realtime_messages_validate_and_take_the_lockstep_layout(runs: dict[str, Path]) -> None:
    counts: dict[str, int] = {}
    can: list[dict[str, Any]] = []
    for topic, t_ns, msg in read_messages(runs["realtime"]):
        errors = schema_errors(channels.schema_of(topic), msg)
        assert not errors, f"{topic} at {t_ns} ns: {errors[:3]}"
        counts[topic] = counts.get(topic, 0) + 1
        if topic == "/can/frames":
            can.append(msg)
    for topic in ("/tick", "/timing", "/timing/realtime", "/tf/truth", "/tf/reference"):
        assert counts[topic] == TICKS, topic
    assert counts["/scene"] == 1 and counts["/log"] >= 1  # a late first tick may track at once
    assert counts.get("/can/decoded", 0) > TICKS // 2  # a tick whose frames came late has none
    # one message per tick, each frame with the lockstep fields
    assert [m["tick"] for m in can] == sorted({m["tick"] for m in can})
    frame = can[1]["frames"][0]
    assert {"start_ns", "end_ns", "sender", "arbitration_id", "dlc", "data", "bits"} <= set(frame)
    assert sum(len(m["frames"]) for m in can) > 5 * TICKS


def test_inspect_reads_both_modes(runs: dict[str, Path]) -> None:
    for mode, path in runs.items():
        s = inspect(path)
        assert s["ticks"]["recorded"] == TICKS, mode
        assert s["timing"]["ticks"] == TICKS, mode
        assert s["timing"]["can"]["frames_recorded"] > 5 * TICKS, mode
        assert s["timing"]["uart"]["jetson_to_stm32"]["max_bytes_per_tick"] > 0, mode
        assert sum(s["states"]["ticks"].values()) == TICKS, mode


def test_inspect_finds_the_firmware_tracking_in_both_modes(runs: dict[str, Path]) -> None:
    # a starved real-time run resets the firmware to BOOT by its watchdog, as on the robot
    skip_if_starved(json.loads((runs["realtime"].parent / "summary.json").read_text()))
    for mode, path in runs.items():
        assert inspect(path)["states"]["ticks"].get("TRACKING", 0) > TICKS // 2, mode


def test_replay_reproduces_either_recording(runs: dict[str, Path]) -> None:
    # the real-time firmware process taps its HAL as lockstep does (/stm32/io)
    assert replay(runs["realtime"]).identical
    assert replay(runs["lockstep"]).identical
