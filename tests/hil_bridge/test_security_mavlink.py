"""Attacks on the Jetson → STM32 MAVLink stream, in a lockstep run: none does harm.

- a 12-byte unsigned frame whose CRC is solved over the genuine signed frame's first bytes
  (it used to swallow that frame, 20 of 20 tries): refused, the genuine frame kept;
- a signed VISION_POSITION_ESTIMATE whose usec is 10¹² µs ahead (it used to freeze the
  position for the rest of the run): refused, the fix keeps updating.
"""

from __future__ import annotations

import pytest

from hil_bridge.modes.lockstep import LockstepRig
from protocols.fuzz import forge_prefix
from protocols.mavlink_world import PositionFix, vision_position_from_fix
from tests.hil_bridge.security_rig import (
    US_PER_S,
    detections,
    failsafe_entries,
    jetson_wire,
    run_attacked,
    scenario,
    states,
    watch,
)

TRIES = 20


def test_a_forged_unsigned_prefix_does_not_swallow_the_genuine_frame(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    targets: list[bytes] = []
    seen = {}

    def setup(rig: LockstepRig) -> None:
        wire = jetson_wire(rig)
        seen["watch"] = watch(rig)
        clock = rig.sched.clock

        def forge(data: bytes) -> bytes:
            # the tick's first frame is the signed reference: solve a HEARTBEAT's CRC over
            # its first 9 bytes and send the 12 forged bytes just before it
            if clock.micros() >= 2 * US_PER_S and len(targets) < TRIES:
                end = 10 + data[1] + 2 + 13
                targets.append(data[:end])
                return forge_prefix(data, seq=len(targets)) + data
            return data

        wire.rewrite = forge

    res = run_attacked(scenario(3.0), monkeypatch, setup)
    accepted = seen["watch"].accepted_frames()
    assert len(targets) == TRIES
    assert all(t in accepted for t in targets)  # 20 of 20 genuine frames kept
    c = res.rig.app.rx.counters
    assert c.unsigned == TRIES  # the STM32 takes signed frames only: each forgery refused
    assert detections(res, "auth")  # and reported
    assert set(states(res)[10:]) == {"TRACKING"}


def test_a_fix_stamped_10_to_the_12_us_ahead_does_not_freeze_the_position(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fix_times: list[int | None] = []

    def setup(rig: LockstepRig) -> None:
        wire = jetson_wire(rig)
        clock = rig.sched.clock
        sent = {"done": False}

        def bad_fix(data: bytes) -> bytes:
            now = clock.micros()
            if now >= 3 * US_PER_S and not sent["done"]:
                sent["done"] = True
                fix = rig.jetson.fix
                assert fix is not None
                ahead = PositionFix(fix.t_us + 10**12, fix.x + 4.0, fix.y, fix.z)
                # signed by the Jetson's own encoder: authentic, fresh, only its usec is wrong
                return data + rig.jetson.tx.encode(vision_position_from_fix(ahead), now)
            return data

        wire.rewrite = bad_fix
        tick = rig.app.tick

        def tick_and_note():  # type: ignore[no-untyped-def]
            report = tick()
            fix_times.append(rig.app.fix_us)
            return report

        rig.app.tick = tick_and_note  # type: ignore[method-assign]

    res = run_attacked(scenario(6.0), monkeypatch, setup)
    after = [t for t in fix_times[200:] if t is not None]  # from t = 4 s on
    assert after and max(after) < 10 * US_PER_S  # the 10¹² µs stamp never took hold
    assert after == sorted(after) and len(set(after)) == len(after)  # still updating
    assert failsafe_entries(res) == 0
    x_e = res.run.series.col("x_e")[200:]
    assert max(abs(float(e)) for e in x_e) < 0.5  # no 4 m error
