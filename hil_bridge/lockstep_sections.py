"""The summary sections the lockstep mode reads from the rig it built.

``timing`` (freshness of every input, bytes and bits per tick against the 0.02 s budgets,
the PWM deadline, violations) and ``links`` (bytes, frames and receiver errors per
direction, the bus's node counters), which only the emulated links can fill; and
``allocation`` (the full chain's demand against capacity, as every mode writes it).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from firmware_py.stm32.app import State
from hil_bridge import full_chain
from hil_bridge.summary import (
    CanBudget,
    CanLink,
    Deadline,
    Links,
    Timing,
    UartBudget,
    UartLink,
    Violations,
    freshness,
    nonzero_errors,
    static_budget,
    with_schedule,
)
from hil_bridge.timeseries import FloatArray, TimeSeries
from protocols.timing import can_budget_bits, uart_budget_bytes

LockstepRig = Any  # hil_bridge.modes.lockstep.LockstepRig (the modes are imported by commands only)


def timing_section(rig: LockstepRig) -> Timing:
    """The ``timing`` section of summary.json: freshness, budgets, deadline, violations."""
    cfg = rig.scn
    limits = rig.app.config
    ages: dict[str, list[int]] = {n: [] for n in ("reference", "fix", "yaw", "depth")}
    for r in rig.reports:
        if r.state is State.TRACKING:
            for name, a in zip(ages, r.ages_us, strict=True):
                if a is not None:
                    ages[name].append(a)
    fresh = freshness(
        ages, rig.app.counters.stale, tuple(limits.stale_us), tuple(limits.failsafe_us)
    )
    uart_budget = uart_budget_bytes(cfg.link.uart.baud)
    uart: dict[str, UartBudget] = {}
    for direction, link in (
        ("jetson_to_stm32", rig.uart.a_to_b),
        ("stm32_to_jetson", rig.uart.b_to_a),
    ):
        per_tick = link.tick_bytes()
        uart[direction] = UartBudget(
            budget_bytes_per_tick=uart_budget,
            max_bytes_per_tick=max(per_tick.values()) if per_tick else 0,
            over_budget_ticks=len(link.over_budget_ticks()),
            dropped_bytes=link.stats().bytes_dropped,
        )
    static = static_budget(cfg)
    with_schedule(uart, static)
    can_bits = rig.bus.tick_bits()
    can_budget = can_budget_bits(cfg.link.can.bitrate)
    can_over = sum(1 for b in can_bits.values() if b > can_budget)
    can = CanBudget(
        budget_bits_per_tick=can_budget,
        max_bits_per_tick=max(can_bits.values()) if can_bits else 0,
        max_load=(max(can_bits.values()) / can_budget) if can_bits else 0.0,
        mean_load=rig.bus.utilization(),
        over_budget_ticks=can_over,
        schedule_worst_tick_bits=static.can.worst_tick_bits,
        schedule_fits=static.can.fits,
        does_not_fit=list(static.can.not_fitting),
    )
    ps = rig.plant_node.stats
    stale_total = sum(int(v.stale_ticks or 0) for v in fresh.values())
    # one violation per (link direction, tick) over its budget
    violations = Violations(
        freshness=stale_total + rig.app.counters.failsafe_entries,
        budget=sum(d.over_budget_ticks for d in uart.values()) + can_over,
        deadline=ps.deadline_misses,
    )
    return Timing(
        freshness=fresh,
        uart=uart,
        can=can,
        deadline=Deadline(
            pwm_deadline_misses=ps.deadline_misses,
            pwm_ticks_received=ps.pwm_ticks,
            ticks_checked=len(ps.last_pwm_arrival_us),
        ),
        violations=violations,
        fatal=list(cfg.timing.fatal),
    )


def link_section(rig: LockstepRig) -> Links:
    """Link statistics: bytes and frames per direction, utilization, errors by kind."""
    uart: dict[str, UartLink] = {}
    for direction, link, rx in (
        ("jetson_to_stm32", rig.uart.a_to_b, rig.app.rx),
        ("stm32_to_jetson", rig.uart.b_to_a, rig.jetson.rx),
    ):
        st = link.stats()
        uart[direction] = UartLink(
            bytes_written=st.bytes_written,
            bytes_delivered=st.bytes_delivered,
            bytes_dropped=st.bytes_dropped,
            utilization=link.utilization(),
            frames_ok=rx.counters.frames_ok,
            errors=nonzero_errors(rx.counters.as_dict()),
        )
    stm32_rx = rig.app.can_rx.totals()
    return Links(
        uart_jetson_to_stm32=uart["jetson_to_stm32"],
        uart_stm32_to_jetson=uart["stm32_to_jetson"],
        can=CanLink(
            utilization=rig.bus.utilization(),
            nodes={name: asdict(st) for name, st in rig.bus.node_stats().items()},
            stm32_rx_errors=nonzero_errors(stm32_rx.as_dict()),
            stm32_rx_frames_ok=stm32_rx.frames_ok,
            plant_rx_errors=nonzero_errors(rig.plant_node.rx.totals().as_dict()),
        ),
    )


def allocation_section(
    rig: LockstepRig, ts: TimeSeries
) -> tuple[dict[str, Any] | None, dict[str, FloatArray] | None]:
    """The ``allocation`` section and the per-tick demand against capacity over every law
    the firmware ran (None, None without the full actuator chain)."""
    laws = rig.laws.laws
    rows = full_chain.capacity_rows(laws, [r.result is not None for r in rig.reports])
    if rows is None:
        return None, None
    section = full_chain.allocation_section(laws, ts.rows)
    return section, full_chain.demand_from_rows(ts, rig.scn, rows)
