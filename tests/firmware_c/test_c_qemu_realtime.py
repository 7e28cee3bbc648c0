"""``firmware = "qemu"`` in the real-time mode: the STM32F405 image under QEMU in the loop.

A 15 s real-time spiral with the image under ``qemu-system-arm -M netduinoplus2`` (USART1
on the Jetson UART's pty, the CAN port as SLCAN on a second USART bridged to the hub by
python-can's ``slcan`` interface) against the same spiral with ``firmware = "fixed"`` in
lockstep (the deterministic reference; ``benchmarks/bench_realtime.py --compare fixed``
compares against ``fixed`` in real time): the image tracks, its settled errors are within
2× of the fixed firmware's, its ticks are paced by its own SysTick on real time. The
configuration refuses ``qemu`` outside the real-time mode, and a machine without QEMU gets
one line naming the package.

The image's run takes the suite's lock exclusively (tests/conftest.py): the other worker's
tests wait, so the criteria are measured on the machine the suite leaves free, and they
skip, with the figures, when the host's other work was not small (see :data:`OTHER_CPUS`).
"""

from __future__ import annotations

import math
import os
import subprocess
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import pytest

from hil_bridge import config
from hil_bridge.cli import main
from hil_bridge.errors import ScenarioError
from hil_bridge.modes import lockstep, realtime
from hil_bridge.ports import qemu
from tests.firmware_c.test_c_stm32 import SOFT_FLOAT

DURATION_S = 15.0  # [s] of wall-clock run each
SETTLE_S = 5.0  # [s] the settled window's start
TICKS = 750
RMS_RATIO = 2.0  # the image's settled RMS against the fixed firmware's, at most
RMS_FLOOR = {"x": 0.005, "y": 0.005, "z": 0.001, "theta": 0.005}  # [m, rad] below: noise
# [CPUs] the host's other work beside a run (summary realtime.timing.host), at most: an idle
# machine measured 0.06, one CPU-bound process beside the run 1.03; on two CPUs QEMU, the
# world and the relays need most of one each at their tick's start
OTHER_CPUS = 0.25
# the two runs go to one worker (pytest --dist loadgroup), which runs them once
pytestmark = pytest.mark.xdist_group("qemu-realtime")


def _scn(firmware: str, mode: str = "realtime") -> config.Config:
    return config.load("spiral").with_overrides(
        [
            f"mode={mode}",
            f"firmware={firmware}",
            f"duration_s={DURATION_S}",
            f"settle_s={SETTLE_S}",
            "output.figures=false",
        ]
    )


@pytest.fixture(scope="module")
def runs(
    qemu_binary: str, suite_alone: Callable[[], AbstractContextManager[None]]
) -> Iterator[dict[str, Any]]:
    """The image's real-time run, with no other test of the suite running, and the fixed
    firmware's lockstep run of the same spiral.

    The criteria hold on an idle machine: when the host's other work beside either run was
    more than :data:`OTHER_CPUS`, or the world process itself missed periods, the machine
    was busy and the tests skip saying so. A stale input tick of the image's is not a
    reason to skip: the image bridges it (the LESO's prediction and gap gains), and the
    criteria are its tracking and its pacing.
    """
    f = lockstep.run(_scn("fixed", "lockstep")).run.summary.as_dict()
    with suite_alone():
        q = realtime.run(_scn("qemu")).run.summary.as_dict()
    host = q["realtime"]["timing"]["host"]
    if host is None:
        pytest.skip(
            "real-time QEMU criteria skipped: the machine gives no CPU accounting "
            "(/proc/stat), so a busy host cannot be told from a slow image (the platform: "
            "no issue removes this skip)"
        )
    other, world_missed = host["other_cpus"], q["realtime"]["timing"]["world"]["missed_periods"]
    if other > OTHER_CPUS or world_missed:
        pytest.skip(
            "real-time QEMU criteria skipped: the machine was busy (the host's other work "
            f"beside the run {other} CPUs of {os.cpu_count()}, at most {OTHER_CPUS} "
            f"allowed; the world's missed periods {world_missed}): the machine's load: "
            "no issue removes this skip"
        )
    yield {"qemu": q, "fixed": f}


@pytest.mark.realtime
@pytest.mark.slow
def test_the_image_tracks_within_twice_the_fixed_firmwares_settled_error(
    runs: dict[str, Any],
) -> None:
    q, f = runs["qemu"], runs["fixed"]
    assert q["firmware"] == "qemu" and q["ticks"] == TICKS
    st = q["firmware_state"]
    assert st["final"] == "TRACKING" and st["failsafe_entries"] == 0
    assert st["tracking_ticks"] >= TICKS - 2 * 50  # TRACKING from its first seconds on
    for axis, floor in RMS_FLOOR.items():
        a, b = q["rms_settled"][axis], f["rms_settled"][axis]
        assert math.isfinite(a) and a <= max(RMS_RATIO * b, floor), (axis, a, b)


@pytest.mark.realtime
@pytest.mark.slow
def test_the_image_is_paced_by_its_systick_and_reports_each_tick(runs: dict[str, Any]) -> None:
    rt = runs["qemu"]["realtime"]["timing"]
    d = rt["stm32"]
    assert d["ticks"] == TICKS
    # its ticks start at its SysTick's wraps: within a period of them, every one
    assert d["missed_periods"] == 0 and 0 <= d["lateness_p50_us"] < 20_000
    # SysTick counts of the app's tick: the emulated core's time, well inside a period
    assert 0 < d["compute_us"]["p50"] < 20_000
    links = runs["qemu"]["links"]
    assert links["can"]["stm32_rx_frames_ok"] > TICKS  # the sensor frames came over SLCAN
    assert links["uart_jetson_to_stm32"]["frames_ok"] > TICKS  # MAVLink over USART1
    assert runs["qemu"]["tau"]["u"]["peak_abs"] > 0  # the law's τ came back per tick


def test_qemu_is_refused_outside_the_realtime_mode() -> None:
    with pytest.raises(ScenarioError, match=r"firmware.*use mode = 'realtime'"):
        config.load("spiral").with_overrides(["firmware=qemu"])


def test_a_machine_without_qemu_gets_one_line_and_exit_2(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    monkeypatch.setenv("PATH", "/nonexistent")
    assert qemu.tool_problem() is not None and "qemu-system-arm" in str(qemu.tool_problem())
    code = main(
        [
            *("run", "spiral", "--set", "mode=realtime", "--set", "firmware=qemu", "--quiet"),
            *("--set", "duration_s=1", "--set", "output.figures=false", "--out", str(tmp_path)),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "qemu-system-arm" in err[0], err


def test_bench_lines_are_read_and_bad_ones_counted() -> None:
    log = qemu.BenchLog()
    for line in (
        "B 1 spiral",
        "K 3 1 85 40000 5000 -1 2000 1000 117 0",
        "O 3 8388608 -8388608 268435456 8388608 -8388608 268435456",
        "D 60000 7 1 2",
        "K 3 x",
        "E 1 2 M 3 C 4",
    ):
        qemu.parse_bench_line(log, line)
    assert log.booted == "spiral" and log.can_open
    assert len(log.ticks) == 1 and log.ticks[0].ages_us == (5000, None, 2000, 1000)
    assert log.outputs[3][0] == 1 << 23
    assert log.detections == [(60000, 7, 1, 2)]
    assert log.end == [1, 2, 3, 4] and log.bad_lines == 1


def test_the_board_hal_and_tick_loop_use_no_floating_point(qemu_binary: str) -> None:
    """rt_main.o (the board HAL, the SLCAN codec, the bench line, the tick loop): no VFP
    instruction and no soft-float call, as the control path's objects (test_c_stm32)."""
    elf = qemu.build_image(_scn("qemu"))
    obj = elf.parent / "rt_main.o"
    dis = subprocess.run(
        ["arm-none-eabi-objdump", "-d", str(obj)], capture_output=True, text=True, check=True
    ).stdout
    vfp = [ln for ln in dis.splitlines() if len(f := ln.split("\t")) >= 3 and f[2][:1] == "v"]
    assert vfp == [], f"rt_main.o: VFP instructions {vfp[:3]}"
    undef = subprocess.run(
        ["arm-none-eabi-nm", "-u", str(obj)], capture_output=True, text=True, check=True
    ).stdout.split()
    assert "tasr_app_tick" in undef  # the object is the tick loop's
    assert [s for s in undef if SOFT_FLOAT.match(s)] == [], "rt_main.o: soft-float calls"
