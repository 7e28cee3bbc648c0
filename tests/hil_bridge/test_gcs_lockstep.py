"""The ground-station endpoint wired to the Jetson of a lockstep run (JetsonNode's
``gcs_out``/``gcs_in`` hooks): telemetry out, commands in, the STM32's signing policy."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware_py.jetson.node import JetsonNode
from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.app import State
from hil_bridge import assembly, config
from hil_bridge.modes import lockstep
from hil_bridge.ports.gcs import GcsEndpoint
from hil_bridge.ports.uart_emulated import UartPair
from hil_bridge.scheduler import VirtualClock
from protocols.mavlink_codec import (
    DEFAULT_SIGNING_KEY,
    MavlinkEncoder,
    SigningConfig,
    jetson_receiver,
    stm32_receiver,
)
from protocols.mavlink_messages import CommandLong, Heartbeat

GCS_SYSTEM, GCS_COMPONENT = 255, 190  # QGroundControl's ids


@dataclass
class Rig:
    f: lockstep.LockstepRig
    gcs: GcsEndpoint
    station: socket.socket  # the ground station's socket
    encoder: MavlinkEncoder

    def run_for(self, seconds: float) -> None:
        now = self.f.sched.clock.micros()
        self.f.sched.run_until(now + round(seconds * 1e6))

    def heartbeats(self) -> list[Heartbeat]:
        rx = jetson_receiver(key=DEFAULT_SIGNING_KEY)
        out: list[Heartbeat] = []
        while True:
            try:
                data = self.station.recv(65_535)
            except BlockingIOError:
                return out
            out += [r.message for r in rx.feed(data) if isinstance(r.message, Heartbeat)]

    def command(self, arm: bool, *, signed: bool) -> None:
        cmd = CommandLong.arm_disarm(arm, 1, 1)
        frame = self.encoder.encode(cmd, self.f.sched.clock.micros(), sign=signed)
        self.station.sendto(frame, self.gcs.address)


@pytest.fixture
def rig() -> Iterator[Rig]:
    scn = config.load("spiral").with_overrides(
        ["duration_s=10", "link.telemetry=full", "link.uart.baud=460800"]
    )
    f = lockstep.build(scn)
    station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    station.bind(("127.0.0.1", 0))
    station.setblocking(False)
    gcs = GcsEndpoint(f"udpout:127.0.0.1:{station.getsockname()[1]}")
    # the wiring fil.build gets when gcs.url is set
    f.jetson.gcs_out, f.jetson.gcs_in = gcs.forward, gcs.poll
    phase = scn.link.stm32_phase_us

    def stm32_task(now: int) -> None:
        report = f.app.tick()
        if report.state is not State.BOOT:
            f.plant_node.mark_started()

    def plant_task(now: int) -> None:
        f.plant_node.sample(now)

    def jetson_task(now: int) -> None:
        f.jetson.tick()

    f.sched.every(CONTROL_PERIOD_US, plant_task, phase_us=0, priority=0)
    f.sched.every(CONTROL_PERIOD_US, jetson_task, phase_us=0, priority=1)
    f.sched.every(CONTROL_PERIOD_US, stm32_task, phase_us=phase, priority=2)
    signing = SigningConfig(key=DEFAULT_SIGNING_KEY)
    encoder = MavlinkEncoder(GCS_SYSTEM, GCS_COMPONENT, signing, {"COMMAND_LONG"})
    try:
        yield Rig(f, gcs, station, encoder)
    finally:
        gcs.close()
        station.close()


def armed(hb: Heartbeat) -> bool:
    return bool(hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)


def test_telemetry_reaches_the_ground_station(rig: Rig) -> None:
    rig.run_for(1.0)
    hbs = rig.heartbeats()
    assert len(hbs) >= 40  # 50 Hz in the full profile
    assert armed(hbs[-1])
    assert rig.gcs.stats.bytes_out > 0


def test_unsigned_disarm_is_refused_and_counted(rig: Rig) -> None:
    rig.run_for(1.0)
    assert armed(rig.heartbeats()[-1])  # (and read everything so far)
    before = rig.f.app.rx.counters.unsigned
    rig.command(False, signed=False)
    rig.run_for(0.1)
    assert rig.f.app.state is State.TRACKING
    assert rig.f.app.rx.counters.unsigned == before + 1
    assert rig.f.jetson.stats.gcs_bytes_in > 0
    assert all(armed(hb) for hb in rig.heartbeats())


def test_signed_disarm_then_arm_take_effect(rig: Rig) -> None:
    rig.run_for(1.0)
    rig.command(False, signed=True)
    rig.run_for(0.1)
    assert rig.f.app.state.name == "BOOT"
    assert not armed(rig.heartbeats()[-1])
    rig.command(True, signed=True)
    rig.run_for(0.1)
    assert rig.f.app.state.name == "TRACKING"
    assert armed(rig.heartbeats()[-1])
    assert rig.f.app.rx.counters.unsigned == 0


def test_jetson_with_signing_off_sends_unsigned_frames() -> None:
    clock = VirtualClock()
    uart = UartPair(115_200, clock=clock, ideal=True)
    planner = assembly.make_planner(config.load("spiral"))
    jetson = JetsonNode(planner, clock, uart.a, None)
    jetson.tick()
    got = stm32_receiver(key=None).feed(uart.b.read())
    assert got  # reference, heartbeat, arm command
    assert not any(r.signed for r in got)
    assert all(r.frame[2] == 0 for r in got)  # no incompat flags: no signature
