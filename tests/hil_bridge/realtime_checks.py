"""The precondition of a real-time test's firmware assertions: the machine kept up.

A real-time run on a loaded machine can miss periods (a tick that starts more than 20 ms
late); a firmware tick 100 ms late trips its watchdog and resets it to BOOT, as it would on
the robot. What the firmware then does is right, but it is not what a test of, say, the
ground station's commands is about: such a test skips, naming what it measured (the
missed periods and the host's other work beside the run, ``realtime.timing.host``).
"""

from __future__ import annotations

import os
from typing import Any

import pytest


def skip_if_starved(summary: dict[str, Any]) -> None:
    """Skip the calling test when the run missed periods, with the measured counts."""
    timing = summary["realtime"]["timing"]
    missed = timing["missed_periods"]
    if missed:
        stm32 = timing.get("stm32") or {}
        host = timing.get("host") or {}
        other = host.get("other_cpus")
        pytest.skip(
            f"real-time run starved by the machine: {missed} missed periods (world "
            f"{timing['world'].get('missed_periods')}, firmware {stm32.get('missed_periods')}); "
            f"the host's other work beside it {other if other is not None else 'unknown'} "
            f"CPUs of {os.cpu_count()}: the machine's load: no issue removes this skip"
        )
