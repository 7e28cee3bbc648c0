"""A lockstep run's run.mcap: every channel of the table, valid messages, Foxglove's view.

Two short runs of the spiral through the command line: a clean one, and one with a UART
outage (the firmware goes to FAILSAFE) and CAN frame drops.
"""

from __future__ import annotations

import itertools
import math
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

from hil_bridge.cli import main
from hil_bridge.recording import channels, read_messages, summarize
from tests.hil_bridge.recording_checks import schema_errors

TICKS = 100  # 2 s at 50 Hz
COMMON = ["--quiet", "--set", "duration_s=2", "--set", "output.figures=false"]
FAULTS = ["--set", "faults.uart_outage=[0.8, 1.4]", "--set", "faults.can_drop_probability=0.05"]


def run_spiral(out: Path, *extra: str) -> list[tuple[str, int, Any]]:
    status = main(["run", "spiral", "--out", str(out), *COMMON, *extra])
    assert status in (0, 3)  # 3: a fatal timing check failed (the outage), files written
    return list(read_messages(out / "run.mcap"))


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("recording_runs")
    clean = run_spiral(root / "clean")
    faulty = run_spiral(root / "faulty", *FAULTS)
    return {"clean": clean, "faulty": faulty, "path": root / "clean" / "run.mcap"}


def by_topic(messages: list[tuple[str, int, Any]], topic: str) -> list[Any]:
    return [m for t, _, m in messages if t == topic]


def test_every_channel_of_the_table_with_its_schema(runs: dict[str, Any]) -> None:
    info = summarize(runs["path"])
    assert {t: d["schema"] for t, d in info["topics"].items()} == {
        c.topic: c.schema_name for c in channels.CHANNELS
    }
    counts = {t: d["count"] for t, d in info["topics"].items()}
    for topic in ("/tick", "/timing", "/stm32/io", "/tf/truth", "/tf/reference"):
        assert counts[topic] == TICKS, topic
    assert counts["/scene"] == 1
    assert counts["/timing/realtime"] == 0  # real time only
    assert 0 < counts["/tf/leso"] < TICKS  # from the first tick with a control result
    assert counts["/can/frames"] >= TICKS and counts["/can/decoded"] >= TICKS - 1
    assert counts["/mavlink/decoded"] > TICKS // 2 and counts["/log"] >= 2


@pytest.mark.parametrize("name", ["clean", "faulty"])
def test_every_message_validates_against_its_schema(runs: dict[str, Any], name: str) -> None:
    seen: Counter[str] = Counter()
    for topic, t_ns, msg in runs[name]:
        errors = schema_errors(channels.schema_of(topic), msg)
        assert not errors, f"{topic} at {t_ns} ns: {errors[:3]}"
        seen[topic] += 1
    assert len(seen) >= len(channels.CHANNELS) - 1  # all but /timing/realtime


def test_frames_follow_the_truth_and_the_reference(runs: dict[str, Any]) -> None:
    msgs = runs["clean"]
    ticks, truth, ref = (by_topic(msgs, t) for t in ("/tick", "/tf/truth", "/tf/reference"))
    for tick, tf_t, tf_r in zip(ticks, truth, ref, strict=True):
        t_ns = round(tick["t_s"] * 1e9)
        assert tf_t["timestamp"]["sec"] * 10**9 + tf_t["timestamp"]["nsec"] == t_ns
        assert tf_t["translation"] == {k: tick["truth"][k] for k in "xyz"}
        assert tf_r["translation"] == {k: tick["reference"][k] for k in "xyz"}
        q = tf_t["rotation"]
        yaw = 2 * math.atan2(q["z"], q["w"])
        assert math.remainder(yaw - tick["truth"]["theta"], 2 * math.pi) == pytest.approx(0.0)
    (scene,) = by_topic(msgs, "/scene")
    ids = [e["id"] for e in scene["entities"]]
    assert ids == ["reference_path", "robot", "reference_marker"]
    path = scene["entities"][0]["lines"][0]["points"]
    assert len(path) == TICKS
    assert path[0] == {k: ticks[0]["reference"][k] for k in "xyz"}
    assert scene["entities"][1]["frame_id"] == "truth" and scene["entities"][1]["frame_locked"]


def test_leso_frame_is_the_firmware_view(runs: dict[str, Any]) -> None:
    msgs = runs["clean"]
    fw = {m["firmware"]["t_us"]: m["firmware"] for m in by_topic(msgs, "/tick") if m["firmware"]}
    leso = by_topic(msgs, "/tf/leso")
    assert len(leso) == len(fw)
    for tf in leso:
        t_us = (tf["timestamp"]["sec"] * 10**9 + tf["timestamp"]["nsec"]) // 1000
        assert tf["translation"]["z"] == fw[t_us]["z1w"]
        assert tf["child_frame_id"] == "leso"


def test_state_changes_are_logged(runs: dict[str, Any]) -> None:
    clean = [m["message"] for m in by_topic(runs["clean"], "/log")]
    states = [m["state"] for m in by_topic(runs["clean"], "/tick")]
    changes = [f"firmware {a} → {b}" for a, b in itertools.pairwise(states) if a != b]
    assert clean == ["firmware in BOOT after its first tick", *changes]
    assert "firmware BOOT → TRACKING" in changes  # armed and tracking within one tick
    faulty = by_topic(runs["faulty"], "/log")
    times = [t for topic, t, _ in runs["faulty"] if topic == "/log"]
    assert times == sorted(times)  # in time order: a log panel lists it as it plays
    failsafe = [m for m in faulty if "→ FAILSAFE" in m["message"]]
    assert failsafe and failsafe[0]["level"] == 4  # ERROR, with the input that timed out
    assert "failsafe limit" in failsafe[0]["message"]
    stale = [m for m in faulty if "input stale" in m["message"]]
    assert stale and all(m["level"] == 3 for m in stale)
    drops = [m for m in faulty if m["name"] == "can"]
    assert drops and all(m["message"].endswith(": drop") for m in drops)
    dropped_frames = sum(
        "drop" in f["faults"] for m in by_topic(runs["faulty"], "/can/frames") for f in m["frames"]
    )
    assert len(drops) == dropped_frames


def test_can_decoded_has_physical_values(runs: dict[str, Any]) -> None:
    frames = [f for m in by_topic(runs["clean"], "/can/decoded") for f in m["frames"]]
    names = {f["name"] for f in frames}
    assert {"IMU_YAW", "DEPTH", "DVL_VEL", "PWM_CMD_0", "TAU_ACHIEVED"} <= names
    for f in frames:
        assert f["physical"].keys() == f["fields"].keys()
        if f["name"] == "IMU_YAW":
            assert f["physical"]["Yaw"] == pytest.approx(f["fields"]["Yaw"] * 1e-4)
            assert f["physical"]["YawRate"] == pytest.approx(f["fields"]["YawRate"] * 1e-4)
        if f["name"] == "DEPTH":
            assert f["physical"]["Depth"] == pytest.approx(f["fields"]["Depth"] * 1e-4)
        if f["name"] == "DVL_VEL":
            assert f["physical"]["Surge"] == pytest.approx(f["fields"]["Surge"] * 1e-4)
            assert f["physical"]["Heave"] == pytest.approx(f["fields"]["Heave"] * 1e-4)
