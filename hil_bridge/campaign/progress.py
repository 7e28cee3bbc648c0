"""The campaign's progress bar: runs done of total, runs per second, ETA, failures as they come."""

from __future__ import annotations

import sys
from collections import Counter
from collections.abc import Mapping
from typing import Any, TextIO

from tqdm import tqdm

NON_TTY_INTERVAL_S = 10.0  # [s] between lines when stderr is a file or a pipe


class ProgressBar:
    """A tqdm bar on stderr counting rows by outcome (passed, failed, error, lost)."""

    def __init__(
        self, total: int, skipped: int, enabled: bool, stream: TextIO | None = None
    ) -> None:
        out = stream if stream is not None else sys.stderr
        tty = out.isatty()
        self.out = out
        self.enabled = enabled
        self.counts: Counter[str] = Counter()
        self.bar = tqdm(
            total=total,
            initial=0,
            unit="run",
            desc="campaign",
            file=out,
            disable=not enabled,
            dynamic_ncols=tty,
            mininterval=0.2 if tty else NON_TTY_INTERVAL_S,
            smoothing=0.1,
        )
        if skipped:
            self.note(f"{skipped} rows already in the table: skipped")

    def row(self, row: Mapping[str, Any]) -> None:
        """Count one finished row."""
        self.counts[outcome(row)] += 1
        c = self.counts
        self.bar.set_postfix_str(
            f"passed {c['passed']}, failed {c['failed']}, errors {c['error']}, lost {c['lost']}",
            refresh=False,
        )
        self.bar.update(1)

    def note(self, text: str) -> None:
        """A line above the bar (none when the bar is off)."""
        if self.enabled:
            self.bar.write(text, file=self.out)

    def close(self) -> None:
        """Finish the bar."""
        self.bar.close()


def outcome(row: Mapping[str, Any]) -> str:
    """passed, failed (a criterion false or unknown), error (the run raised) or lost.

    A run that raised passes only where its criteria judge such a run and hold (a catalogue
    axis's crash rehearsal, whose documented reaction is the stop).
    """
    status = row.get("status")
    if status == "lost":
        return "lost"
    if row.get("passed") is True:
        return "passed"
    return "error" if status == "error" else "failed"
