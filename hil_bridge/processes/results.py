"""A real-time run's results: the merged time series, the timing and link sections."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from firmware_py.signals import CONTROL_PERIOD_US
from firmware_py.stm32.app import State
from hil_bridge import full_chain
from hil_bridge.config import Config
from hil_bridge.pacer import jitter_stats, spread
from hil_bridge.ports.socketcand_hub import HubFrame
from hil_bridge.processes.plan import LinkPlan
from hil_bridge.processes.reports import AGE_COLUMNS, FirmwareReport, WorldReport
from hil_bridge.summary import (
    INPUTS,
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
from hil_bridge.timeseries import COLUMNS, FloatArray, TimeSeries
from protocols.timing import can_budget_bits, can_frame_bits, uart_budget_bytes


@dataclass
class Collected:
    """Everything a real-time run brought back: the processes' reports, the hub's log."""

    world: WorldReport
    firmware: FirmwareReport | None
    hub_frames: list[HubFrame]
    hub_stats: dict[str, Any] | None
    wall_s: float
    can_budget_bits: int  # [bit] per 0.02 s tick at the scenario's bit rate
    world_tick_p95_us: int | None  # [µs] the world's tick p95 over its ticks 10..109
    session_rtc: int = 0  # [10 µs since 2015] what the nodes' clocks read at the common start
    host: dict[str, Any] | None = None  # hostload.HostLoad.as_dict over the run, else None

    def final_phase_us(self, initial_us: int) -> int:
        """The firmware's phase after the run's last change [µs]."""
        changes = self.firmware.phase_changes if self.firmware is not None else []
        return changes[-1][1] if changes else initial_us


def merge(c: Collected, n_ticks: int) -> TimeSeries:
    """World rows plus the firmware's internals and τ, tick by tick (tick k ↔ t_k)."""
    ts = TimeSeries(n_ticks)
    ts.data[:] = c.world.data
    ts.rows = c.world.rows
    fw = c.firmware
    if fw is None:
        return ts
    n = min(ts.rows, fw.rows.shape[0])
    base = 1 + len(AGE_COLUMNS)
    ctl = fw.rows[:n, base:]
    u_d, tau_u = ts.index["u_d"], ts.index["tau_u"]
    n_td = COLUMNS.index("z3w") + 1 - COLUMNS.index("u_d")
    ts.data[:n, u_d : u_d + n_td] = ctl[:, :n_td]
    # a tick without a control result applied zero τ (as the lockstep run records it)
    ts.data[:n, tau_u : tau_u + 6] = np.nan_to_num(ctl[:, n_td:], nan=0.0)
    return ts


def allocation_facts(
    c: Collected, ts: TimeSeries, cfg: Config
) -> tuple[dict[str, Any] | None, dict[str, FloatArray] | None]:
    """The ``allocation`` section the firmware process computed, and the per-tick demand
    against capacity from its capacity rows and the merged series (None without the full
    actuator chain)."""
    fw = c.firmware
    if fw is None or fw.capacity is None:
        return None, None
    return fw.allocation, full_chain.demand_from_rows(ts, cfg, fw.capacity)


def _tick_counts(values: dict[int, int], n_ticks: int) -> list[int]:
    return [values.get(k, 0) for k in range(n_ticks)]


def can_bits(frames: list[HubFrame]) -> dict[int, int]:
    """Bits each tick's frames took on the bus, by tick (worst-case stuffing)."""
    bits: dict[int, int] = {}
    for f in frames:
        k = f.t_us // CONTROL_PERIOD_US
        bits[k] = bits.get(k, 0) + can_frame_bits(len(f.data), f.extended)
    return bits


def timing_section(
    cfg: Config, plan: LinkPlan, c: Collected, spin_us: int, start_margin_ns: int
) -> tuple[Timing, dict[str, Any]]:
    """The ``timing`` section (the lockstep shape) and the real-time facts beside it."""
    w, fw = c.world, c.firmware
    n = w.rows
    if fw is None:
        fresh = freshness({}, None, None, None)
    else:
        tracking = fw.rows[:, 0] == int(State.TRACKING)
        ages: dict[str, list[int]] = {}
        for i, name in enumerate(INPUTS):
            col = fw.rows[tracking, 1 + i]
            ages[name] = [int(a) for a in col[~np.isnan(col)]]
        fresh = freshness(ages, fw.counters["stale"], fw.stale_limits_us, fw.failsafe_limits_us)
    uart_budget = uart_budget_bytes(cfg.link.uart.baud)
    uart: dict[str, UartBudget] = {}
    mean_bytes: dict[str, float | None] = {}
    for direction, rep in (
        ("jetson_to_stm32", w.uart),
        ("stm32_to_jetson", fw.uart if fw is not None else None),
    ):
        per_tick = _tick_counts(rep.tick_bytes, n) if rep is not None else []
        uart[direction] = UartBudget(
            budget_bytes_per_tick=uart_budget,
            max_bytes_per_tick=max(per_tick) if per_tick else 0,
            over_budget_ticks=sum(1 for b in per_tick if b > uart_budget),
            dropped_bytes=(rep.dropped + rep.os_dropped) if rep is not None else 0,
        )
        mean_bytes[direction] = float(np.mean(per_tick)) if per_tick else None
    static = static_budget(cfg)
    with_schedule(uart, static)
    can_budget = can_budget_bits(cfg.link.can.bitrate)
    per_tick_bits = _tick_counts(can_bits(c.hub_frames), n)
    can_over = sum(1 for b in per_tick_bits if b > can_budget)
    can = CanBudget(
        budget_bits_per_tick=can_budget,
        max_bits_per_tick=max(per_tick_bits) if per_tick_bits else 0,
        max_load=(max(per_tick_bits) / can_budget) if per_tick_bits else 0.0,
        mean_load=(sum(per_tick_bits) / (can_budget * n)) if n else 0.0,
        over_budget_ticks=can_over,
        schedule_worst_tick_bits=static.can.worst_tick_bits,
        schedule_fits=static.can.fits,
        does_not_fit=list(static.can.not_fitting),
    )
    world_jit = jitter_stats(w.lateness_us[:n])
    fw_jit = jitter_stats(fw.lateness_us) if fw is not None else None
    missed = world_jit.missed_periods + (fw_jit.missed_periods if fw_jit is not None else 0)
    stale_total = sum(int(v.stale_ticks or 0) for v in fresh.values())
    failsafe = fw.counters["failsafe_entries"] if fw is not None else 0
    violations = Violations(
        freshness=stale_total + failsafe,
        budget=sum(d.over_budget_ticks for d in uart.values()) + can_over,
        deadline=w.plant["deadline_misses"] + missed,  # a missed period misses its deadline
    )
    timing = Timing(
        freshness=fresh,
        uart=uart,
        can=can,
        deadline=Deadline(
            pwm_deadline_misses=w.plant["deadline_misses"],
            pwm_ticks_received=w.plant["pwm_ticks"],
            ticks_checked=w.plant["ticks_checked"],
        ),
        violations=violations,
        fatal=list(cfg.timing.fatal),
    )
    facts: dict[str, Any] = {
        "firmware_process": fw is not None,
        "missed_periods": missed,
        "measured": {
            "uart_jetson_to_stm32": True,
            "uart_stm32_to_jetson": fw is not None,
            "can": c.hub_stats is not None,
        },
        "uart_mean_bytes_per_tick": mean_bytes,
        "transports": {
            "uart": plan.uart,
            "uart_world": w.uart.description,
            "uart_stm32": fw.uart.description if fw is not None else None,
            "can": plan.can,
            "can_world": w.can_description,
            "can_channel": plan.can_channel,
        },
        "start_margin_ms": start_margin_ns / 1e6,
        "spin_us": spin_us,
        "stm32_phase": cfg.realtime.stm32_phase,
        "stm32_phase_us": c.final_phase_us(cfg.link.stm32_phase_us),
        "stm32_phase_changes": [list(x) for x in fw.phase_changes] if fw is not None else [],
        "world_tick_p95_us": c.world_tick_p95_us,
        "world": {
            **world_jit.as_dict(),
            "compute_us": spread(w.compute_us[:n]),
            "compute_cpu_us": spread(w.cpu_us[:n]),
        },
        "stm32": (
            {
                **fw_jit.as_dict(),
                "compute_us": spread(fw.compute_us),
                "compute_cpu_us": spread(fw.cpu_us),
            }
            if fw is not None and fw_jit is not None
            else None
        ),
        "wall_s": c.wall_s,
        # the CPUs' worth of the host's other work beside the run's processes
        "host": c.host,
    }
    return timing, facts


def link_section(c: Collected) -> tuple[Links, dict[str, Any]]:
    """The ``links`` section (the lockstep shape) and the real-time counters beside it."""
    w, fw = c.world, c.firmware
    n = w.rows

    links = Links(
        uart_jetson_to_stm32=UartLink(
            bytes_written=w.uart.bytes_written,
            bytes_delivered=None,  # a pty delivers at once; the receiver's count is frames_ok
            bytes_dropped=w.uart.dropped + w.uart.os_dropped,
            utilization=None,
            frames_ok=fw.mavlink_rx["frames_ok"] if fw is not None else None,
            errors=nonzero_errors(fw.mavlink_rx) if fw is not None else None,
        ),
        uart_stm32_to_jetson=UartLink(
            bytes_written=fw.uart.bytes_written if fw is not None else None,
            bytes_delivered=None,
            bytes_dropped=(fw.uart.dropped + fw.uart.os_dropped) if fw is not None else None,
            utilization=None,
            frames_ok=w.jetson_rx["frames_ok"],
            errors=nonzero_errors(w.jetson_rx),
        ),
        can=CanLink(
            utilization=(
                sum(_tick_counts(can_bits(c.hub_frames), n)) / (c.can_budget_bits * n)
                if n and c.hub_stats is not None
                else None
            ),
            nodes=None,
            stm32_rx_errors=nonzero_errors(fw.can_rx) if fw is not None else None,
            stm32_rx_frames_ok=fw.can_rx["frames_ok"] if fw is not None else None,
            plant_rx_errors=w.plant_rx_errors,
        ),
    )
    facts = {
        "stm32_mavlink_receiver": fw.mavlink_rx if fw is not None else None,
        "jetson_mavlink_receiver": w.jetson_rx,
        "can_hub": c.hub_stats,
        "plant_can_port": w.can_port,
        "stm32_can_port": fw.can_port if fw is not None else None,
        "jetson": w.jetson,
        "gcs": w.gcs,
    }
    return links, facts
