"""``tasr-fil run SCENARIO [--set key=value ...] [--out DIR]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil_bridge import closed_loop, fil, outputs, realtime, scenario


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Scenario, overrides and output directory."""
    parser.add_argument(
        "scenario", help=f"built-in name ({', '.join(scenario.builtin_names())}) or a TOML file"
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one scenario parameter (repeatable); see `tasr-fil params`",
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="output directory (default: runs/<scenario name>)"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress display")


class Progress:
    """A one-line progress display on stderr for runs longer than a few seconds."""

    def __init__(self, label: str, enabled: bool) -> None:
        self.label = label
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.last_pct = -1

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        pct = 100 * done // total
        if pct == self.last_pct or (not self.tty and pct % 25 and done != total):
            return
        self.last_pct = pct
        end = "\r" if self.tty and done != total else "\n"
        print(f"{self.label}: {pct:3d}% ({done}/{total} ticks)", end=end, file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    """Load, run, write, print."""
    scn = scenario.load(args.scenario).with_overrides(args.overrides)
    out: Path = args.out if args.out is not None else Path("runs") / str(scn["name"])
    outputs.prepare_dir(out)
    planner_ticks = closed_loop.make_planner(scn).tick_count
    progress = Progress(str(scn["name"]), enabled=not args.quiet and planner_ticks > 1000)
    mode = scn["mode"]
    fatal: list[str] = []
    if mode == "inprocess":
        result = closed_loop.run(scn, progress)
        written = outputs.write_run(result, out)
    elif mode == "lockstep":
        fr = fil.run(scn, progress, out)
        result, fatal = fr.run, fr.fatal_violations
        written = outputs.write_run(result, out)
        written += [p for p in (fr.outputs.mcap, fr.outputs.tlog, fr.outputs.candump) if p]
    else:
        rr = realtime.run(scn, progress, out)
        result, fatal = rr.run, rr.fatal_violations
        written = outputs.write_run(result, out) + rr.files
    print(outputs.format_table(result.summary))
    rtf = result.summary["duration_s"] / result.wall_s if result.wall_s > 0 else float("inf")
    print(
        f"\nwall time {result.wall_s:.2f} s ({rtf:.0f}× real time); wrote {len(written)} "
        f"files to {out}/"
    )
    for path in written:
        print(f"  {path.name}")
    if "timing" in result.summary:
        print(outputs.format_timing(result.summary))
    if fatal:
        for line in fatal:
            print(f"fatal timing violation: {line}", file=sys.stderr)
        return 3
    return 0
