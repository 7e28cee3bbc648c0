"""``tasr-fil replay``: a fresh recording replays identical; a changed firmware diverges
where its outputs first change."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest

from hil_bridge import assembly, cli, config
from hil_bridge.commands.inspect_scan import RecordingScan, scenario_from_metadata
from hil_bridge.commands.replay import replay
from hil_bridge.modes import lockstep
from hil_bridge.recording import Recorder, channels, read_messages

SCHEMAS = {topic: channels.schema_of(topic) for topic in ("/tick", "/timing", "/stm32/io")}


def record(out: Path, *overrides: str) -> Path:
    scn = config.load("spiral").with_overrides(("duration_s=3", *overrides))
    out.mkdir(parents=True, exist_ok=True)
    lockstep.run(scn, None, out)
    return out / "run.mcap"


@pytest.fixture(scope="module", params=["float", "fixed"])
def recording(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record(tmp_path_factory.mktemp(f"replay-{request.param}"), f"firmware={request.param}")


def first_tracking_tick(path: Path) -> int:
    states = [m["state"] for _, _, m in read_messages(path, ["/tick"])]
    return states.index("TRACKING")


def test_fresh_recording_replays_identical(recording: Path) -> None:
    res = replay(recording)
    ticks = sum(1 for _ in read_messages(recording, ["/stm32/io"]))
    assert res.identical and res.first is None and res.differing_ticks == 0
    assert res.ticks == ticks == 150
    assert not res.truncated


def test_cli_identical_exit_0(recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["replay", str(recording)]) == 0
    assert capsys.readouterr().out.strip() == "150 ticks replayed, identical"


def test_unrelated_override_still_identical(recording: Path) -> None:
    # output settings do not reach the firmware: a --set by itself does not make a mismatch
    assert replay(recording, ["output.figures=false", "output.timeseries=csv"]).identical


def test_changed_gain_diverges_at_first_tracking_tick(
    recording: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    original = assembly.make_controller_params

    def stiffer_yaw(scn: Any) -> Any:
        p = original(scn)
        return dataclasses.replace(p, gains=dataclasses.replace(p.gains, k7=1.2 * p.gains.k7))

    monkeypatch.setattr(assembly, "make_controller_params", stiffer_yaw)
    res = replay(recording)
    k = first_tracking_tick(recording)
    assert not res.identical and res.first is not None
    assert res.first.index == k > 0  # nothing differs before the control law runs
    assert res.first.recorded_state == res.first.replayed_state == "TRACKING"
    phase_us = config.load("spiral").link.stm32_phase_us
    assert res.first.t_us == k * 20_000 + phase_us  # the firmware tick, its phase after t_k
    assert any("TAU_ACHIEVED" in d for d in res.first.differences)
    assert res.differing_ticks > res.ticks // 2


def test_other_controller_diverges(recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    k = first_tracking_tick(recording)
    res = replay(recording, ["controller=bsc"])
    assert res.first is not None
    # TD and LESO start on the measured state, so the first TRACKING tick of TDs-LESO-BSC
    # can equal BSC's; by the next one they differ
    assert k <= res.first.index <= k + 1
    assert cli.main(["replay", str(recording), "--set", "controller=bsc"]) == 1
    out = capsys.readouterr().out
    assert f"first at tick {res.first.index} " in out
    assert "with controller=bsc" in out


def test_firmware_swap_diverges(recording: Path) -> None:
    """Float golden model vs fixed-point law: the same inputs, other output bits."""
    current = scenario_from_metadata(RecordingScan(recording).metadata()).firmware
    other = "fixed" if current == "float" else "float"
    res = replay(recording, [f"firmware={other}"])
    assert res.first is not None and res.first.index >= first_tracking_tick(recording)
    assert res.differing_ticks > 0


def test_tampered_recording_is_caught_at_its_tick(recording: Path, tmp_path: Path) -> None:
    """A recording whose tick 40 claims other UART bytes: replay names that tick."""
    tampered = tmp_path / "tampered.mcap"
    metadata = RecordingScan(recording).metadata()
    n = 0
    with Recorder(tampered, metadata=metadata) as rec:
        for topic, schema in SCHEMAS.items():
            rec.channel(topic, schema)
        for topic, t_ns, msg in read_messages(recording, SCHEMAS):
            written = msg
            if topic == "/stm32/io":
                if n == 40:
                    out = bytearray.fromhex(msg["uart_out"] or "00")
                    out[-1] ^= 0x01
                    written = {**msg, "uart_out": out.hex()}
                n += 1
            rec.write(topic, t_ns, written)
    res = replay(tampered)
    assert res.first is not None and res.first.index == 40
    assert res.differing_ticks == 1  # the firmware itself never changed
    assert res.first.differences[0].startswith("UART:")


def test_recording_without_io_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "no_io.mcap"
    with Recorder(path, metadata={"scenario": {"json": "{}", "source": "test"}}) as rec:
        rec.channel("/tick", channels.schema_of("/tick"))
    assert cli.main(["replay", str(path)]) == 2
    assert "no /stm32/io ticks" in capsys.readouterr().err


def test_recording_without_scenario_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "no_scenario.mcap"
    with Recorder(path) as rec:
        rec.channel("/stm32/io", channels.schema_of("/stm32/io"))
    assert cli.main(["replay", str(path)]) == 2
    assert "no 'scenario' metadata" in capsys.readouterr().err


def test_unknown_override_is_refused(recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["replay", str(recording), "--set", "controler=bsc"]) == 2
    assert "controller" in capsys.readouterr().err  # the close match is suggested
