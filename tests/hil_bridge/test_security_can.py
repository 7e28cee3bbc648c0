"""Attacks on the CAN bus, in a lockstep run: none does harm.

- an out-of-range IMU frame carrying the genuine frame's counter, 0.2 ms early, used to
  get the genuine frame dropped as stale: now the genuine frame is taken;
- replays of IMU frames 1 to 14 frames old are refused; one 15 old (the next counter) is
  seen as a second sender and detected;
- a spoofer sending the IMU's next counter 0.2 ms early is detected within 0.5 s;
- a benign node on an id the STM32's filter rejects, at any rate, causes no failsafe;
- a spoofed PWM frame never moves an actuator, in FAILSAFE or not.
"""

from __future__ import annotations

import pytest

from hil_bridge.modes.lockstep import LockstepRig
from protocols import budget
from protocols.can_codec import CanTransmitter, load_database
from protocols.frames import CanFrame
from protocols.fuzz import pack_unchecked
from tests.hil_bridge.security_rig import (
    US_PER_S,
    detections,
    failsafe_entries,
    run_attacked,
    scenario,
    states,
)

TICK_US = 20_000
IMU = load_database().message("IMU_YAW")
EARLY_US = 200  # the spoofer's frame goes out this long before the genuine one


def _spoof_imu(rig: LockstepRig, start_us: int, end_us: int, payload_of) -> list[int]:  # type: ignore[no-untyped-def]
    """Each tick in [start, end), 0.2 ms before the IMU node's frame: the attacker's IMU_YAW
    with the counter the genuine frame will carry (read off the bus: the last + 1)."""
    node = rig.bus.attach("attacker", rx_fifo_frames=64)
    sent: list[int] = []

    def send(now: int) -> None:
        if start_us <= now + EARLY_US < end_us:
            ctr = rig.plant_node.tx.next_counter("IMU_YAW")
            node.send(IMU.frame_id, payload_of(ctr))
            sent.append(now)

    rig.sched.every(TICK_US, send, phase_us=TICK_US - EARLY_US, priority=-1, name="spoofer")
    return sent


def _stm32_yaw_frames(rig: LockstepRig) -> list[tuple[int, dict[str, int]]]:
    """(arrival, raw values) of every IMU_YAW frame the STM32 accepted (a listener)."""
    got: list[tuple[int, dict[str, int]]] = []
    rig.app.can_rx.add_listener(
        lambda d: got.append((d.timestamp_us, d.raw)) if d.name == "IMU_YAW" else None
    )
    return got


def test_an_out_of_range_frame_does_not_take_the_genuine_frames_counter(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen: dict[str, object] = {}

    def setup(rig: LockstepRig) -> None:
        # YawRate −32768 is the invalid marker, outside the DBC range: refused, counted
        seen["sent"] = _spoof_imu(
            rig, 2 * US_PER_S, 4 * US_PER_S, lambda c: pack_unchecked(IMU, c, [0, -32768])
        )
        seen["yaw"] = _stm32_yaw_frames(rig)

    res = run_attacked(scenario(5.0), monkeypatch, setup)
    sent = seen["sent"]
    assert isinstance(sent, list) and len(sent) == 100
    c = res.rig.app.can_rx.counters("IMU_YAW")
    assert c.out_of_range == 100 and c.stale_counter == 0 and c.counter_conflict == 0
    assert c.frames_ok == 250  # every genuine frame of the 5 s
    assert set(states(res)[10:]) == {"TRACKING"}


@pytest.mark.parametrize("age", [1, 5, 13, 14])
def test_replays_of_older_imu_frames_are_refused(monkeypatch: pytest.MonkeyPatch, age: int) -> None:
    seen: dict[str, object] = {}

    def setup(rig: LockstepRig) -> None:
        node = rig.bus.attach("attacker", rx_fifo_frames=64)
        past: list[bytes] = []  # the IMU frames the attacker saw on the bus
        replays: list[bytes] = []

        def replay(now: int) -> None:
            past.extend(f.data for f in node.drain() if f.arbitration_id == IMU.frame_id)
            if 2 * US_PER_S <= now < 3 * US_PER_S and len(past) > age:
                old = past[-1 - age]
                node.send(IMU.frame_id, old)  # right after the genuine frame of this tick
                replays.append(old)

        rig.sched.every(TICK_US, replay, phase_us=1_500, priority=3, name="replayer")
        seen["replays"] = replays
        seen["yaw"] = _stm32_yaw_frames(rig)

    res = run_attacked(scenario(4.0), monkeypatch, setup)
    replays = seen["replays"]
    assert isinstance(replays, list) and len(replays) == 50
    c = res.rig.app.can_rx.counters("IMU_YAW")
    assert c.replayed == 50 and c.frames_ok == 200  # every replay refused, no genuine lost
    assert set(states(res)[10:]) == {"TRACKING"}


def test_a_replay_15_frames_old_is_caught_as_a_second_sender(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # 15 old, a frame carries the counter after the newest: the 4-bit counter cannot tell
    # it from the next frame; the genuine frame that follows it conflicts, and is reported
    def setup(rig: LockstepRig) -> None:
        node = rig.bus.attach("attacker", rx_fifo_frames=64)
        past: list[bytes] = []

        def replay(now: int) -> None:
            past.extend(f.data for f in node.drain() if f.arbitration_id == IMU.frame_id)
            if now >= 2 * US_PER_S and len(past) > 15:
                node.send(IMU.frame_id, past[-16])

        rig.sched.every(TICK_US, replay, phase_us=1_500, priority=3, name="replayer")

    res = run_attacked(scenario(3.0), monkeypatch, setup)
    found = [t for t, subject in detections(res, "counter") if subject == "yaw"]
    assert found and 2 * US_PER_S <= found[0] <= 2 * US_PER_S + US_PER_S // 2


def test_an_early_counter_spoofer_is_detected_within_half_a_second(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def setup(rig: LockstepRig) -> None:
        # a valid frame (E2E CRC right) claiming yaw = 1 rad, the genuine frame's counter
        _spoof_imu(rig, 3 * US_PER_S, 6 * US_PER_S, lambda c: IMU.pack(c, [10_000, 0]))

    res = run_attacked(scenario(4.0), monkeypatch, setup)
    found = [t for t, subject in detections(res, "counter") if subject == "yaw"]
    assert found, "the spoofer was not detected"
    assert 3 * US_PER_S <= found[0] <= 3 * US_PER_S + US_PER_S // 2
    assert res.rig.app.can_rx.counters("IMU_YAW").counter_conflict > 0


@pytest.mark.parametrize(
    ("frame_id", "period_us"),
    [(0x7FF, 1_250), (0x7FF, 200), (0x300, 500)],
    ids=["lowest-id-800Hz", "lowest-id-5kHz", "mid-id-2kHz"],
)
def test_benign_traffic_on_a_filtered_id_causes_no_failsafe(frame_id: int, period_us: int) -> None:
    from hil_bridge.modes import lockstep

    extra = f"link.can.extra_traffic=[[{frame_id}, 8, {period_us}, 1000000]]"
    res = lockstep.run(scenario(4.0, extra))
    s = res.run.summary
    assert failsafe_entries(res) == 0 and states(res)[-1] == "TRACKING"
    stm32 = res.rig.bus.node_stats()["stm32"]
    assert stm32.rx_overruns == 0 and stm32.hw_overruns == 0 and stm32.rx_filtered > 1000
    assert s.timing is not None and s.timing.can.schedule_fits  # the check agrees


def test_the_budget_check_counts_each_receivers_queue() -> None:
    # the same rate on an id the STM32 receives overflows its queue: the schedule does not fit
    spoof = budget.ExtraCanTraffic("spoof", 0x110, 8, 800.0)
    c = budget.can_budget(1_000_000, (spoof,))
    stm32 = next(q for q in c.queues if q.node == "STM32")
    assert stm32.frames == 7 + 16 and not stm32.fits and not c.fits  # its 7 ids + the spoof
    assert "STM32 receive queue" in c.not_fitting
    benign = budget.ExtraCanTraffic("benign", 0x7FF, 8, 800.0)
    assert budget.can_budget(1_000_000, (benign,)).fits


def _pwm_spoofer(rig: LockstepRig, start_us: int, pulse_us: int) -> list[int]:
    """Every tick from ``start_us``, just before the STM32's PWM frames: PWM_CMD_0 with every
    ESC at ``pulse_us`` and the next counter, and a PWM_AUTH of its own making."""
    node = rig.bus.attach("attacker", rx_fifo_frames=64)
    db = load_database()
    pwm0, auth = db.message("PWM_CMD_0"), db.message("PWM_AUTH")
    sent: list[int] = []

    def send(now: int) -> None:
        if now < start_us:
            return
        ctr = rig.app.can_tx.next_counter("PWM_CMD_0")
        node.send(pwm0.frame_id, pwm0.pack(ctr, [pulse_us] * 4))
        actr = rig.app.can_tx.next_counter("PWM_AUTH")
        node.send(auth.frame_id, auth.pack(actr, [now // 10 & 0xFFFFF, 0xDEADBEEF]))
        sent.append(now)

    # the STM32's tick runs 1 ms after the sensor instant: just before it
    rig.sched.every(TICK_US, send, phase_us=800, priority=3, name="pwm spoofer")
    return sent


def _applied_escs(rig: LockstepRig) -> list[tuple[int, tuple[int, ...]]]:
    """(time, ESC pulses the actuator node holds) at each sensor instant."""
    out: list[tuple[int, tuple[int, ...]]] = []
    sample = rig.plant_node.sample

    def noted(now_us: int):  # type: ignore[no-untyped-def]
        s = sample(now_us)
        out.append((now_us, rig.plant_node.pulses[:4]))
        return s

    rig.plant_node.sample = noted  # type: ignore[method-assign]
    return out


def test_a_spoofed_pwm_frame_moves_nothing_in_failsafe(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, object] = {}

    def setup(rig: LockstepRig) -> None:
        seen["sent"] = _pwm_spoofer(rig, 2 * US_PER_S, 1900)
        seen["escs"] = _applied_escs(rig)

    # the Jetson falls silent at 1 s: reference lost, FAILSAFE, ESCs neutral
    cfg = scenario(4.0, "actuators=full", "faults.uart_outage=[1.0, 4.0]")
    res = run_attacked(cfg, monkeypatch, setup)
    assert "FAILSAFE" in states(res)
    escs = seen["escs"]
    assert isinstance(escs, list)
    assert all(p == (1500,) * 4 for t, p in escs if t >= 2 * US_PER_S)
    v = res.rig.plant_node.pwm_verifier
    assert v is not None and v.counters.intruders + v.counters.bad_mac >= 100
    assert any(s == "act" for _, s in detections(res, "auth"))  # reported by ACT_HB


def test_a_spoofed_pwm_frame_moves_nothing_while_tracking(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen: dict[str, object] = {}

    def setup(rig: LockstepRig) -> None:
        seen["sent"] = _pwm_spoofer(rig, 2 * US_PER_S, 1900)
        seen["escs"] = _applied_escs(rig)
        committed: list[tuple[int, ...]] = []
        tick = rig.app.tick

        def noted():  # type: ignore[no-untyped-def]
            report = tick()
            committed.append(report.pulses_us[:4])
            return report

        rig.app.tick = noted  # type: ignore[method-assign]
        seen["committed"] = committed

    res = run_attacked(scenario(3.0, "actuators=full"), monkeypatch, setup)
    escs, committed = seen["escs"], seen["committed"]
    assert isinstance(escs, list) and isinstance(committed, list)
    # what the actuator node holds at t_k is what the STM32 committed in its tick at t_(k-1)
    for k in range(100, 149):
        assert escs[k + 1][1] == committed[k], k
    assert all(1900 not in p for _, p in escs[100:])
    assert set(states(res)[10:]) == {"TRACKING"}


def test_the_actuator_node_verifies_frames_fed_directly() -> None:
    # no bus: the verifier alone refuses a set with one frame changed, and a set replayed
    from hil_bridge import assembly, config
    from hil_bridge.ports.nvstorage import MemoryNvStorage, StoredSigningTime
    from protocols.secoc import PwmAuthenticator
    from protocols.signing_time import SigningClock

    cfg = config.load("spiral")
    verifier = assembly.make_pwm_verifier(cfg, StoredSigningTime(MemoryNvStorage()))
    stm32 = PwmAuthenticator(SigningClock(assembly.session_start(cfg)))
    tx = CanTransmitter()
    pwm0 = load_database().message("PWM_CMD_0")

    def tick(t_us: int, spoof: bool = False) -> list[CanFrame]:
        frames = [*tx.pwm_frames((1500,) * 18), tx.frame("TAU_ACHIEVED", [0, 0, 0])]
        raw = stm32.auth_raw(frames, t_us)
        if spoof:  # one frame changed after the MAC was computed over the genuine one
            fid, data = frames[0]
            frames[0] = (fid, pwm0.pack(data[1] & 0x0F, [1900] * 4))
        frames.append(tx.frame("PWM_AUTH", raw))
        return [CanFrame(t_us + 100, fid, data) for fid, data in frames]

    def deliver(frames: list[CanFrame]) -> object:
        got = None
        for f in frames:
            if f.arbitration_id == load_database().message("PWM_AUTH").frame_id:
                got = verifier.verify_raw(f.arbitration_id, f.data, f.timestamp_us)
            else:
                verifier.offer_raw(f.arbitration_id, f.data, f.timestamp_us)
        return got

    first = tick(1_000_000)
    assert deliver(first) is not None
    assert deliver(first) is None  # the same set again: its freshness value is not newer
    assert deliver(tick(1_020_000, spoof=True)) is None
    c = verifier.counters
    assert (c.authenticated, c.stale, c.bad_mac) == (1, 1, 1)
