"""Settings for the whole suite.

Hypothesis's per-example deadline is a wall-clock limit: on a loaded machine (the suite
runs beside other jobs) a slow example is not a failure, so no deadline is set; the
examples themselves still run to completion and every property is checked.

The C firmware's tests skip where their tools are missing (gcc and make, the ARM cross
compiler, QEMU); the end of the run says so in one line per kind, with the reason, so a
green run on a machine without them does not look like a run that exercised them.

A test that measures the wall clock across processes against fixed criteria (the QEMU
image in real time) runs alone: every test holds a shared lock on one file for the
session's workers while it runs, and :func:`suite_alone` takes it exclusively, so the other
worker waits between its tests rather than taking the CPUs the measured run needs.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from pathlib import Path

import pytest
from hypothesis import settings

# Derandomized: each property's examples come from a seed fixed per test, so two runs of
# the suite check the same examples and a failure repeats (HYPOTHESIS_PROFILE=explore
# draws new ones, to search further by hand).
settings.register_profile("tasr-fil", deadline=None, derandomize=True, database=None)
settings.register_profile("explore", deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "tasr-fil"))


def pytest_configure(config: pytest.Config) -> None:
    """Ctrl-C at its default for the commands the signal tests start, as from a terminal.

    A suite started in the background of a script (``pytest &``) inherits SIGINT ignored,
    and so would every process it starts: their Ctrl-C tests would see the run go on.
    """
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


class _SuiteLock:
    """This worker's hold on the session's lock file (one for all workers), on one file
    descriptor: shared for each test, exclusive inside :func:`suite_alone` (flock converts
    a hold in place, so a worker never waits on itself)."""

    def __init__(self, path: Path | None) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600) if path is not None else None
        self.shared = 0
        self.exclusive = 0

    def _set(self) -> None:
        if self.fd is None:
            return
        kind = fcntl.LOCK_EX if self.exclusive else fcntl.LOCK_SH if self.shared else None
        fcntl.flock(self.fd, fcntl.LOCK_UN if kind is None else kind)

    @contextlib.contextmanager
    def hold(self, *, exclusive: bool) -> Iterator[None]:
        attr = "exclusive" if exclusive else "shared"
        setattr(self, attr, getattr(self, attr) + 1)
        self._set()
        try:
            yield
        finally:
            setattr(self, attr, getattr(self, attr) - 1)
            self._set()


@pytest.fixture(scope="session")
def _suite_lock(tmp_path_factory: pytest.TempPathFactory) -> Iterator[_SuiteLock]:
    # under xdist the workers' base directories share a parent; one process needs no lock
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    lock = _SuiteLock(tmp_path_factory.getbasetemp().parent / "suite.lock" if worker else None)
    yield lock
    if lock.fd is not None:
        os.close(lock.fd)


@pytest.fixture(autouse=True)
def _beside_the_suite(_suite_lock: _SuiteLock) -> Iterator[None]:
    """Each test holds the suite's lock shared: it runs beside the other worker's tests."""
    with _suite_lock.hold(exclusive=False):
        yield


@pytest.fixture(scope="session")
def suite_alone(_suite_lock: _SuiteLock) -> Callable[[], AbstractContextManager[None]]:
    """A context manager in which no other test of the session runs (the lock exclusive)."""
    return lambda: _suite_lock.hold(exclusive=True)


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
