"""``tasr-fil faults``: the fault catalogue, and the fault matrix of a scenario.

- ``tasr-fil faults --list [--json | --markdown]``: every catalogue entry with its
  parameters, modes, MAV_CMD_INJECT_FAILURE unit and type, and the firmware's documented
  reaction (``--markdown`` is docs/faults.md);
- ``tasr-fil faults SCENARIO [--set k=v ...] [--only PATTERN] [--start S] [--out DIR]``:
  a fault-free baseline, then every entry (or those matching the glob) injected at
  ``--start`` for its test window, one lockstep run each on every core; writes matrix.json,
  matrix.md, matrix.png; exit 1 when an entry does not react as documented.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from hil_bridge.commands._args import add_overrides, default_out

if TYPE_CHECKING:
    from hil_bridge.config import Config
    from hil_bridge.faults.matrix import MatrixJob, MatrixRow
    from hil_bridge.summary import RunResult

EXIT_NOT_AS_DOCUMENTED = 1
DEFAULT_START_S = 20.0  # [s] faults start once the start-up transient is over (settle_s)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--list, or a scenario and the matrix's options."""
    parser.add_argument(
        "scenario", nargs="?", help="built-in name or a TOML file: run the fault matrix on it"
    )
    add_overrides(parser)
    parser.add_argument("--list", action="store_true", help="print the fault catalogue")
    fmt = parser.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help="with --list: as JSON")
    fmt.add_argument("--markdown", action="store_true", help="with --list: docs/faults.md")
    parser.add_argument(
        "--only", metavar="PATTERN", help="run only the entries whose target:kind match the glob"
    )
    parser.add_argument(
        "--start",
        type=float,
        default=None,
        metavar="S",
        help=f"when each fault starts [s] (default {DEFAULT_START_S:g} s, or a third of a "
        "shorter run)",
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="output directory (default: runs/<name>/faults)"
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: every core)"
    )
    parser.add_argument("--quiet", action="store_true", help="no per-entry lines")


def run(args: argparse.Namespace) -> int:
    """List the catalogue, or run the matrix."""
    if args.list:
        from hil_bridge.faults import listing  # noqa: PLC0415

        if args.json:
            text = listing.catalogue_json()
        elif args.markdown:
            text = listing.catalogue_markdown()
        else:
            text = listing.catalogue_text()
        sys.stdout.write(text)
        return 0
    if args.scenario is None:
        args.parser.error("give a SCENARIO to run the fault matrix on, or --list")
    if args.workers is not None and args.workers < 1:
        args.parser.error(f"--workers {args.workers}: at least 1")
    return _matrix(args)


def _matrix(args: argparse.Namespace) -> int:
    from hil_bridge import config, outputs  # noqa: PLC0415
    from hil_bridge.errors import ScenarioError  # noqa: PLC0415
    from hil_bridge.faults import matrix  # noqa: PLC0415
    from hil_bridge.faults.catalogue import TRACKING_LATENCY_S  # noqa: PLC0415

    cfg = config.load(args.scenario).with_overrides(args.overrides)
    if cfg.mode != "lockstep":
        raise ScenarioError("mode", cfg.mode, "'lockstep': the fault matrix runs in lockstep")
    if cfg.fault:
        raise ScenarioError(
            "fault", "(tables)", "none: the matrix injects one catalogue fault per run"
        )
    out: Path = args.out if args.out is not None else default_out(cfg) / "faults"
    outputs.prepare_dir(out)
    duration = config.run_duration_s(cfg)
    start = args.start if args.start is not None else min(DEFAULT_START_S, duration / 3)
    if not 0.0 <= start < duration:
        raise ScenarioError("--start", start, f"a time in [0, {duration:g}) s (the run)")
    entries = matrix.select(args.only)
    base = config.replace_values(cfg, **{"output.figures": False, "output.mcap": False})
    baseline_dir = out / "baseline"
    baseline = _baseline(cfg, baseline_dir)
    final = _final_error(baseline, duration)
    recordings = {"tlog": baseline_dir / "run.tlog", "log": baseline_dir / "run.log"}
    jobs = matrix.jobs(base, entries, start, final, recordings)
    rows = matrix.map_runs(run_job, jobs, args.workers)
    meta = {
        "scenario": cfg.name,
        "source": cfg.source,
        "seed": cfg.seed,
        "duration_s": duration,
        "start_s": start,
        "baseline_final_m": final,
        "latency_bound_s": TRACKING_LATENCY_S,
    }
    written = matrix.write(out, meta, rows, TRACKING_LATENCY_S)
    bad = [r for r in rows if not r.as_expected]
    if not args.quiet:
        for r in rows:
            mark = "ok " if r.as_expected else "NOT"
            lat = "" if r.detect_latency_s is None else f" in {r.detect_latency_s:.3f} s"
            by = f"detected by {r.detected_by}{lat}" if r.detected else "not detected"
            print(f"{mark} {r.entry:28s} {r.state_after or r.error:9s} {by}")
    print(
        f"fault matrix of {cfg.name}: {len(rows) - len(bad)} of {len(rows)} entries reacted "
        f"as documented; wrote {', '.join(p.name for p in written)} to {out}/"
    )
    return EXIT_NOT_AS_DOCUMENTED if bad else 0


def _baseline(cfg: Config, out: Path) -> RunResult:
    """The fault-free run, recorded (its tlog and candump log feed the replay faults)."""
    from hil_bridge import config  # noqa: PLC0415
    from hil_bridge.modes import lockstep  # noqa: PLC0415

    out.mkdir(parents=True, exist_ok=True)
    quiet = config.replace_values(cfg, **{"output.figures": False, "output.mcap": True})
    return lockstep.run(quiet, None, out).run


def _final_error(result: RunResult, duration_s: float) -> float:
    """[m] the largest position error over the run's last second."""
    from hil_bridge.faults.matrix import FINAL_WINDOW_S  # noqa: PLC0415

    ts = result.series
    t, e = ts.col("t_s"), _position_error(result)
    return float(max((v for tv, v in zip(t, e, strict=True) if tv >= duration_s - FINAL_WINDOW_S),
                     default=0.0))  # fmt: skip


def _position_error(result: RunResult) -> list[float]:
    ts = result.series
    xs, ys, zs = ts.col("x_e"), ts.col("y_e"), ts.col("z_e")
    return [math.sqrt(x * x + y * y + z * z) for x, y, z in zip(xs, ys, zs, strict=True)]


def run_job(job: MatrixJob) -> MatrixRow:
    """One matrix entry: its lockstep run and what the firmware did (never raises: a failed
    run is a row naming what it raised)."""
    from hil_bridge.errors import RunAborted  # noqa: PLC0415
    from hil_bridge.faults.catalogue import BY_NAME  # noqa: PLC0415
    from hil_bridge.faults.matrix import (  # noqa: PLC0415
        FINAL_WINDOW_S,
        RECOVERED_FACTOR,
        RECOVERED_FLOOR_M,
        MatrixRow,
        as_documented,
    )
    from hil_bridge.modes import lockstep  # noqa: PLC0415

    entry = BY_NAME[job.entry]
    row = MatrixRow(
        job.entry, entry.target, entry.kind, job.start_s, job.end_s, entry.reaction.text()
    )
    try:
        res = lockstep.run(job.cfg)
    except RunAborted as exc:  # the emulator's own crash rehearsal stops the run on purpose
        row.as_expected = as_documented(entry, None, aborted=True)
        row.state_after = "(stopped)"
        row.error = "" if row.as_expected else str(exc)
        return row
    except Exception as exc:  # a failed run is this entry's finding, not the matrix's end
        row.error = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        return row
    rec = next(r for r in res.run.summary.faults if r.origin.startswith("fault["))
    row.detected, row.detected_by = rec.detected, rec.detected_by
    row.detect_latency_s, row.state_after = rec.detect_latency_s, rec.state_after
    row.as_expected = as_documented(entry, rec.as_expected, aborted=False)
    row.final_state = res.rig.app.state.name
    t = res.run.series.col("t_s")
    err = _position_error(res.run)
    after = [e for tv, e in zip(t, err, strict=True) if tv >= job.start_s]
    row.worst_error_m = max(after) if after else None
    if job.end_s is not None and job.end_s < t[-1]:
        last = [e for tv, e in zip(t, err, strict=True) if tv >= t[-1] - FINAL_WINDOW_S]
        limit = max(RECOVERED_FLOOR_M, RECOVERED_FACTOR * job.baseline_final_m)
        row.recovered = row.final_state == "TRACKING" and max(last) <= limit
    return row
