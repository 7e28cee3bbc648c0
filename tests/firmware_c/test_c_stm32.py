"""The STM32F405 image: cross build, flash and RAM against the part, no float, QEMU boot.

The image holds the golden vectors of the whole 100 s spiral (5000 ticks); under
``qemu-system-arm -M netduinoplus2`` it runs them paced by SysTick at 50 Hz and reports over
USART1 the checksums of every output, which must equal the Python firmware's, and the
SysTick counts each tick took (QEMU's -icount makes them a count of instructions).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from firmware_py.stm32 import c_law
from firmware_py.stm32.vectors import load_vectors
from hil_bridge.cli import main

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
