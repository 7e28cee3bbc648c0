"""No float in the C control path, as tests/firmware/test_fixed_nofloat.py checks the Python.

Three checks: the sources of the control path (and the headers they use) hold no
floating-point type, literal or libm; the host compiler builds them with no floating-point
register at all (``-mgeneral-regs-only``: a float there is a compile error); the cross
build's objects are checked in test_c_stm32.py (no VFP instruction, no soft-float call).
"""

from __future__ import annotations

import ctypes
import platform
import re
from pathlib import Path

import pytest

from firmware_py.stm32 import c_law

LAW_SOURCES = ("qmath", "cmsis_dsp", "leso", "td", "control", "allocation", "pwm", "chain")
LAW_HEADERS = ("qformats", "qmath", "leso", "td", "control", "allocation", "pwm", "chain")
FORBIDDEN = [
    (re.compile(r"\b(float|double|long\s+double|_Complex)\b"), "floating-point type"),
    (
        re.compile(r"(?<![\w.])\d+\.\d*([eE][+-]?\d+)?[fFlL]?\b|\b\d+[eE][+-]?\d+[fF]?\b"),
        "floating-point literal",
    ),
    (re.compile(r"#\s*include\s*<(math|tgmath|float|fenv|complex)\.h>"), "floating-point header"),
    (re.compile(r"\b(lround|round|floor|ceil|sqrt|sin|cos|tanh|atan2?|fabs|ldexp)f?\s*\("), "libm"),
]
COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
STRING = re.compile(r'"(\\.|[^"\\])*"')


def _code(path: Path) -> str:
    return STRING.sub('""', COMMENT.sub(" ", path.read_text(encoding="utf-8")))


def _problems(name: str, text: str) -> list[str]:
    out = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        for pattern, what in FORBIDDEN:
            if pattern.search(line):
                out.append(f"{name}:{lineno}: {what}: {line.strip()}")
    return out


def test_control_path_sources_hold_no_float() -> None:
    root = c_law.SOURCE_DIR
    files = [root / "src" / f"{n}.c" for n in LAW_SOURCES]
    files += [root / "include" / "tasr" / f"{n}.h" for n in LAW_HEADERS]
    problems = [p for f in files for p in _problems(f.name, _code(f))]
    assert problems == []


def test_the_source_check_catches_a_float() -> None:
    text = _code_of("int32_t y = (int32_t)(x * 0.5); /* 2.5 in a comment is fine */")
    assert [p.split(": ")[1] for p in _problems("t.c", text)] == ["floating-point literal"]
    assert _problems("t.c", "double z;") and _problems("t.c", "#include <math.h>")
    assert _problems("t.c", "y = lroundf(x);") and not _problems("t.c", "q_sin_cos_rad(a, f)")
    assert not _problems("t.c", "x = 1u << 23; y = 0x1921FB5; z = INT32_C(5);")


def _code_of(src: str) -> str:
    return STRING.sub('""', COMMENT.sub(" ", src))


@pytest.mark.skipif(
    platform.machine() not in ("x86_64", "AMD64", "aarch64", "arm64"),
    reason="-mgeneral-regs-only is a gcc option of x86-64 and AArch64 hosts (the host: no issue "
    "removes this skip; the STM32 build's own no-float check, test_c_stm32, runs everywhere)",
)
def test_control_path_compiles_without_floating_point_registers(clib: ctypes.CDLL) -> None:
    out = c_law.run_make("nofloat")
    assert "compile without floating-point registers" in out
