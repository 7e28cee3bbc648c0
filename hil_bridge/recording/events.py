"""What the run's ``/log`` says: firmware state changes, stale inputs, injected CAN faults.

Detected from what every run mode records (each tick's firmware state and input ages;
the frames of the bus), as ``foxglove.Log`` messages. :func:`firmware_events` is a pure
step function on an explicit :class:`EventState`, so both modes and the tests drive it
the same way.

Levels: a change into FAILSAFE is ERROR, with the inputs past their failsafe limit; a
change into DEGRADED or back to BOOT (disarmed) and an input going stale while armed are
WARNING; other
changes and an input fresh again are INFO; an injected CAN fault is WARNING.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from hil_bridge.recording.foxglove_messages import log_message
from hil_bridge.recording.schemas import AGES
from protocols.can_codec import load_database

if TYPE_CHECKING:
    from hil_bridge.ports.can_faults import BusFrame

__all__ = ["FIRMWARE_NODE", "EventState", "Freshness", "can_fault_events", "firmware_events"]

FIRMWARE_NODE = "stm32"  # foxglove.Log name of the firmware's events
BUS_NODE = "can"  # of the bus's
ARMED_STATES = ("ARMED", "TRACKING", "DEGRADED")  # states in which the firmware checks its inputs
_NO_STALE = (False,) * len(AGES)


@dataclass(frozen=True, slots=True)
class Freshness:
    """The firmware's input age limits [µs], per input (reference, fix, yaw, depth)."""

    stale_us: tuple[int, ...]
    failsafe_us: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class EventState:
    """The last tick's firmware state (None before the first) and which inputs were stale."""

    state: str | None = None
    stale: tuple[bool, ...] = _NO_STALE


def _age_text(age: int | None) -> str:
    return "none received" if age is None else f"{age} µs old"


def _checked(state: str, ages: Sequence[int | None]) -> Iterable[tuple[int, int | None]]:
    # the reference stream only matters while tracking (the firmware's own rule)
    for i, age in enumerate(ages):
        if i == 0 and state not in ("TRACKING", "DEGRADED"):
            continue
        yield i, age


def _failsafe_reasons(prev: str | None, ages: Sequence[int | None], limits: Freshness) -> str:
    reasons = [
        f"{AGES[i]} {_age_text(age)} (failsafe limit {limits.failsafe_us[i]} µs)"
        for i, age in _checked(prev or "", ages)
        if age is None or age > limits.failsafe_us[i]
    ]
    return ": " + ", ".join(reasons) if reasons else ""


def firmware_events(
    prev: EventState,
    t_ns: int,
    state: str,
    ages_us: Sequence[int | None] | None = None,
    limits: Freshness | None = None,
) -> tuple[EventState, list[dict[str, Any]]]:
    """The log messages of one tick, and the state for the next one.

    ``state`` is the firmware state after the tick, ``ages_us`` the ages of its inputs
    at the tick (None when not observed: only state changes are then reported).
    """
    logs: list[dict[str, Any]] = []
    if state != prev.state:
        if prev.state is None:
            text = f"firmware in {state} after its first tick"
            logs.append(log_message(t_ns, "INFO", text, FIRMWARE_NODE))
        elif state == "FAILSAFE":
            why = _failsafe_reasons(prev.state, ages_us, limits) if ages_us and limits else ""
            text = f"firmware {prev.state} → FAILSAFE{why}"
            logs.append(log_message(t_ns, "ERROR", text, FIRMWARE_NODE))
        elif state == "BOOT":
            text = f"firmware {prev.state} → BOOT (disarmed)"
            logs.append(log_message(t_ns, "WARNING", text, FIRMWARE_NODE))
        elif state == "DEGRADED":  # a sensor input lost: holding depth and heading
            text = f"firmware {prev.state} → DEGRADED (a sensor input lost)"
            logs.append(log_message(t_ns, "WARNING", text, FIRMWARE_NODE))
        else:
            text = f"firmware {prev.state} → {state}"
            logs.append(log_message(t_ns, "INFO", text, FIRMWARE_NODE))
    if state not in ARMED_STATES or ages_us is None or limits is None:
        return EventState(state, _NO_STALE), logs
    stale = list(_NO_STALE)
    for i, age in _checked(state, ages_us):
        limit = limits.stale_us[i]
        stale[i] = age is None or age > limit
        if stale[i] and not prev.stale[i]:
            text = f"{AGES[i]} input stale: {_age_text(age)} (limit {limit} µs)"
            logs.append(log_message(t_ns, "WARNING", text, FIRMWARE_NODE))
        elif prev.stale[i] and not stale[i]:
            text = f"{AGES[i]} input fresh again: {_age_text(age)}"
            logs.append(log_message(t_ns, "INFO", text, FIRMWARE_NODE))
    return EventState(state, tuple(stale)), logs


def can_fault_events(frames: Iterable[BusFrame]) -> list[dict[str, Any]]:
    """One WARNING per frame an injected fault acted on, at its end of frame."""
    by_id = load_database().by_id
    logs = []
    for f in frames:
        if not f.faults:
            continue
        layout = by_id.get(f.arbitration_id)
        name = f" {layout.name}" if layout is not None else ""
        text = f"CAN 0x{f.arbitration_id:03X}{name} from {f.sender}: {', '.join(f.faults)}"
        logs.append(log_message(f.end_ns, "WARNING", text, BUS_NODE))
    return logs
