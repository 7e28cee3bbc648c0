"""Attackers on a lockstep rig's links, for the security tests.

- :class:`JetsonWire`: an attacker on the Jetson → STM32 wire: it may rewrite the
  Jetson's writes (predicting the genuine frames exactly, the strongest attacker there is)
  and sends bytes of its own between whole frames;
- an attacker node on the CAN bus (``rig.bus.attach``), sending at scheduled instants.

:func:`run_attacked` runs a scenario with ``setup(rig)`` applied once the rig is built.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import pytest

from firmware_py.stm32.hal import SerialPort
from hil_bridge import config
from hil_bridge.config import Config
from hil_bridge.modes import lockstep
from hil_bridge.modes.lockstep import LockstepResult, LockstepRig
from protocols.mavlink_codec import Received
from protocols.signing_time import parse_start

FAST = ["output.mcap=false", "output.figures=false"]
T0 = "2025-06-01T08:00:00Z"  # a session's start
US_PER_S = 1_000_000


def scenario(duration_s: float, *overrides: str, start: str = T0) -> Config:
    """The spiral for ``duration_s``, starting at ``start``, not recorded."""
    sets = [f"duration_s={duration_s}", f"clock.start={start}", *FAST, *overrides]
    return config.load("spiral").with_overrides(sets)


def session_stamp(start: str, t_us: int) -> int:
    """The signing time [10 µs] of simulated time ``t_us`` in the session of ``start``."""
    return parse_start(start) + t_us // 10


@dataclass
class Watch:
    """What a run's firmware accepted and detected."""

    mavlink: list[tuple[int, Received]] = field(default_factory=list)  # (time, frame)

    def accepted_frames(self) -> list[bytes]:
        """Every MAVLink frame the STM32 accepted, in order."""
        return [r.frame for _, r in self.mavlink]


def watch(rig: LockstepRig) -> Watch:
    """Listen on the STM32's MAVLink receiver."""
    w = Watch()
    clock = rig.sched.clock
    rig.app.rx.add_listener(lambda r: w.mavlink.append((clock.micros(), r)))
    return w


def run_attacked(
    cfg: Config, monkeypatch: pytest.MonkeyPatch, setup: Callable[[LockstepRig], object]
) -> LockstepResult:
    """Run ``cfg`` in lockstep with ``setup(rig)`` applied to the rig once it is built."""
    build = lockstep.build

    def attacked(c: Config, *, record: bool = True) -> LockstepRig:
        rig = build(c, record=record)
        setup(rig)
        return rig

    monkeypatch.setattr(lockstep, "build", attacked)
    return lockstep.run(cfg)


def detections(res: LockstepResult, check: str) -> list[tuple[int, str]]:
    """(time [µs], subject) of every detection by ``check`` in the run."""
    return [(d.t_us, d.subject) for d in res.rig.app.detections if d.check == check]


def failsafe_entries(res: LockstepResult) -> int:
    """How often the firmware entered FAILSAFE in the run."""
    fs = res.run.summary.firmware_state
    assert fs is not None
    return fs.failsafe_entries


def states(res: LockstepResult) -> list[str]:
    """The firmware state of every tick."""
    return [r.state.name for r in res.rig.reports]


class JetsonWire(SerialPort):
    """An attacker on the wire between the Jetson and the STM32: ``rewrite`` may change each
    write of the Jetson (its frames of one tick) before the line carries it, and bytes
    queued by ``inject`` go out right after the Jetson's, at its first write at or after
    their time (between whole frames: the attacker jams nothing)."""

    def __init__(self, inner: SerialPort, rig: LockstepRig) -> None:
        self.inner = inner
        self.clock = rig.sched.clock
        self.rewrite: Callable[[bytes], bytes] | None = None
        self.queue: list[tuple[int, bytes]] = []

    def inject(self, t_us: int, data: bytes) -> None:
        """Send ``data`` after the Jetson's first write at or after ``t_us``."""
        self.queue.append((t_us, data))
        self.queue.sort(key=lambda item: item[0])

    def write(self, data: bytes) -> int:
        out = self.rewrite(data) if self.rewrite is not None else data
        now = self.clock.micros()
        out += b"".join(d for t, d in self.queue if t <= now)
        self.queue = [(t, d) for t, d in self.queue if t > now]
        self.inner.write(out)
        return len(data)

    def read(self, max_bytes: int = 4096) -> bytes:
        return self.inner.read(max_bytes)


def jetson_wire(rig: LockstepRig) -> JetsonWire:
    """Tap the wire the Jetson writes to (a restarted Jetson is tapped again by the test)."""
    w = JetsonWire(rig.jetson.uart, rig)
    rig.jetson.uart = w
    return w
