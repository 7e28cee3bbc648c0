"""The STM32F405 images: cross build, flash and RAM against the part, no float, QEMU boot.

The golden-vector image holds the vectors of the whole 100 s spiral (5000 ticks); under
``qemu-system-arm -M netduinoplus2`` it runs them paced by SysTick at 50 Hz and reports over
USART1 the checksums of every output, which must equal the Python firmware's, and the
SysTick counts each tick took (QEMU's -icount makes them a count of instructions). The app
image holds a recording's first 750 ticks of HAL traffic and runs the whole firmware app
on them: the checksum of everything it writes must equal the recording's outputs.
"""

from __future__ import annotations

import importlib.util
import re
import subprocess
from pathlib import Path
from typing import Any

import pytest

from firmware_py.stm32 import c_law
from firmware_py.stm32.vectors import load_vectors
from hil_bridge.cli import main

pytestmark = pytest.mark.slow  # cross builds and QEMU boots

FLASH_BYTES = 1024 * 1024  # STM32F405xG
SRAM_BYTES = 128 * 1024
QEMU_TIMEOUT_S = 120  # [s] the 5000 ticks take ~3 s of wall time
ICOUNT_SHIFT = 3  # each instruction is 2^3 ns of QEMU's virtual time
SYSCLK_HZ = 168e6  # [Hz] SysTick's count rate
TICK_BUDGET_CYCLES = 168e6 * 0.02  # [cycles] one 20 ms control period at 168 MHz
SOFT_FLOAT = re.compile(r"__aeabi_(?!(u?l?div(mod)?|u?idiv(mod)?|ll?s[lr]|lasr|lmul|u?lcmp|mem))")
INTEGER_PATH = ("qmath", "cmsis_dsp", "leso", "td", "control", "allocation", "pwm", "chain")


@pytest.fixture(scope="module")
def image(arm_toolchain: str, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    """(vectors, build directory, make's output) of the image with the 100 s spiral."""
    vectors = tmp_path_factory.mktemp("stm32-vectors")
    assert main(["vectors", "spiral", "--out", str(vectors), "--no-check"]) == 0
    out = tmp_path_factory.mktemp("stm32-build")
    log = c_law.run_make("stm32", VECTORS=str(vectors), STM32_OUT=str(out))
    return vectors, out, log


def _kib(text: str, what: str) -> float:
    m = re.search(rf"{what}\s+([\d.]+) KiB", text)
    assert m is not None, text
    return float(m.group(1)) * 1024


def test_image_fits_the_part(image: tuple[Path, Path, str]) -> None:
    _, out, log = image
    flash, ram = _kib(log, "flash"), _kib(log, "RAM")
    assert (out / "tasr_fw.elf").is_file()
    assert 0 < flash < FLASH_BYTES and 0 < ram < SRAM_BYTES
    firmware = float(re.search(r"firmware ([\d.]+) KiB", log).group(1))  # type: ignore[union-attr]
    assert firmware < 64  # [KiB] law, allocation, PWM, tables, board: well inside 1 MB


def test_control_path_objects_use_no_floating_point(image: tuple[Path, Path, str]) -> None:
    _, out, _ = image
    prefix = "arm-none-eabi-"
    for name in INTEGER_PATH:
        obj = str(out / f"{name}.o")
        dis = subprocess.run(
            [f"{prefix}objdump", "-d", obj], capture_output=True, text=True, check=True
        ).stdout
        vfp = [ln for ln in dis.splitlines() if len(f := ln.split("\t")) >= 3 and f[2][:1] == "v"]
        assert vfp == [], f"{name}.o: VFP instructions {vfp[:3]}"
        undef = subprocess.run(
            [f"{prefix}nm", "-u", obj], capture_output=True, text=True, check=True
        ).stdout.split()
        assert [s for s in undef if SOFT_FLOAT.match(s)] == [], f"{name}.o: soft-float calls"


def test_the_soft_float_pattern_catches_float_helpers() -> None:
    assert SOFT_FLOAT.match("__aeabi_fmul") and SOFT_FLOAT.match("__aeabi_d2iz")
    assert SOFT_FLOAT.match("__aeabi_i2f") and SOFT_FLOAT.match("__aeabi_dcmplt")
    assert not SOFT_FLOAT.match("__aeabi_ldivmod") and not SOFT_FLOAT.match("__aeabi_uldivmod")
    assert not SOFT_FLOAT.match("__aeabi_memcpy4") and not SOFT_FLOAT.match("__aeabi_idiv")


def _report(line: str) -> dict[str, int]:
    return {k: int(v, 0) for k, v in re.findall(r"(\w+)=(0x[0-9a-f]+|\d+)", line)}


def test_qemu_runs_the_vectors_bit_exact(image: tuple[Path, Path, str], qemu_binary: str) -> None:
    vectors, out, _ = image
    cmd = [
        qemu_binary, "-M", "netduinoplus2", "-nographic", "-monitor", "none",
        "-serial", "stdio", "-semihosting-config", "enable=on,target=native",
        "-icount", f"shift={ICOUNT_SHIFT},sleep=off", "-kernel", str(out / "tasr_fw.elf"),
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=QEMU_TIMEOUT_S, check=False)
    lines = proc.stdout.splitlines()
    assert proc.returncode == 0 and "done" in lines, proc.stdout + proc.stderr
    result = _report(next(ln for ln in lines if ln.startswith("result")))
    cycles = _report(next(ln for ln in lines if ln.startswith("cycles")))
    gv = load_vectors(vectors)
    law, pwm = c_law.target_checksums(gv)
    assert result["ticks"] == len(gv.rows) == 5000
    assert (result["law_fnv"], result["pwm_fnv"]) == (law, pwm)
    assert result["systick_interrupts"] == 5000  # one SysTick per tick: 50 Hz
    assert cycles["reload"] == SYSCLK_HZ / 50 - 1
    # instructions per tick = SysTick counts / (counts per instruction under -icount)
    per_insn = SYSCLK_HZ * 2**ICOUNT_SHIFT * 1e-9
    worst = (cycles["law_max"] + cycles["actuators_max"]) / per_insn
    assert 1000 < cycles["law_mean"] / per_insn < worst < 0.05 * TICK_BUDGET_CYCLES


def test_the_app_cross_compiles_for_the_part(
    arm_toolchain: str, tmp_path_factory: pytest.TempPathFactory
) -> None:
    # the app (state machine, links, health) for the Cortex-M4, every warning an error
    log = c_law.run_make("stm32-app", STM32_OUT=str(tmp_path_factory.mktemp("stm32-app")))
    rows = re.findall(r"^\s*(\d+)\s+\d+\s+\d+\s+\d+\s+\w+\s+\S+/(\w+)\.o$", log, re.M)
    sizes = {name: text for text, name in rows}
    assert set(sizes) == {"app", "health", "signing_time", "mavlink_link", "can_link"}, log
    text = sum(int(v) for v in sizes.values())
    assert 0 < text < 64 * 1024  # [B] its code: well inside the part's 1 MiB of flash


APP_IMAGE_TICKS = 750  # [ticks] 15 s of the spiral: arming, the start-up transient, tracking


def _tool(name: str) -> Any:
    """A build script of firmware_c/tools/ as a module (they are not a package)."""
    path = c_law.SOURCE_DIR / "tools" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("actuators", ["ideal", "full"])
def test_the_app_image_gives_the_recorded_outputs_under_qemu(
    qemu_binary: str, tmp_path: Path, actuators: str
) -> None:
    # the whole app, cross-built (newlib's libm, soft-float doubles), on a replay HAL: the
    # checksum of every pulse, CAN frame and UART byte it writes equals the recording's
    rec = tmp_path / "run"
    argv = ["run", "spiral", "--quiet", "--out", str(rec), "--set", "output.figures=false"]
    argv += ["--set", f"actuators={actuators}", "--set", f"duration_s={APP_IMAGE_TICKS // 50}"]
    assert main(argv) == 0
    out = tmp_path / "stm32"
    log = c_law.run_make(
        "stm32-app-image", REPLAY=str(rec / "run.mcap"), REPLAY_TICKS=str(APP_IMAGE_TICKS),
        STM32_OUT=str(out),
    )  # fmt: skip
    assert 0 < _kib(log, "flash") < FLASH_BYTES and 0 < _kib(log, "RAM") < SRAM_BYTES
    qemu = subprocess.run(
        [qemu_binary, "-M", "netduinoplus2", "-nographic", "-monitor", "none", "-serial",
         "stdio", "-semihosting-config", "enable=on,target=native",
         "-icount", f"shift={ICOUNT_SHIFT},sleep=off", "-kernel",
         str(out / "app-image" / "tasr_app.elf")],
        capture_output=True, text=True, timeout=QEMU_TIMEOUT_S, check=True,
    ).stdout  # fmt: skip
    got = dict(re.findall(r"(\w+)=(0x[0-9a-f]+|\d+)", qemu))
    gen_app_replay = _tool("gen_app_replay")
    _, _, ticks = gen_app_replay.read_ticks(rec / "run.mcap", APP_IMAGE_TICKS)
    assert int(got["ticks"]) == len(ticks) == APP_IMAGE_TICKS
    assert int(got["app_fnv"], 16) == gen_app_replay.expected_checksum(ticks), qemu
    assert int(got["state"]) == 2  # TRACKING at the end
    worst = int(got["cycles_max"]) / (SYSCLK_HZ * 2**ICOUNT_SHIFT * 1e-9)  # instructions
    assert worst * 1.6 < 0.1 * TICK_BUDGET_CYCLES  # the whole app: < 10 % of the tick
