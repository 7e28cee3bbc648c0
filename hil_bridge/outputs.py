"""Writing a run's outputs: summary.json, the time series, figures, run_info.json.

Every file is written into the chosen output directory under a fixed name; the directory
is checked first (:func:`prepare_dir`), so an unwritable one is refused before a run is
computed. matplotlib is imported only when figures are drawn.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

from firmware_py.signals import CONTROL_PERIOD_S, CONTROL_PERIOD_US
from hil_bridge.errors import BridgeError

if TYPE_CHECKING:
    from hil_bridge.summary import RunResult, RunSummary

PROBE_PREFIX = ".write-probe-"  # a file created and removed to check a directory is writable


def _json_default(value: Any) -> Any:
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


def _finite_or_none(obj: Any) -> Any:
    """JSON has no NaN/Infinity: write them as null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite_or_none(v) for v in obj]
    return obj


def json_text(obj: Any) -> str:
    """The text :func:`write_json` writes: sorted keys, finite numbers, a final newline."""
    return json.dumps(_finite_or_none(obj), indent=2, sort_keys=True, default=_json_default) + "\n"


def write_json(path: Path, obj: Any) -> Path:
    """Deterministic JSON (sorted keys, finite numbers) ending in a newline."""
    path.write_text(json_text(obj), encoding="utf-8")
    return path


def _not_a_directory(out: Path) -> Path | None:
    """The first existing path of ``out`` and its parents that is not a directory."""
    for p in (out, *out.parents):
        if p.exists():
            return None if p.is_dir() else p
    return None


def prepare_dir(out: Path) -> Path:
    """Create the output directory and check that a file can be written in it.

    Raises :class:`~hil_bridge.errors.BridgeError` naming the path and the reason: a path
    that is (or lies under) a file, a directory that cannot be created, or one in which
    no file can be created (the check creates and removes a probe file).
    """
    blocker = _not_a_directory(out)
    if blocker is not None:
        where = "is" if blocker == out else f"lies under {blocker}, which is"
        raise BridgeError(f"output directory {out} {where} not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BridgeError(f"cannot create output directory {out}: {_reason(exc)}") from exc
    try:
        fd, probe = tempfile.mkstemp(prefix=PROBE_PREFIX, dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise BridgeError(f"cannot write into output directory {out}: {_reason(exc)}") from exc
    return out


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


def write_run(result: RunResult, out: Path) -> list[Path]:
    """Write every output of one run into ``out``; return the paths written."""
    prepare_dir(out)
    cfg = result.scenario
    summary = result.summary
    written = [write_json(out / "summary.json", summary.as_dict())]
    written.append(result.series.save(out / "timeseries", cfg.output.timeseries))
    written.append(
        write_json(
            out / "run_info.json",
            {
                "wall_time_s": result.wall_s,
                "real_time_factor": (
                    summary.duration_s / result.wall_s if result.wall_s > 0 else None
                ),
                "python": sys.version.split()[0],
                "platform": platform.platform(),
            },
        )
    )
    if cfg.output.figures:
        from hil_bridge import figures  # noqa: PLC0415  # matplotlib only when drawing

        series = {name: result.series.col(name) for name in result.series.index}
        title = (
            f"{cfg.name}: {cfg.controller}, {cfg.firmware} firmware, {cfg.actuators} actuators, "
            f"{cfg.mode}, β = {cfg.beta:g}"
        )
        written.extend(
            figures.run_figures(
                series, out, title, CONTROL_PERIOD_S, settle_s=cfg.settle_s, demand=result.demand
            )
        )
    return written


def _cell(v: float | None, width: int) -> str:
    text = "n/a" if v is None or not math.isfinite(v) else f"{v:.4f}"
    return f"{text:>{width}}"


def format_table(summary: RunSummary) -> str:
    """The short table ``tasr-fil run`` prints."""
    s = summary
    lines = [
        f"scenario {s.scenario}: {s.trajectory}, {s.controller} "
        f"({s.firmware} firmware, {s.actuators} actuators), "
        f"β = {s.beta:g}, {s.duration_s:g} s, {s.ticks} ticks, seed {s.seed}",
        "",
        f"{'RMS error':<24}{'x_e [m]':>10}{'y_e [m]':>10}{'z_e [m]':>10}{'θ_e [rad]':>11}",
    ]
    for label, r in (
        ("whole run", s.rms),
        (f"settled (t ≥ {s.settle_s:g} s)", s.rms_settled),
    ):
        cells = "".join(
            _cell(r[axis], w) for axis, w in (("x", 10), ("y", 10), ("z", 10), ("theta", 11))
        )
        lines.append(f"{label:<24}{cells}")
    lines.append("")
    lines.append(f"{'control':<24}{'peak |τ|':>10}{'limit':>10}{'saturated':>11}")
    for ch, unit in (("u", "N"), ("w", "N"), ("r", "N·m")):
        t = s.tau[ch]
        lines.append(
            f"{'τ' + ch + ' [' + unit + ']':<24}{t['peak_abs']:>10.3f}{t['limit']:>10.3f}"
            f"{100 * t['saturated_fraction']:>10.1f}%"
        )
    return "\n".join(lines)


def _fit(fits: bool, not_fitting: list[str]) -> str:
    return "fits" if fits else "DOES NOT FIT: " + ", ".join(not_fitting)


def format_timing(summary: RunSummary) -> str:
    """The timing-check lines ``tasr-fil run`` prints (empty for a run without links)."""
    t = summary.timing
    if t is None:
        return ""
    v = dataclasses.asdict(t.violations)
    lines = [
        "",
        "timing checks at 0.02 s (violations: " + ", ".join(f"{k} {n}" for k, n in v.items()) + ")",
    ]
    for name, f in t.freshness.items():
        lines.append(
            f"  {name:<10} age p50 {f.age_p50_us} µs, max {f.age_max_us} µs "
            f"(stale > {f.stale_limit_us} µs: {f.stale_ticks} ticks)"
        )
        if name == "fix" and f.age_p50_us is not None and f.age_p50_us >= CONTROL_PERIOD_US:
            # The fix of t_k reached the STM32 after its tick: the law runs a period behind.
            lines.append(
                "  fix        reaches the STM32 after its tick (age ≥ 20 ms): raise "
                "link.stm32_phase_us, or the UART's baud rate where it is over budget"
            )
    for direction, u in t.uart.items():
        lines.append(
            f"  UART {direction:<16} max {u.max_bytes_per_tick} B/tick of "
            f"{u.budget_bytes_per_tick} B; schedule {_fit(u.schedule_fits, u.does_not_fit)}; "
            f"over-budget ticks {u.over_budget_ticks}, dropped {u.dropped_bytes} B"
        )
    c = t.can
    lines.append(
        f"  CAN bus load max {100 * c.max_load:.1f}% mean {100 * c.mean_load:.1f}%; "
        f"schedule {_fit(c.schedule_fits, c.does_not_fit)}; "
        f"over-budget ticks {c.over_budget_ticks}"
    )
    d = t.deadline
    lines.append(f"  PWM deadline misses {d.pwm_deadline_misses} of {d.ticks_checked} ticks")
    if summary.realtime is not None:
        lines.extend(_realtime_lines(summary.realtime["timing"]))
    return "\n".join(lines)


def _realtime_lines(rt: dict[str, Any]) -> list[str]:
    """Wall-clock pacing of a real-time run: phase, lateness, missed periods, compute."""
    lines = [
        f"  real time: firmware phase {rt['stm32_phase_us']} µs ({rt['stm32_phase']}; world "
        f"tick p95 {rt['world_tick_p95_us']} µs over ticks 10-109); missed "
        f"periods {rt['missed_periods']} (counted as deadline violations)"
    ]
    for side in ("world", "stm32"):
        j = rt.get(side)
        if j is None:
            continue
        c = j["compute_us"]
        lines.append(
            f"  {side:<5} tick lateness p50/p99/max {j['lateness_p50_us']}/"
            f"{j['lateness_p99_us']}/{j['lateness_max_us']} µs, missed {j['missed_periods']}; "
            f"compute p50/p99 {c['p50']:.0f}/{c['p99']:.0f} µs"
        )
    host = rt.get("host")
    if host is not None:
        lines.append(
            f"  host: the run's processes {host['own_cpus']:.2f} CPUs, other work "
            f"{host['other_cpus']:.2f} CPUs of {host['cpus']} (a busy host delays the ticks)"
        )
    return lines
