"""Frames of other sessions, or from before a reset, change nothing; a reset clock recovers.

Signing time is real time (``clock.start`` sets a session's), kept in each node's storage,
so: a disarm signed in an earlier session is refused in a later one; a reference from a
later session does not lock the genuine stream out; after a brown-out the Jetson's own arm
from the first tick is refused; a Jetson that restarts with its clock reset catches up; a
whole recorded session replayed into a later one changes nothing.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware_py.stm32.hal import Hal
from hil_bridge import assembly
from hil_bridge.modes.lockstep import LockstepRig
from protocols.can_codec import load_database
from protocols.mavlink_codec import MavlinkEncoder, SigningConfig, jetson_encoder
from protocols.mavlink_messages import CommandLong, PositionTargetLocalNed
from protocols.mavlink_world import ReferenceSetpoint, position_target_from_reference
from protocols.signing_time import parse_start
from tests.hil_bridge.security_rig import (
    T0,
    US_PER_S,
    Watch,
    detections,
    failsafe_entries,
    jetson_wire,
    run_attacked,
    scenario,
    session_stamp,
    states,
    watch,
)

DAY_LATER = "2025-06-02T08:00:00Z"  # the next day's session
TICK_US = 20_000


def _reference(t_us: int) -> PositionTargetLocalNed:
    return position_target_from_reference(ReferenceSetpoint(t_us, *([0.5] * 11)), 1, 1)


def _gcs(start: str) -> MavlinkEncoder:
    """A ground station (system 255) signing with the link's key, in the session of ``start``."""
    return MavlinkEncoder(
        255, 190, SigningConfig(initial_timestamp=parse_start(start)), ["COMMAND_LONG"]
    )


def _inject(at_us: int, data: bytes):  # type: ignore[no-untyped-def]
    def setup(rig: LockstepRig) -> None:
        jetson_wire(rig).inject(at_us, data)

    return setup


def test_a_disarm_signed_in_an_earlier_session_is_refused(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # captured 50 s into yesterday's session, sent 3 s into today's
    disarm = _gcs(T0).encode(CommandLong.arm_disarm(False, 1, 1), 50 * US_PER_S)
    res = run_attacked(scenario(4.0, start=DAY_LATER), monkeypatch, _inject(3 * US_PER_S, disarm))
    assert set(states(res)[10:]) == {"TRACKING"}  # never disarmed
    assert res.rig.app.rx.counters.replayed == 1
    [(t, _)] = detections(res, "replay")
    assert 3 * US_PER_S < t < 3_050_000  # at the first tick it was there


def test_a_reference_from_a_later_session_does_not_lock_the_genuine_stream_out(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # a reference of tomorrow's session at t = 8 s, and one of a re-run of today's session
    # (the same clock.start) at t = 8 s, both sent at t = 3 s
    tomorrow = jetson_encoder(SigningConfig(initial_timestamp=parse_start(DAY_LATER)))
    rerun = jetson_encoder(SigningConfig(initial_timestamp=parse_start(T0)))
    frames = tomorrow.encode(_reference(8 * US_PER_S), 8 * US_PER_S) + rerun.encode(
        _reference(8 * US_PER_S), 8 * US_PER_S
    )
    seen: dict[str, Watch] = {}

    def setup(rig: LockstepRig) -> None:
        jetson_wire(rig).inject(3 * US_PER_S, frames)
        seen["w"] = watch(rig)

    res = run_attacked(scenario(5.0), monkeypatch, setup)
    c = res.rig.app.rx.counters
    assert c.future == 2 and c.replayed == 0  # no genuine frame refused
    refs = [
        t for t, r in seen["w"].mavlink if r.message.msg_name() == "SET_POSITION_TARGET_LOCAL_NED"
    ]
    assert len([t for t in refs if t >= 3 * US_PER_S]) >= 99  # the stream went on, every tick
    assert failsafe_entries(res) == 0
    assert set(states(res)[10:]) == {"TRACKING"}
    assert detections(res, "future")


def test_after_a_brown_out_the_jetsons_first_arm_is_refused(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen: dict[str, Watch] = {}

    def setup(rig: LockstepRig) -> None:
        man = jetson_wire(rig)
        seen["w"] = w = watch(rig)

        def brown_out(now: int) -> None:
            old = rig.app
            rig.replace_app(
                assembly.build_firmware(rig.scn, Hal(old.clock, old.uart, old.can, old.pwm, old.nv))
            )
            arm = next(r.frame for _, r in w.mavlink if isinstance(r.message, CommandLong))
            man.inject(now + 50_000, arm)  # the Jetson's own arm of t ≈ 0.02 s, replayed

        rig.sched.at(3 * US_PER_S, brown_out, priority=-1)

    res = run_attacked(scenario(4.0), monkeypatch, setup)
    after = [r for r in res.rig.reports if 3 * US_PER_S <= r.t_us < 3_300_000]
    assert after and all(r.state.name == "BOOT" for r in after)  # the old arm armed nothing
    assert res.rig.app.rx.counters.replayed >= 1
    assert any(3_050_000 <= t <= 3_150_000 for t, _ in detections(res, "replay"))


def test_a_jetson_restarting_with_its_clock_reset_recovers(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen: dict[str, object] = {}

    def setup(rig: LockstepRig) -> None:
        old = rig.jetson
        down = {"on": False}
        tick = old.tick

        def maybe_tick() -> None:
            if not down["on"]:
                tick()

        old.tick = maybe_tick  # type: ignore[method-assign]

        def crash(now: int) -> None:
            down["on"] = True

        def boot(now: int) -> None:
            ports = assembly.WorldPorts(
                rig.sched.clock, old.uart, rig.plant_node.act_port, rig.plant_node.imu_port,
                rig.plant_node.depth_port, jetson_nv=old.nv, dvl_can=rig.plant_node.dvl_port,
            )  # fmt: skip
            fresh = assembly.make_jetson(rig.scn, rig.planner, ports, clock_reset=True)
            rig.plant_node.on_fix = fresh.set_fix
            rig.replace_jetson(fresh)
            seen["fresh"] = fresh
            seen["refused_at_boot"] = rig.app.rx.counters.replayed

        rig.sched.at(2 * US_PER_S, crash, priority=-1)
        rig.sched.at(2_500_000, boot, priority=-1)

    res = run_attacked(scenario(6.0), monkeypatch, setup)
    fresh = seen["fresh"]
    from firmware_py.jetson.node import JetsonNode

    assert isinstance(fresh, JetsonNode) and fresh.signing_clock is not None
    # its clock lost the time (the RTC read 2015-01-01 at boot); it ran on from its storage
    # (written at the first boot: 2.5 s behind the session), and adopted the STM32's signed
    # heartbeat: its frames are taken again, its commands answered
    assert fresh.signing_clock.rtc(2_500_000) == 0
    assert fresh.signing_clock.last > session_stamp(T0, 2_500_000)
    accepted = mavlink2.MAV_RESULT_ACCEPTED
    assert any(k.endswith(f":{accepted}") for k in fresh.stats.acks)
    late = [r for r in res.rig.reports if r.t_us >= 5 * US_PER_S]
    assert late and all(a is not None and a <= 40_000 for a in (r.ages_us[0] for r in late))


def _record_session(rig: LockstepRig, uart: list[tuple[int, bytes]], can: list) -> None:  # type: ignore[type-arg]
    """An eavesdropper on both links: every write of the Jetson, every frame on the bus."""
    wire = jetson_wire(rig)
    clock = rig.sched.clock

    def keep(data: bytes) -> bytes:
        uart.append((clock.micros(), data))
        return data

    wire.rewrite = keep
    node = rig.bus.attach("eavesdropper", rx_fifo_frames=4096)

    def grab(now: int) -> None:
        can.extend((f.timestamp_us, f.arbitration_id, f.data) for f in node.drain())

    rig.sched.every(TICK_US, grab, phase_us=TICK_US - 1, priority=9, name="eavesdropper")


def test_a_whole_recorded_session_replayed_into_a_later_one_changes_nothing(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # yesterday's session, β = 5 (other values on every link), recorded off both links
    uart: list[tuple[int, bytes]] = []
    can: list[tuple[int, int, bytes]] = []
    run_attacked(
        scenario(4.0, "beta=5", "link.uart.baud=460800", start=T0),
        monkeypatch,
        lambda rig: _record_session(rig, uart, can),
    )
    assert len(uart) >= 200 and len(can) > 1000
    monkeypatch.undo()
    # today's session, clean, then with all of yesterday replayed at the same times (a line
    # fast enough for both streams: what is tested is authenticity, not the bandwidth)
    today = scenario(4.0, "link.uart.baud=460800", start=DAY_LATER)
    clean_seen: dict[str, Watch] = {}
    clean = run_attacked(today, monkeypatch, lambda rig: clean_seen.setdefault("w", watch(rig)))
    monkeypatch.undo()
    seen: dict[str, Watch] = {}

    def replay_all(rig: LockstepRig) -> None:
        wire = jetson_wire(rig)
        for t, data in uart:
            wire.inject(t, data)
        node = rig.bus.attach("replayer", rx_fifo_frames=64, tx_mailboxes=64)
        for t, fid, data in can:

            def send(now: int, fid: int = fid, data: bytes = data) -> None:
                node.send(fid, data)

            rig.sched.at(max(0, t - 200), send, priority=-1)
        seen["w"] = watch(rig)

    attacked = run_attacked(today, monkeypatch, replay_all)
    # MAVLink: not one of yesterday's frames taken, every one of today's
    yesterday = b"".join(d for _, d in uart)
    accepted = seen["w"].accepted_frames()
    assert all(f not in yesterday for f in accepted)
    assert len(accepted) == len(clean_seen["w"].accepted_frames())
    assert attacked.rig.app.rx.counters.replayed >= 400  # yesterday's signed frames
    # CAN: no recorded command set verified; the actuator node took today's every tick
    v, v0 = attacked.rig.plant_node.pwm_verifier, clean.rig.plant_node.pwm_verifier
    assert v is not None and v0 is not None
    assert v.counters.authenticated == v0.counters.authenticated and v.counters.stale > 150
    # and the firmware went the same way
    assert states(attacked) == states(clean)
    assert failsafe_entries(attacked) == 0
    for key in ("x", "y", "z", "theta"):
        assert abs(attacked.run.summary.rms[key] - clean.run.summary.rms[key]) < 2e-3, key


def test_a_later_session_from_the_storage_refuses_the_earlier_sessions_frames(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the same clock.start twice (a clock that went back), the second run from the first's
    # storage: every node boots past what the first session signed
    state = f"clock.state_dir={tmp_path / 'state'}"
    first_watch: dict[str, Watch] = {}
    run_attacked(
        scenario(3.0, state), monkeypatch, lambda rig: first_watch.setdefault("w", watch(rig))
    )
    old = first_watch["w"].accepted_frames()
    monkeypatch.undo()

    def replay_old(rig: LockstepRig) -> None:
        wire = jetson_wire(rig)
        for k, frame in enumerate(old[-20:]):
            wire.inject(2 * US_PER_S + k * TICK_US, frame)

    second = run_attacked(scenario(3.0, state), monkeypatch, replay_old)
    assert set(states(second)[10:]) == {"TRACKING"}
    assert second.rig.app.rx.counters.replayed == 20
    assert load_database().message("PWM_AUTH")  # the actuator node took every set of its own
    v = second.rig.plant_node.pwm_verifier
    assert v is not None and v.counters.stale == 0 and v.counters.authenticated >= 145
