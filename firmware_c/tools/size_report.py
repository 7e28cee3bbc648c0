"""Print the STM32 image's flash and RAM use against the STM32F405's.

Build step of ``make stm32`` and ``make stm32-app-image``: reads the sections of the ELF
(``arm-none-eabi-size -A``) and the size of the data compiled in (``arm-none-eabi-nm``: the
golden-vector input table, or the app image's recorded HAL traffic), and prints one line
for flash and one for RAM:

    flash  372.1 KiB of 1024 KiB (36.3 %): firmware 31.2 KiB, golden-vector table 340.9 KiB
    RAM    ...

Usage: ``python size_report.py FILE.elf [TOOL_PREFIX]``
"""

from __future__ import annotations

import subprocess
import sys

FLASH_KIB = 1024  # [KiB] STM32F405xG flash
SRAM_KIB = 128  # [KiB] SRAM1 + SRAM2
CCM_KIB = 64  # [KiB] core-coupled memory
TABLE_SYMBOL = "target_inputs"  # the compiled-in golden-vector inputs
# the app image's recorded ticks (tools/gen_app_replay.py)
REPLAY_SYMBOLS = (
    "replay_t_us", "replay_uart_at", "replay_uart", "replay_can_at", "replay_can",
    "replay_accept_at", "replay_accept",
)  # fmt: skip
STACK_SYMBOL = "_stack_size"  # the linker script's stack reserve


def sections(elf: str, prefix: str) -> dict[str, int]:
    """Section name → size [B]."""
    out = subprocess.run(
        [f"{prefix}size", "-A", elf], capture_output=True, text=True, check=True
    ).stdout
    sizes = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = int(parts[1])
    return sizes


def symbol_size(elf: str, prefix: str, name: str) -> int:
    """The size [B] of one symbol (0 if absent)."""
    out = subprocess.run(
        [f"{prefix}nm", "-S", elf], capture_output=True, text=True, check=True
    ).stdout
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[3] == name:
            return int(parts[1], 16)
        if len(parts) == 3 and parts[2] == name:  # an absolute symbol: its value
            return int(parts[0], 16)
    return 0


def report(elf: str, prefix: str) -> str:
    """The two lines."""
    s = sections(elf, prefix)
    flash = sum(s.get(n, 0) for n in (".isr_vector", ".text", ".ARM.exidx", ".data"))
    table = symbol_size(elf, prefix, TABLE_SYMBOL)
    label = "golden-vector table"
    if table == 0:
        table = sum(symbol_size(elf, prefix, n) for n in REPLAY_SYMBOLS)
        label = "recorded I/O" if table else label
    stack = symbol_size(elf, prefix, STACK_SYMBOL)
    sram = s.get(".data", 0) + s.get(".bss", 0)
    ccm = s.get(".ccm", 0)
    kib = 1024.0
    flash_pct = 100 * flash / kib / FLASH_KIB
    sram_pct = 100 * sram / kib / SRAM_KIB
    return "\n".join(
        [
            f"flash  {flash / kib:.1f} KiB of {FLASH_KIB} KiB ({flash_pct:.1f} %):"
            f" firmware {(flash - table) / kib:.1f} KiB, {label} {table / kib:.1f} KiB",
            f"RAM    {sram / kib:.2f} KiB of {SRAM_KIB} KiB SRAM ({sram_pct:.1f} %)"
            f" + {stack / kib:.0f} KiB stack reserve; {ccm} B of {CCM_KIB} KiB CCM",
        ]
    )


def main(argv: list[str]) -> int:
    """Print the report of ``argv[1]``."""
    if len(argv) not in (2, 3):
        print("usage: size_report.py FILE.elf [TOOL_PREFIX]", file=sys.stderr)
        return 2
    print(report(argv[1], argv[2] if len(argv) == 3 else "arm-none-eabi-"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
