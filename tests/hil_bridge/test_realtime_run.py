"""A short real-time run: two processes, a pty and the socketcand hub, against lockstep."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import pytest

from hil_bridge import config, outputs, recording
from hil_bridge.modes import lockstep, realtime
from hil_bridge.modes.realtime import RealtimeResult
from tests.hil_bridge.realtime_checks import skip_if_starved

pytestmark = [pytest.mark.realtime, pytest.mark.slow]

DURATION_S = 3.0  # [s] of wall-clock run
TICKS = 150


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    out = tmp_path_factory.mktemp("rt")
    scn = config.load("spiral").with_overrides(
        ["mode=realtime", f"duration_s={DURATION_S}", "output.figures=false"]
    )
    calls: list[tuple[int, int]] = []
    rt = realtime.run(scn, lambda k, n: calls.append((k, n)), out)
    ls = lockstep.run(scn.with_overrides(["mode=lockstep"]))
    yield {"rt": rt, "ls": ls.run.summary.as_dict(), "out": out, "calls": calls, "scn": scn}


def test_summary_is_a_realtime_run_with_the_common_sections(runs: dict[str, Any]) -> None:
    rt: RealtimeResult = runs["rt"]
    s = rt.run.summary.as_dict()
    assert s["mode"] == "realtime"
    assert s["ticks"] == TICKS
    assert all(math.isfinite(v) for v in s["rms"].values())
    assert rt.fatal_violations == []
    assert runs["calls"][-1] == (TICKS, TICKS)
    assert 2.5 < rt.run.wall_s < 30.0  # paced by the wall clock, not as fast as the CPU


def test_firmware_tracks_and_the_error_is_close_to_lockstep(runs: dict[str, Any]) -> None:
    s = runs["rt"].run.summary.as_dict()
    skip_if_starved(s)  # a tick 100 ms late resets the firmware (its watchdog), as on the robot
    assert s["firmware_state"]["tracking_ticks"] >= TICKS // 2
    ls = runs["ls"]
    for axis in ("x", "y", "z", "theta"):
        a, b = s["rms"][axis], ls["rms"][axis]
        assert abs(a - b) <= 0.5 * b + 0.05, (axis, a, b)


def test_jitter_and_compute_are_measured_in_both_processes(runs: dict[str, Any]) -> None:
    rt_t = runs["rt"].run.summary.as_dict()["realtime"]["timing"]
    assert rt_t["firmware_process"] is True
    for side in ("world", "stm32"):
        d = rt_t[side]
        assert d["ticks"] == TICKS
        assert 0 <= d["lateness_p50_us"] <= d["lateness_p99_us"] <= d["lateness_max_us"]
        assert d["missed_periods"] >= 0
        c = d["compute_us"]
        assert 0 < c["p50"] <= c["p99"] <= c["max"]
        assert d["compute_cpu_us"]["p50"] > 0
    assert rt_t["transports"]["uart"] == "pty" and rt_t["transports"]["can"] == "socketcand"


def test_uart_bytes_are_charged_like_lockstep(runs: dict[str, Any]) -> None:
    s = runs["rt"].run.summary.as_dict()
    u = s["timing"]["uart"]
    rt_t = s["realtime"]["timing"]
    for direction in ("jetson_to_stm32", "stm32_to_jetson"):
        d = u[direction]
        assert rt_t["measured"][f"uart_{direction}"]
        assert d["budget_bytes_per_tick"] == 230
        assert 0 < rt_t["uart_mean_bytes_per_tick"][direction] <= d["max_bytes_per_tick"]
        assert d["dropped_bytes"] == 0
    sent = s["links"]["uart_jetson_to_stm32"]["bytes_written"]
    sent_ls = runs["ls"]["links"]["uart_jetson_to_stm32"]["bytes_written"]
    assert abs(sent - sent_ls) <= 0.05 * sent_ls
    assert s["links"]["uart_jetson_to_stm32"]["frames_ok"] > 2 * TICKS * 0.9
    assert s["links"]["uart_jetson_to_stm32"]["errors"] == {}


def test_can_load_and_the_pwm_deadline_check(runs: dict[str, Any]) -> None:
    skip_if_starved(runs["rt"].run.summary.as_dict())  # a starved hub relays in bursts
    t = runs["rt"].run.summary.as_dict()["timing"]
    assert runs["rt"].run.summary.as_dict()["realtime"]["timing"]["measured"]["can"]
    assert 0.0 < t["can"]["mean_load"] <= t["can"]["max_load"] < 1.0
    d = t["deadline"]
    rt_t = runs["rt"].run.summary.as_dict()["realtime"]["timing"]
    # a period the firmware missed is a tick without its PWM frames: the bound follows
    # what this run measured, so a loaded machine loosens it by exactly its misses
    slack = 5 + rt_t["missed_periods"]
    assert d["ticks_checked"] >= TICKS - slack
    assert d["pwm_ticks_received"] >= TICKS - slack
    assert d["pwm_deadline_misses"] <= d["ticks_checked"]
    links = runs["rt"].run.summary.as_dict()["links"]["can"]
    assert links["stm32_rx_frames_ok"] > 2 * TICKS * 0.9  # yaw and depth every tick


def test_recording_and_candump_are_readable(runs: dict[str, Any]) -> None:
    rt: RealtimeResult = runs["rt"]
    out: Path = runs["out"]
    assert [p.name for p in rt.files] == ["run.mcap", "run.tlog", "run.log"]
    info = recording.summarize(out / "run.mcap")
    assert info["topics"]["/tick"]["count"] == TICKS
    assert info["topics"]["/timing/realtime"]["count"] == TICKS
    # one message per tick with frames, as lockstep (a tick whose frames came late has none)
    assert TICKS // 2 < info["topics"]["/can/frames"]["count"] <= TICKS
    ids = {m.arbitration_id for m in can.LogReader(str(out / "run.log"))}
    assert {0x110, 0x120, 0x200, 0x205} <= ids


def test_outputs_write_the_summary_and_print_the_timing(
    runs: dict[str, Any], tmp_path: Path
) -> None:
    rt: RealtimeResult = runs["rt"]
    written = outputs.write_run(rt.run, tmp_path)
    assert (tmp_path / "summary.json") in written
    loaded = json.loads((tmp_path / "summary.json").read_text())
    assert loaded["realtime"]["timing"]["stm32"]["ticks"] == TICKS
    text = outputs.format_timing(rt.run.summary)
    assert "PWM deadline misses" in text


def test_the_firmware_phase_follows_the_measured_world_tick(runs: dict[str, Any]) -> None:
    rt_t = runs["rt"].run.summary.as_dict()["realtime"]["timing"]
    assert rt_t["stm32_phase"] == "auto"
    p95 = rt_t["world_tick_p95_us"]
    assert p95 is not None and p95 > 0
    assert rt_t["stm32_phase_us"] == realtime.choose_phase_us(runs["scn"], p95)
    assert rt_t["stm32_phase_us"] > p95  # the fix of t_k is out before the firmware reads
    changes = rt_t["stm32_phase_changes"]
    if changes:  # none when the measured phase equals the initial one
        assert changes[-1][1] == rt_t["stm32_phase_us"]
        assert changes[0][0] >= 110  # after the world's ticks 10..109 were measured


def test_choose_phase_is_bounded_and_fixed_means_fixed() -> None:
    base = config.load("spiral").with_overrides(["mode=realtime"])
    assert realtime.choose_phase_us(base, 0) == 1000  # never below 1 ms
    assert realtime.choose_phase_us(base, 3071) == 4100  # p99 + 1 ms, up to 100 µs
    assert realtime.choose_phase_us(base, 40_000) == 15_000  # the tick must still fit
    fixed = base.with_overrides(["realtime.stm32_phase=fixed", "link.stm32_phase_us=2500"])
    assert realtime.choose_phase_us(fixed, 9000) == 2500
