"""Cost of the C firmware's law: native in the loop, and instructions per tick under QEMU.

Run from the repository root: ``python benchmarks/bench_c_law.py [--repeat R] [--no-qemu]``.

1. µs per tick over the golden vectors of the 100 s spiral (5000 ticks): the Python
   integer core (``vectors.replay``) against the native C law through ctypes
   (``c_law.replay_vectors``), best of R runs; both compare every output, so the figures
   include the comparison.
2. The closed loop ``tasr-fil run spiral --set mode=inprocess`` with firmware = fixed and
   firmware = c (plant included): wall time and real-time factor.
   The whole app: the lockstep spiral (the main job, its recording kept), and that
   recording's 5000 ticks replayed through the Python app and through the C app (the
   firmware's share alone: the replay feeds recorded I/O, no plant, no links).
3. Where arm-none-eabi-gcc and qemu-system-arm are present: the STM32F405 image built with
   those vectors, its flash and RAM use, and under ``qemu-system-arm -M netduinoplus2
   -icount shift=3`` the instructions per tick (SysTick counts at 168 MHz / 1.344) of the
   law and of the allocation + PWM, with the cycle estimate against the 20 ms budget.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from firmware_py.stm32 import c_law
from firmware_py.stm32.vectors import load_vectors, replay
from hil_bridge import config
from hil_bridge.cli import main
from hil_bridge.commands.replay import ReplayResult
from hil_bridge.commands.replay import replay as replay_run
from hil_bridge.modes import inprocess

SYSCLK_HZ = 168e6  # [Hz]
TICK_S = 0.02  # [s]
ICOUNT_SHIFT = 3  # 2^3 ns of QEMU virtual time per instruction
CPI_RANGE = (1.2, 1.6)  # [cycles/instruction] Cortex-M4 integer code from flash with ART


def best(fn: object, repeat: int) -> float:
    """Best wall time [s] of ``repeat`` calls of ``fn``."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        times.append(time.perf_counter() - t0)
    return min(times)


def main_(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-qemu", action="store_true")
    args = ap.parse_args(argv)
    problem = c_law.toolchain_problem()
    if problem is not None:
        print(f"skipped: {problem}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        vec = Path(tmp) / "vectors"
        assert main(["vectors", "spiral", "--out", str(vec), "--no-check"]) == 0
        gv = load_vectors(vec)
        n = len(gv.rows)
        c_law.load_library()
        t_py = best(lambda: replay(gv), args.repeat)
        t_c = best(lambda: c_law.replay_vectors(gv), args.repeat)
        print(f"\n1. golden vectors, {n} ticks (tick + comparison of every output)")
        print(f"   Python integer core  {1e6 * t_py / n:7.1f} µs/tick")
        print(f"   C law via ctypes     {1e6 * t_c / n:7.1f} µs/tick  ({t_py / t_c:.0f}× faster)")

        print("\n2. in-process spiral, 100 s, plant included")
        for fw in ("fixed", "c"):
            scn = config.load("spiral").with_overrides(
                [f"firmware={fw}", "mode=inprocess", "output.figures=false"]
            )
            wall = best(lambda scn=scn: inprocess.run(scn), args.repeat)
            duration = scn.duration_s or 0.0
            print(f"   firmware={fw:<6} {wall:5.2f} s  ({duration / wall:4.0f}× real time)")

        print("\n2b. the whole app: lockstep spiral, 100 s, and its recording replayed")
        rec = Path(tmp) / "main-job"
        for fw in ("fixed", "c"):
            argv = ["run", "spiral", "--quiet", "--out", str(rec / fw), "--set", f"firmware={fw}"]
            with contextlib.redirect_stdout(io.StringIO()):  # the run's own report
                wall = best(lambda argv=argv: main([*argv, "--set", "output.figures=false"]), 1)
            print(f"   lockstep firmware={fw:<6} {wall:5.2f} s")
        mcap = rec / "fixed" / "run.mcap"
        for fw in ("fixed", "c"):
            t0 = time.perf_counter()
            res: ReplayResult = replay_run(mcap, [f"firmware={fw}"])
            wall = time.perf_counter() - t0
            ok = "identical" if res.identical else "DIFFER"
            per_tick = 1e6 * wall / res.ticks
            print(f"   replay   firmware={fw:<6} {wall:5.2f} s  {per_tick:6.0f} µs/tick  {ok}")

        if args.no_qemu or not (
            shutil.which("arm-none-eabi-gcc") and shutil.which("qemu-system-arm")
        ):
            print("\n3. STM32 image: skipped (arm-none-eabi-gcc or qemu-system-arm missing)")
            return 0
        out = Path(tmp) / "stm32"
        log = c_law.run_make("stm32", VECTORS=str(vec), STM32_OUT=str(out))
        print("\n3. STM32F405 image with these vectors")
        for line in log.splitlines():
            if line.startswith(("flash", "RAM")):
                print("   " + line)
        qemu = subprocess.run(
            ["qemu-system-arm", "-M", "netduinoplus2", "-nographic", "-monitor", "none",
             "-serial", "stdio", "-semihosting-config", "enable=on,target=native",
             "-icount", f"shift={ICOUNT_SHIFT},sleep=off", "-kernel", str(out / "tasr_fw.elf")],
            capture_output=True, text=True, timeout=300, check=True,
        ).stdout  # fmt: skip
        result = dict(re.findall(r"(\w+)=(0x[0-9a-f]+|\d+)", qemu))
        law, pwm = c_law.target_checksums(gv)
        same = (int(result["law_fnv"], 16), int(result["pwm_fnv"], 16)) == (law, pwm)
        print(f"   checksums against the Python firmware: {'identical' if same else 'DIFFER'}")
        per_insn = SYSCLK_HZ * 2**ICOUNT_SHIFT * 1e-9  # SysTick counts per instruction
        budget = SYSCLK_HZ * TICK_S
        print(f"   instructions per tick (budget {budget:,.0f} cycles at 168 MHz):")
        for part in ("law", "actuators"):
            mean = int(result[f"{part}_mean"]) / per_insn
            worst = int(result[f"{part}_max"]) / per_insn
            lo, hi = (worst * c for c in CPI_RANGE)
            print(
                f"     {part:<10} mean {mean:7,.0f}  max {worst:7,.0f} instructions"
                f"  → max {lo:,.0f}-{hi:,.0f} cycles = {100 * hi / budget:.2f} % of the tick"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main_(sys.argv[1:]))
