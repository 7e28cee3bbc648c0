"""The STM32F405 image under QEMU as the real-time run's firmware (``firmware = "qemu"``).

``qemu-system-arm -M netduinoplus2`` boots ``firmware_c/stm32/rt_main.c`` (built by
``make -C firmware_c stm32-rt`` for the scenario) with three serial ports::

    USART1 (serial0)  the pty slave of the Jetson's UART: QEMU opens it itself, the world's
                      pty master is the Jetson's end (no bridge, no copy)
    USART2 (serial1)  a QEMU pty speaking SLCAN (Lawicel): python-can's ``slcan`` interface
                      opens it and a bridge relays its frames to and from the socketcand hub
    USART3 (serial2)  a QEMU pty, the bench line to the image: the start (tick phase,
                      session time), phase changes, the end
    semihosting       the image's bench records back (boot, one per tick, the end): one
                      SYS_WRITE0 trap a record into a FIFO (``-chardev pipe``), where a
                      USART would cost the emulated core a device access and a host write
                      a byte; a pipe also keeps what is unread when QEMU exits

QEMU models no bxCAN on this board, so in emulation the CAN port is the second USART
speaking SLCAN: the one emulation-only difference from the board. QEMU runs without
``-icount``: its virtual clock, and so SysTick's 50 Hz, follows the host's real time.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import json
import os
import re
import select
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import can
import serial

from hil_bridge.config import Config
from hil_bridge.errors import LinkError

QEMU = "qemu-system-arm"
MACHINE = "netduinoplus2"  # QEMU's STM32F405 board
ARM_GCC = "arm-none-eabi-gcc"
BOOT_TIMEOUT_S = 10.0  # [s] QEMU up and the image's boot line on the bench port
ASK_PERIOD_S = 0.25  # [s] between two requests of the boot line
END_TIMEOUT_S = 5.0  # [s] the image's counters after the end command
RELAY_POLL_S = 0.002  # [s] each relay thread's receive timeout (its stop check)
BENCH_POLL_S = 0.05  # [s] the bench reader's wait for a record (its stop check)
SLCAN_BITRATES = (10_000, 20_000, 50_000, 100_000, 125_000, 250_000, 500_000, 800_000, 1_000_000)

PR_SET_PDEATHSIG = 1  # prctl(2) option: the signal sent when the parent dies
_REDIRECT = re.compile(r"char device redirected to (\S+) \(label (serial\d)\)")


class QemuError(LinkError):
    """QEMU or the real-time image cannot run here, or stopped answering (the message says)."""


def _die_with_parent() -> None:
    """In QEMU's child before exec: SIGTERM when the process that started it dies; and all
    of QEMU's threads on one CPU (see :func:`qemu_cpu`)."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    cpu = qemu_cpu()
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})


def qemu_cpu() -> int | None:
    """The one CPU QEMU runs on: the last this process may use, None on a 1-CPU machine.

    Each byte the image receives passes between QEMU's main loop and its vCPU thread twice
    (the byte in, the data register read back); on two CPUs each pass is a cross-CPU
    wake-up. On one CPU the image's tick took 2.1 ms (p50; p99 6.0 ms) against 4.9 ms
    (p99 10.6 ms) on a 2-CPU machine, the same input in time.
    """
    allowed = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    return allowed[-1] if len(allowed) > 1 else None


def tool_problem() -> str | None:
    """Why ``firmware = "qemu"`` cannot run on this machine (one line), or None."""
    if shutil.which(QEMU) is None:
        return f'{QEMU} not found on PATH (firmware = "qemu" needs the package qemu-system-arm)'
    if shutil.which(ARM_GCC) is None:
        return (
            f'{ARM_GCC} not found on PATH (firmware = "qemu" builds the STM32 image: '
            "install the packages gcc-arm-none-eabi and libnewlib-arm-none-eabi)"
        )
    return None


def build_image(cfg: Config) -> Path:
    """Build (or find up to date) the real-time image configured for ``cfg``; its ELF.

    The scenario goes to make as JSON; make rebuilds only the image's configuration and
    ``rt_main.c`` when it changed (the app's objects are shared with the other images).
    """
    from firmware_py.stm32 import c_law  # noqa: PLC0415  # the build machinery, on use only

    problem = tool_problem()
    if problem is not None:
        raise QemuError(problem)
    text = json.dumps(cfg.to_dict(), sort_keys=True)
    out = c_law.build_dir() / "stm32" / "rt" / hashlib.sha256(text.encode()).hexdigest()[:16]
    out.mkdir(parents=True, exist_ok=True)
    scenario = out / "scenario.json"
    if not scenario.is_file() or scenario.read_text(encoding="utf-8") != text:
        scenario.write_text(text, encoding="utf-8")
    c_law.run_make("stm32-rt", RT_SCENARIO=str(scenario), RT_OUT=str(out))
    return out / "tasr_rt.elf"


# --- the bench line ------------------------------------------------------------------------


@dataclass
class TickRecord:
    """One tick the image ran (its `K` line)."""

    period: int  # the 20 ms period it belongs to (0: t = phase)
    state: int
    late_us: int  # [µs] from the SysTick wrap to the tick's start
    counts: int  # SysTick counts (168 MHz) of tasr_app_tick
    ages_us: tuple[int | None, ...]
    uart_tx_bytes: int
    missed: int  # periods before it whose tick never ran


@dataclass
class BenchLog:
    """What the image said on the bench line."""

    booted: str | None = None  # the scenario it was built for
    can_open: bool = False  # its SLCAN channel is open (the bridge's python-can opened it)
    ticks: list[TickRecord] = field(default_factory=list)
    # per period with a control result: τ and τ_cmd (Q8.23, Q8.23, Q3.28, twice)
    outputs: dict[int, list[int]] = field(default_factory=dict)
    detections: list[tuple[int, int, int, int]] = field(default_factory=list)
    end: list[int] | None = None  # the `E` line's numbers, the M and C markers dropped
    refused: str | None = None
    bad_lines: int = 0
    # (first period at the new phase, phase [µs]) of each `P` the image applied
    phase_applied: list[tuple[int, int]] = field(default_factory=list)


def parse_bench_line(log: BenchLog, line: str) -> None:
    """Add one line of the bench port to ``log`` (a line it cannot read is counted)."""
    parts = line.split()
    if not parts:
        return
    try:
        head = parts[0]
        words = parts[1:2] if head == "B" else parts[1:]
        nums = [int(p) for p in words if p not in ("M", "C")]
        if head == "B" and nums[:1]:
            log.can_open = nums[0] == 1
            log.booted = " ".join(parts[2:])
        elif head == "K" and len(nums) == 10:
            ages = tuple(None if a < 0 else a for a in nums[4:8])
            p, state, late, counts = nums[:4]
            log.ticks.append(TickRecord(p, state, late, counts, ages, nums[8], nums[9]))
        elif head == "O" and len(nums) == 7:
            log.outputs[nums[0]] = nums[1:]
        elif head == "D" and len(nums) == 4:
            log.detections.append((nums[0], nums[1], nums[2], nums[3]))
        elif head == "E":
            log.end = nums
        elif head == "P" and len(nums) == 1:  # a phase change applied after the last tick
            last = log.ticks[-1].period if log.ticks else -1
            log.phase_applied.append((last + 2, nums[0]))
        elif head == "X":
            log.refused = " ".join(parts[1:])
        else:
            log.bad_lines += 1
    except ValueError:
        log.bad_lines += 1


# --- QEMU and the bridges ---------------------------------------------------------------------


@dataclass
class RelayCounts:
    """Frames the SLCAN ↔ hub bridge carried."""

    to_hub: int = 0
    to_image: int = 0
    errors: int = 0


class QemuImage:
    """QEMU running the image, its bench line read, its SLCAN port bridged to the hub."""

    def __init__(self, elf: Path, uart_path: str, hub_port: int, channel: str, bitrate: int):
        self._stderr: IO[bytes] = tempfile.TemporaryFile()  # noqa: SIM115  # closed in close()
        self._fifo_dir = tempfile.TemporaryDirectory(prefix="tasr-qemu-")
        fifo = Path(self._fifo_dir.name) / "bench"
        for end in (".in", ".out"):  # QEMU's pipe chardev: it reads .in, writes .out
            os.mkfifo(f"{fifo}{end}", 0o600)
        cmd = [
            QEMU, "-M", MACHINE, "-nographic", "-monitor", "none",
            "-serial", uart_path, "-serial", "pty", "-serial", "pty",
            "-chardev", f"pipe,id=bench,path={fifo}",
            "-semihosting-config", "enable=on,target=native,chardev=bench",
            "-kernel", str(elf),
        ]  # fmt: skip
        self.proc = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            # a killed firmware process leaves no QEMU behind (started before any thread)
            preexec_fn=_die_with_parent,  # noqa: PLW1509
        )
        self.log = BenchLog()
        self.relay = RelayCounts()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._lock = threading.Lock()
        self.slcan: can.BusABC | None = None
        self.hub: can.BusABC | None = None
        self._records = -1  # the bench FIFO's read end
        self._reader: threading.Thread | None = None
        try:
            # QEMU opens the FIFOs read-write (never blocking); ours is read-only
            self._records = os.open(f"{fifo}.out", os.O_RDONLY | os.O_NONBLOCK)
            os.set_blocking(self._records, True)
            ptys = self._read_ptys()
            self.bench = serial.Serial(ptys["serial2"], timeout=0.05)
            self._reader = self._start(self._read_bench)
            self._ask_until(lambda: self.log.booted is not None, "its boot line")
            rate = bitrate if bitrate in SLCAN_BITRATES else None
            self.slcan = can.Bus(
                interface="slcan", channel=ptys["serial1"], bitrate=rate, sleep_after_open=0
            )
            self.hub = can.Bus(
                interface="socketcand", channel=channel, host="127.0.0.1", port=hub_port,
                tcp_tune=True,
            )  # fmt: skip
            self._ask_until(lambda: self.log.can_open, "open SLCAN channel")
            self._start(self._relay_to_hub)
            self._start(self._relay_to_image)
        except BaseException:
            self.close()
            raise

    def _read_ptys(self) -> dict[str, str]:
        """QEMU's ``-serial pty`` paths, from its start-up lines on stdout."""
        assert self.proc.stdout is not None
        found: dict[str, str] = {}
        buf = b""
        deadline = time.monotonic() + BOOT_TIMEOUT_S
        fd = self.proc.stdout.fileno()
        while len(found) < 2:
            left = deadline - time.monotonic()
            if left <= 0 or self.proc.poll() is not None:
                raise QemuError(f"{QEMU} did not start: {self.stderr_tail() or 'no output'}")
            if select.select([fd], [], [], min(left, 0.1))[0]:
                chunk = os.read(fd, 4096)
                if not chunk:
                    continue
                buf += chunk
                for m in _REDIRECT.finditer(buf.decode(errors="replace")):
                    found[m.group(2)] = m.group(1)
        return found

    def stderr_tail(self) -> str:
        """QEMU's last words on stderr (one line)."""
        with contextlib.suppress(OSError, ValueError):
            self._stderr.seek(0)
            text = self._stderr.read().decode(errors="replace").strip()
            return " ".join(text.splitlines()[-3:])
        return ""

    def _start(self, target: object) -> threading.Thread:
        t = threading.Thread(target=target, daemon=True)  # type: ignore[arg-type]
        t.start()
        self._threads.append(t)
        return t

    def _ask_until(self, done: object, what: str) -> None:
        """Ask for the boot line until ``done()``: QEMU polls a pty's peer once a second."""
        deadline = time.monotonic() + BOOT_TIMEOUT_S
        while True:
            self.command("?")
            with contextlib.suppress(QemuError):
                self._wait(done, ASK_PERIOD_S, what)
                return
            if time.monotonic() > deadline:
                self._wait(done, 0.0, what)  # raises, naming what is missing

    def _wait(self, done: object, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not done():  # type: ignore[operator]
            if self.proc.poll() is not None:
                if self._reader is not None and self._reader.is_alive():
                    self._reader.join(END_TIMEOUT_S)  # what it wrote before exiting, read
                    continue
                raise QemuError(
                    f"{QEMU} exited (code {self.proc.returncode}) before {what}: "
                    f"{self.stderr_tail() or 'no output'}"
                )
            if time.monotonic() > deadline:
                raise QemuError(f"the STM32 image under {QEMU} sent no {what} in {timeout_s:g} s")
            time.sleep(0.005)

    def _read_bench(self) -> None:
        buf = b""
        while not self._stop.is_set():
            if not select.select([self._records], [], [], BENCH_POLL_S)[0]:
                continue
            try:
                chunk = os.read(self._records, 65536)
            except OSError:
                return  # closed: the process's exit says the rest
            if not chunk:
                return  # QEMU exited and everything it wrote was read
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                with self._lock:
                    parse_bench_line(self.log, line.decode(errors="replace"))

    def _relay_to_hub(self) -> None:
        assert self.slcan is not None and self.hub is not None
        while not self._stop.is_set():
            try:
                msg = self.slcan.recv(RELAY_POLL_S)
                if msg is not None:
                    self.hub.send(msg)
                    self.relay.to_hub += 1
            except (can.CanError, OSError, ValueError):
                if self._stop.is_set():
                    return
                self.relay.errors += 1

    def _relay_to_image(self) -> None:
        assert self.slcan is not None and self.hub is not None
        while not self._stop.is_set():
            try:
                msg = self.hub.recv(RELAY_POLL_S)
                if msg is not None and not msg.is_error_frame:
                    self.slcan.send(msg)
                    self.relay.to_image += 1
            except (can.CanError, OSError, ValueError):
                if self._stop.is_set():
                    return
                self.relay.errors += 1

    def command(self, line: str) -> None:
        """Send one bench command (see rt_main.c)."""
        self.bench.write(line.encode() + b"\r")
        self.bench.flush()

    def ticks_seen(self) -> int:
        with self._lock:
            return len(self.log.ticks)

    def applied_phases(self) -> list[tuple[int, int]]:
        """The phase changes the image applied: (first period at the phase, phase [µs])."""
        with self._lock:
            return list(self.log.phase_applied)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def finish(self) -> list[int]:
        """End the run: the image stores its signing time and reports its counters."""
        self.command("E")
        self._wait(lambda: self.log.end is not None, END_TIMEOUT_S, "end-of-run counters")
        assert self.log.end is not None
        return self.log.end

    def close(self) -> None:
        """Stop the relays and QEMU (terminate, then kill)."""
        self._stop.set()
        for t in self._threads:
            t.join(1.0)
        for bus in (self.slcan, self.hub):
            if bus is not None:
                with contextlib.suppress(Exception):
                    bus.shutdown()
        with contextlib.suppress(Exception):
            self.bench.close()
        with contextlib.suppress(Exception):
            os.close(self._records)
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(2.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(2.0)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self._stderr.close()
        self._fifo_dir.cleanup()


__all__ = ["BenchLog", "QemuError", "QemuImage", "TickRecord", "build_image", "tool_problem"]
