"""Settings for the whole suite.

Hypothesis's per-example deadline is a wall-clock limit: on a loaded machine (the suite
runs beside other jobs) a slow example is not a failure, so no deadline is set; the
examples themselves still run to completion and every property is checked.

The C firmware's tests skip where their tools are missing (gcc and make, the ARM cross
compiler, QEMU); the end of the run says so in one line per kind, with the reason, so a
green run on a machine without them does not look like a run that exercised them.
"""

from __future__ import annotations

import signal
from collections import Counter

import pytest
from hypothesis import settings

settings.register_profile("tasr-fil", deadline=None)
settings.load_profile("tasr-fil")


def pytest_configure(config: pytest.Config) -> None:
    """Ctrl-C at its default for the commands the signal tests start, as from a terminal.

    A suite started in the background of a script (``pytest &``) inherits SIGINT ignored,
    and so would every process it starts: their Ctrl-C tests would see the run go on.
    """
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


TOOL_SKIPS = ("C firmware tests skipped", "STM32 cross-build tests skipped", "QEMU tests skipped")


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """One line per kind of tool-dependent test that was skipped, with why."""
    reasons: Counter[str] = Counter()
    for report in terminalreporter.stats.get("skipped", []):
        longrepr = report.longrepr
        reason = longrepr[2] if isinstance(longrepr, tuple) else str(longrepr)
        reason = reason.removeprefix("Skipped: ")
        if reason.startswith(TOOL_SKIPS):
            reasons[reason] += 1
    for reason, n in sorted(reasons.items()):
        terminalreporter.write_line(f"{reason} ({n} tests)")
