"""``tasr-fil inspect FILE.mcap [--json] [--no-recover]``: what a run's recording holds.

The summary a firmware engineer reads after a run: scenario, ticks, topics (message
counts and time ranges), the firmware state timeline, RMS of the tracking errors, the
link use against the 0.02 s budgets, and the last tick recorded.

The file is read front to back (:class:`~hil_bridge.commands.inspect_scan.RecordingScan`,
chunk CRCs checked), so a truncated file (a killed writer) is summarized up to its last
intact chunk. Such a file is reported as truncated and, unless ``--no-recover``, copied by
:func:`hil_bridge.recording.recover` into a sibling ``<stem>.recovered.mcap`` that every
MCAP reader opens. The original is never modified.
"""

from __future__ import annotations

import argparse
import json
import math
from array import array
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from firmware_py.signals import CONTROL_PERIOD_US
from hil_bridge import assembly, metrics
from hil_bridge.commands.inspect_scan import (
    CAN_TOPIC,
    SCENARIO_METADATA,
    TICK_TOPIC,
    TIMING_TOPIC,
    RecordingScan,
    check_mcap,
    decode,
    malformed,
    scenario_from_metadata,
    sibling_recovered,
)
from hil_bridge.errors import RecordingError, ScenarioError
from hil_bridge.recording import recover
from protocols.timing import can_frame_bits

UART_DIRECTIONS = ("jetson_to_stm32", "stm32_to_jetson")
DEFAULT_SETTLE_S = 20.0  # [s] settled-RMS window start when the scenario is unreadable


# --- summarizing --------------------------------------------------------------------------


@dataclass
class _TopicStats:
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None

    def add(self, t_ns: int) -> None:
        self.count += 1
        self.first_ns = t_ns if self.first_ns is None else min(self.first_ns, t_ns)
        self.last_ns = t_ns if self.last_ns is None else max(self.last_ns, t_ns)


@dataclass
class _TickStats:
    """Accumulates the /tick messages (errors kept as float64 arrays for exact RMS)."""

    t_s: array[float] = field(default_factory=lambda: array("d"))
    errors: dict[str, array[float]] = field(
        default_factory=lambda: {c: array("d") for c in metrics.ERROR_AXES.values()}
    )
    state_ticks: dict[str, int] = field(default_factory=dict)
    transitions: list[dict[str, Any]] = field(default_factory=list)
    contiguous: bool = True
    first_gap: int | None = None  # index of the first tick whose time is not k · 20 ms
    last: dict[str, Any] | None = None

    def add(self, msg: Mapping[str, Any]) -> None:
        k = len(self.t_s)
        t_s = float(msg["t_s"])
        if self.contiguous and round(t_s * 1e6) != k * CONTROL_PERIOD_US:
            self.contiguous, self.first_gap = False, k
        state = str(msg["state"])
        prev = self.last["state"] if self.last is not None else None
        if prev is not None and state != prev:
            self.transitions.append({"tick": k, "t_s": t_s, "from": prev, "to": state})
        self.state_ticks[state] = self.state_ticks.get(state, 0) + 1
        self.t_s.append(t_s)
        errors = msg["errors"]
        for col, values in self.errors.items():
            values.append(float(errors[col]))
        self.last = {
            "index": k,
            "t_s": t_s,
            "state": state,
            "errors": dict(errors),
            "truth": dict(msg.get("truth", {})),
            "pwm_us": list(msg.get("pwm_us", [])),
        }

    def rms(self, t_from_s: float) -> dict[str, float | None]:
        series = {"t_s": np.frombuffer(self.t_s, dtype=np.float64)}
        series.update({c: np.frombuffer(v, dtype=np.float64) for c, v in self.errors.items()})
        return {a: _finite(v) for a, v in metrics.error_rms(series, t_from_s).items()}


@dataclass
class _TimingStats:
    """Accumulates the /timing messages: per-tick link use against the budgets."""

    ticks: int = 0
    uart_max: dict[str, tuple[int, int]] = field(default_factory=dict)  # (bytes, tick)
    uart_over: dict[str, int] = field(default_factory=lambda: dict.fromkeys(UART_DIRECTIONS, 0))
    uart_budget: int | None = None
    can_budget: int | None = None
    # [bit] worst-case bits of the frames that STARTED in each tick, from /can/frames (the
    # /timing field is sampled at the STM32 tick, before its own frames are on the bus)
    can_bits: dict[int, int] = field(default_factory=dict)
    pwm_after_tick: array[int] = field(default_factory=lambda: array("q"))
    pwm_missed: int = 0  # ticks without any PWM frame once PWM frames had started
    can_frames: int = 0  # frames recorded on /can/frames

    def add(self, msg: Mapping[str, Any]) -> None:
        self.ticks += 1
        tick = int(msg["tick"])
        budget = int(msg["uart_budget_bytes"])
        self.uart_budget = budget
        for d in UART_DIRECTIONS:
            if msg[f"uart_{d}_bytes"] is None:
                continue  # a real board's side of a real-time run: not observed
            n = int(msg[f"uart_{d}_bytes"])
            if n > self.uart_max.get(d, (-1, 0))[0]:
                self.uart_max[d] = (n, tick)
            if n > budget:
                self.uart_over[d] += 1
        self.can_budget = int(msg["can_budget_bits"])
        late = msg.get("pwm_arrival_after_tick_us")
        if late is None:
            if self.pwm_after_tick:
                self.pwm_missed += 1
        else:
            self.pwm_after_tick.append(int(late))

    def add_can(self, msg: Mapping[str, Any]) -> None:
        frames = msg.get("frames")  # one message per tick, or one per frame
        for f in frames if isinstance(frames, list) else [msg]:
            if "start_ns" in f:
                t_ns, bits = int(f["start_ns"]), int(f["bits"])
            else:  # an older real-time recording: one hub frame per message, no bit count
                t_ns = int(f["t_us"]) * 1000
                bits = can_frame_bits(len(f["data_hex"]) // 2, bool(f.get("extended")))
            tick = t_ns // (CONTROL_PERIOD_US * 1000)
            self.can_bits[tick] = self.can_bits.get(tick, 0) + bits
            self.can_frames += 1

    def _can_section(self) -> dict[str, Any]:
        # the newest tick's frames were still on the bus when the recording ended
        complete = sorted(self.can_bits)[:-1] if len(self.can_bits) > 1 else list(self.can_bits)
        budget = self.can_budget
        peak = max(complete, key=lambda k: (self.can_bits[k], -k), default=None)
        bits = self.can_bits[peak] if peak is not None else 0
        return {
            "max_bits_per_tick": bits,
            "at_tick": peak,
            "budget_bits_per_tick": budget,
            "max_load": bits / budget if budget else None,
            "over_budget_ticks": sum(1 for k in complete if budget and self.can_bits[k] > budget),
            "ticks_counted": len(complete),
            "frames_recorded": self.can_frames,
        }

    def section(self) -> dict[str, Any]:
        uart = {
            d: {
                "max_bytes_per_tick": self.uart_max.get(d, (0, 0))[0],
                "at_tick": self.uart_max.get(d, (0, None))[1],
                "budget_bytes_per_tick": self.uart_budget,
                "over_budget_ticks": self.uart_over[d],
            }
            for d in UART_DIRECTIONS
        }
        can = self._can_section()
        late = np.frombuffer(self.pwm_after_tick, dtype=np.int64)
        worst = int(late.max()) if late.size else None
        pwm = {
            "deadline_us": CONTROL_PERIOD_US,
            "ticks_with_pwm": int(late.size),
            "arrival_after_tick_p50_us": int(np.percentile(late, 50)) if late.size else None,
            "arrival_after_tick_max_us": worst,
            "margin_us": CONTROL_PERIOD_US - worst if worst is not None else None,
            "late_ticks": int(np.count_nonzero(late > CONTROL_PERIOD_US)),
            "missed_ticks": self.pwm_missed,
        }
        return {"ticks": self.ticks, "uart": uart, "can": can, "pwm": pwm}


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _scenario_section(metadata: Mapping[str, Mapping[str, str]]) -> dict[str, Any]:
    if SCENARIO_METADATA not in metadata:
        return {"error": "no scenario metadata (not a lockstep run, or a recovered copy)"}
    source = metadata[SCENARIO_METADATA].get("source", "")
    try:
        scn = scenario_from_metadata(metadata)
    except RecordingError as exc:
        return {"source": source, "error": str(exc)}
    try:
        planned = assembly.make_planner(scn).tick_count
    except (ScenarioError, ValueError) as exc:
        return {"name": scn.name, "source": source, "error": str(exc), "planned_ticks": None}
    return {
        "name": scn.name,
        "source": scn.source,
        "mode": scn.mode,
        "firmware": scn.firmware,
        "controller": scn.controller,
        "actuators": scn.actuators,
        "trajectory": scn.trajectory.kind,
        "seed": scn.seed,
        "duration_s": planned * CONTROL_PERIOD_US * 1e-6,
        "planned_ticks": planned,
        "settle_s": scn.settle_s,
        "error": None,
    }


def inspect(path: Path, recover_to: Path | None = None) -> dict[str, Any]:
    """Summarize a recording; when it is truncated and ``recover_to`` is given, recover it.

    Returns the JSON-ready summary (see ``docs/links_and_recording.md``).
    """
    scan = RecordingScan(path)
    metadata = scan.metadata()
    scn = _scenario_section(metadata)
    topics: dict[str, _TopicStats] = {}
    ticks, timing = _TickStats(), _TimingStats()
    n = 0
    for topic, t_ns, data in scan.raw_messages():
        n += 1
        stats = topics.get(topic)
        if stats is None:
            stats = topics[topic] = _TopicStats()
        stats.add(t_ns)
        try:
            if topic == TICK_TOPIC:
                ticks.add(decode(path, topic, t_ns, data))
            elif topic == TIMING_TOPIC:
                timing.add(decode(path, topic, t_ns, data))
            elif topic == CAN_TOPIC:
                timing.add_can(decode(path, topic, t_ns, data))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise malformed(path, topic, t_ns, exc) from exc
    truncated = not (scan.finished and scan.data_complete)
    schemas = scan.topics
    settle = scn.get("settle_s") or DEFAULT_SETTLE_S
    recorded = len(ticks.t_s)
    out: dict[str, Any] = {
        "path": str(path),
        "file_bytes": path.stat().st_size,
        "truncated": truncated,
        "stopped_at": scan.stopped_at if truncated else "",
        "recovered_to": None,
        "recovered_messages": None,
        "scenario": scn,
        "messages": n,
        "topics": {
            t: {
                "schema": schemas.get(t, ""),
                "count": topics[t].count if t in topics else 0,
                "first_ns": topics[t].first_ns if t in topics else None,
                "last_ns": topics[t].last_ns if t in topics else None,
            }
            for t in sorted(set(schemas) | set(topics))
        },
        "ticks": {
            "recorded": recorded,
            "planned": scn.get("planned_ticks"),
            "contiguous": ticks.contiguous,
            "first_gap": ticks.first_gap,
            "duration_s": recorded * CONTROL_PERIOD_US * 1e-6,
        },
        "states": {"ticks": ticks.state_ticks, "transitions": ticks.transitions},
        "rms": {"whole": ticks.rms(0.0), "settled": ticks.rms(settle), "settle_s": settle}
        if recorded
        else None,
        "timing": timing.section() if timing.ticks else None,
        "last_tick": ticks.last,
    }
    if truncated and recover_to is not None:
        try:
            res = recover(path, recover_to)
        except (RecordingError, OSError) as exc:
            raise RecordingError(
                f"{exc} (recovering the truncated recording; --no-recover only reports it)"
            ) from exc
        out["recovered_to"] = str(recover_to)
        out["recovered_messages"] = res.messages
    return out


# --- text ---------------------------------------------------------------------------------


def _s(t_ns: int | None) -> str:
    return "-" if t_ns is None else f"{t_ns * 1e-9:.3f}"


def _num(v: float | None, fmt: str = ".4f") -> str:
    return "n/a" if v is None else format(v, fmt)


def format_summary(s: Mapping[str, Any]) -> str:
    """The text ``tasr-fil inspect`` prints."""
    lines: list[str] = [f"recording {s['path']} ({s['file_bytes']} B, {s['messages']} messages)"]
    if s["truncated"]:
        lines.append(
            f"  TRUNCATED (writer killed?): read up to the last intact chunk ({s['stopped_at']})"
        )
        if s["recovered_to"]:
            lines.append(f"  recovered {s['recovered_messages']} messages into {s['recovered_to']}")
        else:
            lines.append("  recover it: tasr-fil inspect FILE (without --no-recover)")
    scn = s["scenario"]
    if scn.get("name") is not None and scn.get("planned_ticks") is not None:
        lines.append(
            f"scenario {scn['name']} (source {scn['source']}): {scn['trajectory']}, "
            f"{scn['controller']}, {scn['firmware']} firmware, {scn['actuators']} actuators, "
            f"seed {scn['seed']}, {scn['duration_s']:g} s planned"
        )
    else:
        lines.append(f"scenario: {scn.get('error')}")
    t = s["ticks"]
    planned = f" of {t['planned']} planned" if t["planned"] is not None else ""
    gap = "" if t["contiguous"] else f", NOT contiguous from tick {t['first_gap']}"
    lines.append(f"ticks {t['recorded']}{planned} ({t['duration_s']:g} s){gap}")
    lines += ["", f"{'topic':<26}{'messages':>9}{'first [s]':>11}{'last [s]':>11}  schema"]
    for topic, d in s["topics"].items():
        lines.append(
            f"{topic:<26}{d['count']:>9}{_s(d['first_ns']):>11}{_s(d['last_ns']):>11}"
            f"  {d['schema']}"
        )
    st = s["states"]
    if st["ticks"]:
        lines += [
            "",
            "firmware states: " + ", ".join(f"{k} {v} ticks" for k, v in st["ticks"].items()),
        ]
        for tr in st["transitions"]:
            lines.append(
                f"  tick {tr['tick']:>6} t = {tr['t_s']:8.3f} s  {tr['from']} → {tr['to']}"
            )
    if s["rms"] is not None:
        r = s["rms"]
        lines += [
            "",
            f"{'RMS error':<24}{'x_e [m]':>10}{'y_e [m]':>10}{'z_e [m]':>10}{'θ_e [rad]':>11}",
        ]
        for label, key in (
            ("whole run", "whole"),
            (f"settled (t ≥ {r['settle_s']:g} s)", "settled"),
        ):
            v = r[key]
            lines.append(
                f"{label:<24}{_num(v['x']):>10}{_num(v['y']):>10}{_num(v['z']):>10}"
                f"{_num(v['theta']):>11}"
            )
    tm = s["timing"]
    if tm is not None:
        lines += ["", f"timing over {tm['ticks']} ticks (budgets per 0.02 s tick)"]
        for d, u in tm["uart"].items():
            lines.append(
                f"  UART {d:<16} max {u['max_bytes_per_tick']} B/tick (tick {u['at_tick']}) "
                f"of {u['budget_bytes_per_tick']} B; over-budget ticks {u['over_budget_ticks']}"
            )
        c = tm["can"]
        load = "" if c["max_load"] is None else f" ({100 * c['max_load']:.1f}%)"
        lines.append(
            f"  CAN  max {c['max_bits_per_tick']} bit/tick{load} (tick {c['at_tick']}) of "
            f"{c['budget_bits_per_tick']} bit; over-budget ticks {c['over_budget_ticks']}; "
            f"{c['frames_recorded']} frames recorded"
        )
        p = tm["pwm"]
        lines.append(
            f"  PWM  arrival after its tick p50 {p['arrival_after_tick_p50_us']} µs, max "
            f"{p['arrival_after_tick_max_us']} µs of {p['deadline_us']} µs (margin "
            f"{p['margin_us']} µs); {p['ticks_with_pwm']} ticks, late {p['late_ticks']}, "
            f"missed {p['missed_ticks']}"
        )
    last = s["last_tick"]
    if last is not None:
        e = last["errors"]
        lines += [
            "",
            f"last tick {last['index']} t = {last['t_s']:.3f} s, {last['state']}: "
            + ", ".join(f"{k} {_num(float(v))}" for k, v in e.items()),
        ]
    return "\n".join(lines)


# --- command ------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """FILE, --json, --no-recover."""
    parser.add_argument("file", type=Path, help="a run's MCAP recording (run.mcap)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument(
        "--no-recover",
        action="store_true",
        help="only report a truncated file; do not write <stem>.recovered.mcap beside it",
    )


def run(args: argparse.Namespace) -> int:
    """Inspect one recording and print the summary."""
    path: Path = args.file
    check_mcap(path)
    summary = inspect(path, None if args.no_recover else sibling_recovered(path))
    if args.json:
        print(json.dumps(summary, indent=2, allow_nan=False))
    else:
        print(format_summary(summary))
    return 0


__all__ = ["format_summary", "inspect"]
