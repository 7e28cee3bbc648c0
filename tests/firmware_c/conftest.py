"""Fixtures of the C firmware tests: the native library, the cross toolchain, QEMU.

Each fixture skips its tests with one line saying what is missing and how to get it, so
the suite runs everywhere and the C and QEMU paths run wherever the tools are present.
These skips are the machine's: no issue removes them; `.ci/run` installs
the tools, so CI runs every C and QEMU test.
"""

from __future__ import annotations

import ctypes
import shutil

import pytest

from firmware_py.stm32 import c_law

ARM_GCC = "arm-none-eabi-gcc"
QEMU = "qemu-system-arm"
APT_HINT = (
    "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm; "
    "the machine's tools: no issue removes this skip, .ci/run installs them"
)


@pytest.fixture(scope="session")
def clib() -> ctypes.CDLL:
    """The native build of firmware_c/ (built on first use)."""
    problem = c_law.toolchain_problem()
    if problem is not None:
        pytest.skip(
            f"C firmware tests skipped: {problem} (the machine's tools: no issue removes this skip)"
        )
    return c_law.load_library()


@pytest.fixture(scope="session")
def arm_toolchain() -> str:
    """The cross compiler's prefix, or a skip saying it is missing."""
    if shutil.which(ARM_GCC) is None:
        pytest.skip(f"STM32 cross-build tests skipped: {ARM_GCC} not found ({APT_HINT})")
    if c_law.toolchain_problem() is not None:
        pytest.skip(
            f"STM32 cross-build tests skipped: {c_law.toolchain_problem()} "
            "(the machine's tools: no issue removes this skip)"
        )
    return "arm-none-eabi-"


@pytest.fixture(scope="session")
def qemu_binary(arm_toolchain: str) -> str:
    """qemu-system-arm, or a skip saying it is missing."""
    path = shutil.which(QEMU)
    if path is None:
        pytest.skip(f"QEMU tests skipped: {QEMU} not found ({APT_HINT})")
    return path
