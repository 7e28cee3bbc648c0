"""``tasr-fil inspect``: the summary agrees with the run's own summary and with the file."""

from __future__ import annotations

import itertools
import json
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

from firmware_py.stm32.app import State
from hil_bridge import cli, config
from hil_bridge.commands.inspect import inspect
from hil_bridge.modes import lockstep
from hil_bridge.recording import read_messages, summarize


@pytest.fixture(scope="module")
def outage(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, lockstep.LockstepResult]:
    """4 s spiral, noisy fix, the Jetson's UART cut from 1.5 s: TRACKING → FAILSAFE."""
    out = tmp_path_factory.mktemp("inspect")
    scn = config.load("spiral").with_overrides(
        (
            "duration_s=4",
            "settle_s=1",
            "sensors.position_noise_m=0.002",
            "faults.uart_outage=[1.5, 10.0]",
        )
    )
    return out / "run.mcap", lockstep.run(scn, None, out)


@pytest.fixture(scope="module")
def summary(outage: tuple[Path, lockstep.LockstepResult]) -> dict[str, Any]:
    return inspect(outage[0])


def test_scenario_and_ticks(
    summary: dict[str, Any], outage: tuple[Path, lockstep.LockstepResult]
) -> None:
    scn = outage[1].run.scenario
    s = summary["scenario"]
    assert (s["name"], s["source"], s["firmware"], s["seed"]) == (
        scn.name,
        scn.source,
        scn.firmware,
        scn.seed,
    )
    assert s["error"] is None
    assert summary["ticks"] == {
        "recorded": 200,
        "planned": 200,
        "contiguous": True,
        "first_gap": None,
        "duration_s": pytest.approx(4.0),
    }
    assert not summary["truncated"] and summary["recovered_to"] is None


def test_rms_equals_the_run_summary(
    summary: dict[str, Any], outage: tuple[Path, lockstep.LockstepResult]
) -> None:
    run = outage[1].run.summary.as_dict()
    assert summary["rms"]["whole"] == run["rms"]  # exactly: same samples, same reduction
    assert summary["rms"]["settled"] == run["rms_settled"]
    assert summary["rms"]["settle_s"] == 1.0


def test_state_timeline_matches_the_firmware_reports(
    summary: dict[str, Any], outage: tuple[Path, lockstep.LockstepResult]
) -> None:
    reports = outage[1].rig.reports
    assert summary["states"]["ticks"] == dict(Counter(r.state.name for r in reports))
    expected = [
        {"tick": k, "t_s": k * 0.02, "from": a.state.name, "to": b.state.name}
        for k, (a, b) in enumerate(itertools.pairwise(reports), start=1)
        if a.state is not b.state
    ]
    got = summary["states"]["transitions"]
    assert [{**t, "t_s": round(t["t_s"], 9)} for t in got] == expected
    to_failsafe = [t for t in expected if t["to"] == State.FAILSAFE.name]
    assert len(to_failsafe) == 1
    # the reference stops at 1.5 s; past its 200 ms failsafe limit the firmware gives up
    assert 1.5 + 0.2 <= to_failsafe[0]["t_s"] <= 1.5 + 0.3


def test_timing_matches_the_run_summary(
    summary: dict[str, Any], outage: tuple[Path, lockstep.LockstepResult]
) -> None:
    timing = outage[1].run.summary.as_dict()["timing"]
    t = summary["timing"]
    assert t["ticks"] == 200
    for d in ("jetson_to_stm32", "stm32_to_jetson"):
        assert t["uart"][d]["max_bytes_per_tick"] == timing["uart"][d]["max_bytes_per_tick"]
        assert t["uart"][d]["budget_bytes_per_tick"] == timing["uart"][d]["budget_bytes_per_tick"]
        assert t["uart"][d]["over_budget_ticks"] == timing["uart"][d]["over_budget_ticks"]
    assert t["can"]["max_bits_per_tick"] == timing["can"]["max_bits_per_tick"] > 1000
    assert t["can"]["budget_bits_per_tick"] == timing["can"]["budget_bits_per_tick"]
    assert t["can"]["max_load"] == pytest.approx(timing["can"]["max_load"])
    assert t["pwm"]["missed_ticks"] == timing["deadline"]["pwm_deadline_misses"]
    assert (
        t["pwm"]["ticks_with_pwm"] + t["pwm"]["missed_ticks"]
        == (timing["deadline"]["ticks_checked"])
    )
    assert 0 < t["pwm"]["arrival_after_tick_max_us"] < t["pwm"]["deadline_us"] == 20_000
    frames = sum(len(m["frames"]) for _, _, m in read_messages(outage[0], ["/can/frames"]))
    assert t["can"]["frames_recorded"] == frames > 0
    assert t["can"]["ticks_counted"] == 199  # the last tick's frames were still on the bus


def test_timing_can_bits_count_the_whole_tick(outage: tuple[Path, lockstep.LockstepResult]) -> None:
    path = outage[0]
    bits: dict[int, int] = {}
    for _, _, m in read_messages(path, ["/can/frames"]):
        for f in m["frames"]:
            k = f["start_ns"] // 20_000_000
            bits[k] = bits.get(k, 0) + f["bits"]
    recorded = {m["tick"]: m["can_bits"] for _, _, m in read_messages(path, ["/timing"])}
    complete = sorted(bits)[:-1]
    assert [recorded[k] for k in complete] == [bits[k] for k in complete]


def test_topics_match_the_file(
    summary: dict[str, Any], outage: tuple[Path, lockstep.LockstepResult]
) -> None:
    path = outage[0]
    seen: dict[str, list[int]] = {}
    for topic, t_ns, _ in read_messages(path):
        seen.setdefault(topic, []).append(t_ns)
    index = summarize(path)["topics"]
    assert set(summary["topics"]) == set(index)
    for topic, d in summary["topics"].items():
        assert d["count"] == index[topic]["count"] == len(seen.get(topic, []))
        assert d["schema"] == index[topic]["schema"]
        if d["count"]:
            assert (d["first_ns"], d["last_ns"]) == (min(seen[topic]), max(seen[topic]))
    assert summary["messages"] == summarize(path)["message_count"]


def test_last_tick(summary: dict[str, Any], outage: tuple[Path, lockstep.LockstepResult]) -> None:
    *_, (_, _, last) = read_messages(outage[0], ["/tick"])
    assert summary["last_tick"]["index"] == 199
    assert summary["last_tick"]["t_s"] == last["t_s"]
    assert summary["last_tick"]["state"] == last["state"] == "FAILSAFE"
    assert summary["last_tick"]["errors"] == last["errors"]


def test_text_output(
    outage: tuple[Path, lockstep.LockstepResult], capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["inspect", str(outage[0])]) == 0
    text = capsys.readouterr().out
    assert "scenario spiral (source spiral)" in text
    assert "ticks 200 of 200 planned" in text
    assert "TRACKING → FAILSAFE" in text
    assert "settled (t ≥ 1 s)" in text
    assert "UART jetson_to_stm32" in text and "of 230 B" in text
    assert "last tick 199" in text
    assert "TRUNCATED" not in text


def test_json_output(
    outage: tuple[Path, lockstep.LockstepResult],
    summary: dict[str, Any],
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert cli.main(["inspect", str(outage[0]), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(json.dumps(summary))


def test_short_run_has_no_settled_window(tmp_path: Path) -> None:
    scn = config.load("spiral").with_overrides(("duration_s=1",))
    lockstep.run(scn, None, tmp_path)
    s = inspect(tmp_path / "run.mcap")
    assert s["rms"]["settled"] == {"x": None, "y": None, "z": None, "theta": None}
    assert all(v is not None and v > 0 for v in s["rms"]["whole"].values())
    json.dumps(s, allow_nan=False)  # no NaN in the JSON form
