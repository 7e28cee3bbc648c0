"""``tasr-fil run SCENARIO [--set key=value ...] [--fault F ...] [--out DIR] [--quiet]``: one run.

The scenario's ``mode`` chooses the runner from :data:`MODES` (in process, lockstep
firmware-in-the-loop, real time); only the chosen mode's module is imported. The output
directory is checked before the run is computed; the run's files go into it under fixed
names (``summary.json``, ``timeseries.npz``, ``run.mcap`` ...). Exit 3 when a fatal timing
check (``timing.fatal``) fails, after the outputs are written.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from hil_bridge import config, outputs
from hil_bridge.commands._args import (
    add_faults,
    add_scenario,
    add_state,
    default_out,
    load_scenario,
)

if TYPE_CHECKING:
    from hil_bridge.config import Config
    from hil_bridge.summary import RunResult

ProgressFn = Callable[[int, int], None]
PROGRESS_MIN_S = 20.0  # [s] simulated: shorter runs show no progress display
EXIT_FATAL_TIMING = 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Scenario, overrides, output directory, --quiet."""
    add_scenario(parser)
    add_faults(parser)
    parser.add_argument(
        "--out", type=Path, default=None, help="output directory (default: runs/<scenario name>)"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress display")
    add_state(parser)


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


@dataclass(frozen=True, slots=True)
class ModeOutcome:
    """What a mode's run gave: the run, its fatal timing violations, the files it wrote."""

    run: RunResult
    fatal: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)


def _inprocess(cfg: Config, progress: ProgressFn | None, out: Path) -> ModeOutcome:
    from hil_bridge.modes import inprocess  # noqa: PLC0415  # only the chosen mode is loaded

    return ModeOutcome(inprocess.run(cfg, progress))


def _lockstep(cfg: Config, progress: ProgressFn | None, out: Path) -> ModeOutcome:
    from hil_bridge.modes import lockstep  # noqa: PLC0415

    res = lockstep.run(cfg, progress, out)
    o = res.outputs
    files = [p for p in (o.mcap, o.tlog, o.candump) if p is not None]
    return ModeOutcome(res.run, list(res.fatal_violations), files)


def _realtime(cfg: Config, progress: ProgressFn | None, out: Path) -> ModeOutcome:
    from hil_bridge.modes import realtime  # noqa: PLC0415  # multiprocessing, ptys, the hub

    res = realtime.run(cfg, progress, out)
    return ModeOutcome(res.run, list(res.fatal_violations), list(res.files))


ModeRunner = Callable[["Config", "ProgressFn | None", Path], ModeOutcome]

# the config's ``mode`` → its runner
MODES: dict[str, ModeRunner] = {
    "inprocess": _inprocess,
    "lockstep": _lockstep,
    "realtime": _realtime,
}


def run(args: argparse.Namespace) -> int:
    """Load, check the output directory, run, write, print."""
    cfg = load_scenario(args)
    out: Path = args.out if args.out is not None else default_out(cfg)
    outputs.prepare_dir(out)  # refused before the run, not after it
    long_run = config.run_duration_s(cfg) > PROGRESS_MIN_S
    progress = Progress(cfg.name, enabled=not args.quiet and long_run)
    outcome = MODES[cfg.mode](cfg, progress, out)
    result = outcome.run
    written = outputs.write_run(result, out) + outcome.files
    summary = result.summary
    print(outputs.format_table(summary))
    rtf = summary.duration_s / result.wall_s if result.wall_s > 0 else float("inf")
    print(
        f"\nwall time {result.wall_s:.2f} s ({rtf:.0f}× real time); wrote {len(written)} "
        f"files to {out}/"
    )
    for path in written:
        print(f"  {path.name}")
    if summary.timing is not None:
        print(outputs.format_timing(summary))
    if outcome.fatal:
        print(
            f"tasr-fil run: fatal timing violation: {'; '.join(outcome.fatal)} "
            f"(outputs written to {out}/)",
            file=sys.stderr,
        )
        return EXIT_FATAL_TIMING
    return 0
