"""What each injected fault did: the ``faults`` records of summary.json.

A record is judged against the fault's catalogue entry from two things every mode has:
the firmware's state at each tick and its detections (``FirmwareApp.detections``: time,
check, subject, state). A fault is *detected* when a detection names one of the entry's
subjects (an entry naming none: any detection) at or after the fault's start, no later
than 0.5 s after its end; *detected_by* is that first detection's check and
*detect_latency_s* its delay. *state_after* is the most severe state the firmware went
through from the start to 0.5 s after the end (TRACKING < ARMED < DEGRADED < BOOT <
FAILSAFE). The reaction is *as_expected* when the state is the documented one, the fault
was detected exactly when the entry says it is detectable (or, for a random fault the
checks see only when it hits certain frames, at most then), by one of its checks, and
within its latency bound.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from hil_bridge.faults.model import STATE_SEVERITY, US_PER_S, Entry, FaultSpec

REACTION_MARGIN_US = 500_000  # [µs] after a fault's end its reaction still counts


@dataclass(frozen=True, slots=True)
class Detection:
    """One detection of the firmware, as the records read it (any mode)."""

    t_us: int  # [µs]
    check: str
    subject: str
    state: str  # the firmware state it led to


@dataclass
class FaultRecord:
    """One injected fault in summary.json (see the module doc)."""

    target: str
    kind: str
    origin: str  # fault[i], --fault, a faults.* key, gcs
    start_s: float  # [s]
    end_s: float  # [s] the window's end (the run's end for a fault lasting to the end)
    params: dict[str, Any] = field(default_factory=dict)
    detected: bool = False
    detected_by: str | None = None
    detect_latency_s: float | None = None  # [s]
    state_after: str = ""
    expected: str = ""
    as_expected: bool = False


def detections_of(apps: Iterable[Any]) -> list[Detection]:
    """The detections of firmware apps (a reset starts a fresh app: every one, in order)."""
    out: list[Detection] = []
    for app in apps:
        for d in getattr(app, "detections", ()):
            state = d.state.name if hasattr(d.state, "name") else str(d.state)
            out.append(Detection(int(d.t_us), str(d.check), str(d.subject), state))
    return sorted(out, key=lambda d: d.t_us)


def fault_record(  # noqa: PLR0917  # one applied fault's facts, in the order applied_windows gives
    spec: FaultSpec,
    entry: Entry,
    start_us: int,
    end_us: int,
    origin: str,
    states: Sequence[tuple[int, str]],
    detections: Sequence[Detection],
) -> FaultRecord:
    """The record of one fault from the run's per-tick states and its detections."""
    horizon = end_us + REACTION_MARGIN_US
    reaction = entry.reaction
    subjects = set(reaction.subjects)
    found = next(
        (
            d
            for d in detections
            if start_us <= d.t_us <= horizon and (not subjects or d.subject in subjects)
        ),
        None,
    )
    seen = [s for t, s in states if start_us <= t <= horizon] or [s for _, s in states[-1:]]
    state = max(seen, key=_severity) if seen else ""
    latency = None if found is None else (found.t_us - start_us) / US_PER_S
    detected = found is not None
    ok = state == reaction.state and (
        detected == bool(reaction.checks) or (reaction.optional and not detected)
    )
    if detected and reaction.checks:
        assert found is not None
        ok = ok and found.check in reaction.checks
        if reaction.within_s is not None and latency is not None:
            ok = ok and latency <= reaction.within_s
    return FaultRecord(
        target=spec.target,
        kind=spec.kind,
        origin=origin,
        start_s=start_us / US_PER_S,
        end_s=end_us / US_PER_S,
        params={k: list(v) if isinstance(v, tuple) else v for k, v in spec.params},
        detected=detected,
        detected_by=None if found is None else found.check,
        detect_latency_s=latency,
        state_after=state,
        expected=reaction.text(),
        as_expected=ok,
    )


def _severity(state: str) -> int:
    return STATE_SEVERITY.index(state) if state in STATE_SEVERITY else -1


def fault_records(
    applied: Iterable[tuple[FaultSpec, Entry, int, int, str]],
    states: Sequence[tuple[int, str]],
    detections: Sequence[Detection],
) -> list[FaultRecord]:
    """One record per applied fault: (spec, entry, start [µs], end [µs], origin)."""
    return [
        fault_record(spec, entry, start, end, origin, states, detections)
        for spec, entry, start, end, origin in applied
    ]


__all__ = [
    "REACTION_MARGIN_US",
    "Detection",
    "FaultRecord",
    "detections_of",
    "fault_record",
    "fault_records",
]
