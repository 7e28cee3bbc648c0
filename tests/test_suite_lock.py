"""The suite's lock (tests/conftest.py): tests beside each other, a measured run alone."""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.conftest import _SuiteLock


def _can_take(lock: _SuiteLock, kind: int) -> bool:
    """Whether ``kind`` could be taken on ``lock``'s descriptor now, without waiting."""
    assert lock.fd is not None
    try:
        fcntl.flock(lock.fd, kind | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    fcntl.flock(lock.fd, fcntl.LOCK_UN)
    return True


@pytest.fixture
def pair(tmp_path: Path) -> Iterator[tuple[_SuiteLock, _SuiteLock]]:
    """Two workers' holds on one lock file."""
    path = tmp_path / "suite.lock"
    a, b = _SuiteLock(path), _SuiteLock(path)
    yield a, b
    for lock in (a, b):
        assert lock.fd is not None
        os.close(lock.fd)


def test_two_tests_hold_it_together(pair: tuple[_SuiteLock, _SuiteLock]) -> None:
    a, b = pair
    with a.hold(exclusive=False):
        assert _can_take(b, fcntl.LOCK_SH)
        assert not _can_take(b, fcntl.LOCK_EX)  # a run alone waits for the test to end
    assert _can_take(b, fcntl.LOCK_EX)


def test_a_run_alone_keeps_every_other_test_out(pair: tuple[_SuiteLock, _SuiteLock]) -> None:
    a, b = pair
    with a.hold(exclusive=False):  # the test whose fixture runs alone
        with a.hold(exclusive=True):  # its own shared hold converted: no wait on itself
            assert not _can_take(b, fcntl.LOCK_SH)
        # back to the test's shared hold: the other worker's tests run again
        assert _can_take(b, fcntl.LOCK_SH) and not _can_take(b, fcntl.LOCK_EX)
    assert _can_take(b, fcntl.LOCK_EX)


def test_one_process_needs_no_lock() -> None:
    lock = _SuiteLock(None)
    with lock.hold(exclusive=False), lock.hold(exclusive=True):
        assert lock.fd is None
