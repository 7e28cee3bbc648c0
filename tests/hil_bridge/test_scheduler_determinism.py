"""Two identical lockstep runs (scheduler + jittery UART + faulty CAN) give identical traces."""

from __future__ import annotations

from typing import Any

from hil_bridge.ports.can_emulated import EmulatedCanBus
from hil_bridge.ports.can_faults import CanFault, FaultKind
from hil_bridge.ports.uart_emulated import UartPair
from hil_bridge.scheduler import Scheduler


def run(seed: int) -> tuple[list[Any], list[Any]]:
    s = Scheduler(trace=True)
    pair = UartPair(115_200, latency_us=50, jitter_us=400, seed=seed, clock=s.clock)
    bus = EmulatedCanBus(500_000, clock=s.clock, seed=seed)
    imu = bus.attach("imu")
    fw = bus.attach("fw", rx_fifo_frames=4)
    bus.add_traffic("noise", 0x700, 8, 3_000, phase_us=700)
    bus.inject(CanFault(FaultKind.DROP, probability=0.2))
    bus.inject(CanFault(FaultKind.DELAY, probability=0.1, delay_us=900))
    events: list[Any] = []

    def jetson(t: int) -> None:
        pair.a.write(bytes([(t // 1000) % 256]) * (40 + (t // 20_000) % 50))

    def stm32(t: int) -> None:
        data = pair.b.read()
        frames = []
        while (f := fw.recv()) is not None:
            frames.append((f.timestamp_us, f.arbitration_id, f.data))
        events.append((t, len(data), data[:4], frames))
        pair.b.write(b"T" * 30)

    def imu_task(t: int) -> None:
        imu.send(0x120, (t // 1000).to_bytes(4, "little"))

    s.every(20_000, jetson, phase_us=1_000, priority=1, name="jetson")
    s.every(20_000, stm32, priority=0, name="stm32")
    s.every(5_000, imu_task, phase_us=300, name="imu")
    s.run_until(2_000_000)
    events.append(("rx-a", pair.a.read()))
    events.append(("tick-bytes", pair.a_to_b.tick_bytes(), bus.tick_bits()))
    events.append(
        ("frames", [(f.start_ns, f.arbitration_id, f.faults) for f in bus.drain_frames()])
    )
    return s.trace, events


def test_identical_runs_give_identical_traces() -> None:
    trace1, events1 = run(11)
    trace2, events2 = run(11)
    assert trace1 == trace2
    assert events1 == events2
    _, events3 = run(12)
    assert events3 != events1  # the seed matters (jitter and fault selection)
