"""Writing a run's outputs: summary.json, the time series, figures, run_info.json."""

from __future__ import annotations

import json
import math
import platform
import sys
from pathlib import Path
from typing import Any

from firmware_py.signals import CONTROL_PERIOD_S
from hil_bridge import figures
from hil_bridge.closed_loop import RunResult
from hil_bridge.errors import BridgeError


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


def write_json(path: Path, obj: Any) -> Path:
    """Deterministic JSON (sorted keys, finite numbers) ending in a newline."""
    text = json.dumps(_finite_or_none(obj), indent=2, sort_keys=True, default=_json_default)
    path.write_text(text + "\n", encoding="utf-8")
    return path


def prepare_dir(out: Path) -> Path:
    """Create the output directory (refusing a path that is a file)."""
    if out.exists() and not out.is_dir():
        raise BridgeError(f"output path {out} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    return out


def write_run(result: RunResult, out: Path) -> list[Path]:
    """Write every output of one run into ``out``; return the paths written."""
    prepare_dir(out)
    scn = result.scenario
    written = [write_json(out / "summary.json", result.summary)]
    written.append(result.series.save(out / "timeseries", scn["output.timeseries"]))
    duration = result.summary["duration_s"]
    written.append(
        write_json(
            out / "run_info.json",
            {
                "wall_time_s": result.wall_s,
                "real_time_factor": duration / result.wall_s if result.wall_s > 0 else None,
                "python": sys.version.split()[0],
                "platform": platform.platform(),
            },
        )
    )
    if scn["output.figures"]:
        series = {name: result.series.col(name) for name in result.series.index}
        title = (
            f"{scn['name']}: {scn['controller']}, {scn['firmware']} firmware, {scn['mode']}, "
            f"β = {scn['beta']:g}"
        )
        written.extend(figures.run_figures(series, out, title, CONTROL_PERIOD_S))
    return written


def format_table(summary: dict[str, Any]) -> str:
    """The short table ``tasr-fil run`` prints."""
    lines = [
        f"scenario {summary['scenario']}: {summary['trajectory']}, {summary['controller']} "
        f"({summary['firmware']} firmware, {summary['actuators']} actuators), "
        f"β = {summary['beta']:g}, {summary['duration_s']:g} s, {summary['ticks']} ticks, "
        f"seed {summary['seed']}",
        "",
        f"{'RMS error':<24}{'x_e [m]':>10}{'y_e [m]':>10}{'z_e [m]':>10}{'θ_e [rad]':>11}",
    ]
    for label, key in (
        ("whole run", "rms"),
        (f"settled (t ≥ {summary['settle_s']:g} s)", "rms_settled"),
    ):
        r = summary[key]
        cells = [
            f"{'n/a' if v is None or not math.isfinite(v) else f'{v:.4f}':>{w}}"
            for v, w in ((r["x"], 10), (r["y"], 10), (r["z"], 10), (r["theta"], 11))
        ]
        lines.append(f"{label:<24}{''.join(cells)}")
    lines.append("")
    lines.append(f"{'control':<24}{'peak |τ|':>10}{'limit':>10}{'saturated':>11}")
    for ch, unit in (("u", "N"), ("w", "N"), ("r", "N·m")):
        t = summary["tau"][ch]
        lines.append(
            f"{'τ' + ch + ' [' + unit + ']':<24}{t['peak_abs']:>10.3f}{t['limit']:>10.3f}"
            f"{100 * t['saturated_fraction']:>10.1f}%"
        )
    return "\n".join(lines)


def format_timing(summary: dict[str, Any]) -> str:
    """The timing-check lines ``tasr-fil run`` prints after a firmware-in-the-loop run."""
    t = summary["timing"]
    v = t["violations"]
    lines = [
        "",
        "timing checks at 0.02 s (violations: " + ", ".join(f"{k} {n}" for k, n in v.items()) + ")",
    ]
    for name, f in t["freshness"].items():
        lines.append(
            f"  {name:<10} age p50 {f['age_p50_us']} µs, max {f['age_max_us']} µs "
            f"(stale > {f['stale_limit_us']} µs: {f['stale_ticks']} ticks)"
        )
    for direction, u in t["uart"].items():
        fit = (
            "fits"
            if u.get("schedule_fits", True)
            else "DOES NOT FIT: " + ", ".join(u.get("does_not_fit", []))
        )
        lines.append(
            f"  UART {direction:<16} max {u['max_bytes_per_tick']} B/tick of "
            f"{u['budget_bytes_per_tick']} B; schedule {fit}; over-budget ticks "
            f"{u['over_budget_ticks']}, dropped {u['dropped_bytes']} B"
        )
    c = t["can"]
    fit = (
        "fits"
        if c.get("schedule_fits", True)
        else "DOES NOT FIT: " + ", ".join(c.get("does_not_fit", []))
    )
    lines.append(
        f"  CAN bus load max {100 * c['max_load']:.1f}% mean {100 * c['mean_load']:.1f}%; "
        f"schedule {fit}; over-budget ticks {c['over_budget_ticks']}"
    )
    d = t["deadline"]
    lines.append(f"  PWM deadline misses {d['pwm_deadline_misses']} of {d['ticks_checked']} ticks")
    return "\n".join(lines)
