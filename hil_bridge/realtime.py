"""Real-time mode: firmware and plant in separate processes, paced by the wall clock."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hil_bridge.closed_loop import RunResult
from hil_bridge.errors import BridgeError
from hil_bridge.scenario import Scenario


@dataclass
class RealtimeResult:
    """A real-time run."""

    run: RunResult
    fatal_violations: list[str]
    files: list[Path]


def run(
    scn: Scenario, progress: Callable[[int, int], None] | None = None, out_dir: Path | None = None
) -> RealtimeResult:
    """Run the scenario in real time."""
    raise BridgeError("mode = 'realtime' is being built: use mode = 'lockstep'")
