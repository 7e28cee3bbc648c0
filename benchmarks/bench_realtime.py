"""Real-time mode: tick jitter, deadline misses and compute time of a 60 s spiral.

Runs the spiral in real time (firmware and world in two processes over a pty and the
socketcand hub, 50 Hz by the wall clock) and prints, for each process, the start lateness
of its ticks (p50, p99, max), the missed periods (ticks that started more than 20 ms
late), the compute time per tick (wall and CPU, p50 / p99 / max), and the link checks:
the plant's PWM-before-next-tick misses, UART bytes per tick against the budget, CAN load.
Usage: ``python benchmarks/bench_realtime.py [--duration 60] [--spin-us 200] [--set k=v ...]
[--compare fixed]``; ``--set firmware=qemu`` runs the STM32 image under QEMU, and
``--compare fixed`` then runs the same scenario with that firmware and prints the settled
RMS of both.
The numbers depend on the machine and its load: run it on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

from calib import Yardstick

from hil_bridge import config
from hil_bridge.modes import realtime


def _fmt(d: dict[str, Any]) -> str:
    return f"p50 {d['p50']:8.1f}  p99 {d['p99']:8.1f}  max {d['max']:8.1f}"


def main() -> None:
    """Run and print."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=60.0, help="run length [s]")
    ap.add_argument("--spin-us", type=int, default=200, help="busy-wait before a deadline [µs]")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--compare", default="", help="then the same run with this firmware")
    args = ap.parse_args()
    scn = config.load("spiral").with_overrides(
        ["mode=realtime", f"duration_s={args.duration}", "output.figures=false", *args.overrides]
    )
    yard = Yardstick()
    rr = realtime.run(scn, spin_us=args.spin_us)
    yard.finish()
    s = rr.run.summary.as_dict()
    t = s["timing"]
    rt = s["realtime"]["timing"]
    print(
        f"scenario: spiral real time, {s['ticks']} ticks, {s['duration_s']:g} s, "
        f"firmware={scn.firmware}, actuators={scn.actuators}, "
        f"spin {args.spin_us} µs, phase {rt['stm32_phase_us']} µs, {os.cpu_count()} CPUs, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    print(f"wall {rr.run.wall_s:.2f} s; {yard.line()}")
    fw_label = "firmware (QEMU image)" if scn.firmware == "qemu" else "firmware (STM32 app)"
    for name, label in (("world", "world (plant, Jetson)"), ("stm32", fw_label)):
        d = rt[name]
        if d is None:
            continue
        print(
            f"{label:<22} start lateness [µs]  p50 {d['lateness_p50_us']:6d}  "
            f"p99 {d['lateness_p99_us']:6d}  max {d['lateness_max_us']:6d};  "
            f"missed periods {d['missed_periods']}"
        )
        print(f"{'':<22} compute wall [µs]   {_fmt(d['compute_us'])}")
        p50 = d["compute_us"]["p50"]
        print(f"{'':<22} compute wall p50    {1e-6 * p50 / yard.seconds:.5f} calib per tick")
        print(f"{'':<22} compute CPU  [µs]   {_fmt(d['compute_cpu_us'])}")
    dl = t["deadline"]
    print(
        f"PWM frames before the next tick: {dl['pwm_deadline_misses']} misses of "
        f"{dl['ticks_checked']} ticks checked"
    )
    for direction, u in t["uart"].items():
        print(
            f"UART {direction:<16} max {u['max_bytes_per_tick']} B/tick, mean "
            f"{rt['uart_mean_bytes_per_tick'][direction] or 0.0:.1f} of "
            f"{u['budget_bytes_per_tick']} B; over budget "
            f"{u['over_budget_ticks']} ticks, dropped {u['dropped_bytes']} B"
        )
    c = t["can"]
    print(f"CAN load max {100 * c['max_load']:.1f} % mean {100 * c['mean_load']:.1f} %")
    f = t["freshness"]
    print(
        "input age p50 [µs]: "
        + ", ".join(f"{k} {v['age_p50_us']}" for k, v in f.items())
        + f"; stale ticks {sum(int(v['stale_ticks'] or 0) for v in f.values())}"
    )
    print(
        f"RMS x_e {s['rms']['x']:.4f} m, y_e {s['rms']['y']:.4f} m, z_e {s['rms']['z']:.4f} m, "
        f"θ_e {s['rms']['theta']:.4f} rad; firmware {s['firmware_state']['final']}, "
        f"{s['firmware_state']['tracking_ticks']} tracking ticks"
    )
    if args.compare:
        other = realtime.run(
            scn.with_overrides([f"firmware={args.compare}"]), spin_us=args.spin_us
        ).run.summary.as_dict()
        for label, summary in ((scn.firmware, s), (args.compare, other)):
            r = summary["rms_settled"]
            print(
                f"settled RMS ({label:>5}): x_e {r['x']:.4f} m, y_e {r['y']:.4f} m, "
                f"z_e {r['z']:.4f} m, θ_e {r['theta']:.4f} rad; missed periods "
                f"{summary['realtime']['timing']['missed_periods']}, PWM deadline misses "
                f"{summary['timing']['deadline']['pwm_deadline_misses']}, "
                f"{summary['firmware_state']['final']}"
            )
        ratios = {
            k: s["rms_settled"][k] / other["rms_settled"][k] for k in ("x", "y", "z", "theta")
        }
        print("settled RMS ratio: " + ", ".join(f"{k} {v:.2f}" for k, v in ratios.items()))


if __name__ == "__main__":
    main()
