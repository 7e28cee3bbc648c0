"""The fault model: a catalogue entry's declarations and one scheduled fault.

A fault is a pure schedule: target, kind, a window [start, end) in simulated time and the
kind's parameters (:class:`FaultSpec`). What a target × kind does, which parameters it
takes and how the firmware is expected to react is declared once, in its catalogue entry
(:class:`Entry`, :mod:`hil_bridge.faults.catalogue`); the injector that applies it lives
on the emulator's side of the firmware's HAL (:mod:`hil_bridge.faults.injectors`).

Nothing here imports the run machinery: the scenario configuration validates ``[[fault]]``
tables against these declarations, and ``tasr-fil params`` prints them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, TypeGuard

US_PER_S = 1_000_000  # [µs/s]

# The firmware states a reaction names, from the least to the most severe (the record of
# a fault reports the most severe one the firmware went through while it acted).
STATE_SEVERITY = ("TRACKING", "ARMED", "DEGRADED", "BOOT", "FAILSAFE")

FaultValue = bool | int | float | str | tuple[Any, ...]


@dataclass(frozen=True, slots=True)
class FaultParam:
    """One kind-specific parameter of a catalogue entry (type, default, range, unit)."""

    name: str
    kind: type  # float, int, str or tuple (a list of ``length`` numbers)
    default: FaultValue | None  # None: required
    description: str
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    length: int = 0  # tuple only: how many numbers (0: any number, at least one)
    integers: bool = False  # tuple only: the numbers are integers

    def allowed(self) -> str:
        """What is allowed, in words."""
        rng = _range_text(self.minimum, self.maximum)
        unit = f" [{self.unit}]" if self.unit else ""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind is tuple:
            what = "integers" if self.integers else "numbers"
            count = f"{self.length} {what}" if self.length else f"1 to 64 {what}"
            return f"a list of {count}{rng}{unit}"
        if self.kind is str:
            return "a string" + (" (a file path)" if self.name == "file" else "")
        name = {float: "a number", int: "an integer", bool: "true or false"}[self.kind]
        return f"{name}{rng}{unit}"

    def check(self, value: object) -> FaultValue:
        """The value in its declared type; raises ``ValueError`` with :meth:`allowed`."""
        if self.kind is bool and isinstance(value, bool):
            return value
        if self.kind is str and isinstance(value, str):
            if self.choices and value not in self.choices:
                raise ValueError(self.allowed())
            if self.name == "file" and not value:
                raise ValueError(self.allowed())
            return value
        if self.kind is int and _is_int(value) and self._in_range(float(value)):
            return value
        if self.kind is float and _is_number(value) and self._in_range(float(value)):
            return float(value)
        if self.kind is tuple and isinstance(value, list | tuple):
            n = len(value)
            if (self.length and n != self.length) or not 1 <= n <= 64:
                raise ValueError(self.allowed())
            test = _is_int if self.integers else _is_number
            if all(test(v) and self._in_range(float(v)) for v in value):
                return tuple(int(v) if self.integers else float(v) for v in value)
        raise ValueError(self.allowed())

    def _in_range(self, v: float) -> bool:
        return (self.minimum is None or v >= self.minimum) and (
            self.maximum is None or v <= self.maximum
        )


def _is_int(value: object) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> TypeGuard[int | float]:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _range_text(minimum: float | None, maximum: float | None) -> str:
    lo = "" if minimum is None else f" >= {minimum:g}"
    hi = "" if maximum is None else f" <= {maximum:g}"
    return f"{lo}{' and' if lo and hi else ''}{hi}"


@dataclass(frozen=True, slots=True)
class Reaction:
    """The firmware's documented reaction to a fault (what the fault tests check).

    ``state`` is the most severe firmware state while the fault acts (and 0.5 s after it
    ends). ``checks`` are the detections that may name it, the first the expected one;
    empty when the fault is not detectable, ``effect`` then says what error it causes.
    ``within_s`` bounds the detection latency of a fault that compromises tracking.
    ``optional``: a random fault that the checks see only when it hits certain frames (a
    lost byte in a signature): detected or not, but by one of ``checks`` when it is.
    """

    state: str
    checks: tuple[str, ...] = ()
    subjects: tuple[str, ...] = ()  # the subjects a detection of this fault names
    within_s: float | None = None  # [s]
    effect: str = ""  # what an undetected fault does to the run
    optional: bool = False

    def text(self) -> str:
        """One line: the state and the detecting check, or why it cannot be detected."""
        if not self.checks:
            return f"{self.state}; not detectable with this sensor suite: {self.effect}"
        within = f" within {self.within_s:g} s" if self.within_s is not None else ""
        subject = f" ({'/'.join(self.subjects)})" if self.subjects else ""
        also = f" (or {', '.join(self.checks[1:])})" if len(self.checks) > 1 else ""
        how = "may be detected" if self.optional else "detected"
        note = f": {self.effect}" if self.effect else ""
        return f"{self.state}; {how} by '{self.checks[0]}'{also}{subject}{within}{note}"


@dataclass(frozen=True, slots=True)
class Entry:
    """One catalogue entry: a target × kind, its parameters and its documented reaction.

    ``injector`` names the class in :mod:`hil_bridge.faults.injectors` that applies it
    (resolved when a run installs it, so declaring the catalogue imports no run machinery).
    ``duration`` is "optional" (omitted: to the end of the run), "forbidden" (an event at
    ``start_s``). ``test_duration_s`` is the window the catalogue's tests and the matrix
    give it (None: to the end). ``requires`` are scenario values the entry needs.
    ``mavlink`` is its MAV_CMD_INJECT_FAILURE (FAILURE_UNIT, FAILURE_TYPE) pair, if any.
    """

    target: str
    kind: str
    summary: str
    reaction: Reaction
    injector: str
    params: tuple[FaultParam, ...] = ()
    modes: tuple[str, ...] = ("lockstep",)
    duration: str = "optional"
    test_duration_s: float | None = 1.0  # [s]
    requires: tuple[tuple[str, str], ...] = ()
    mavlink: tuple[int, int] | None = None
    px4: str = ""  # the PX4 failure type this is, or "" (beyond PX4's taxonomy)

    @property
    def name(self) -> str:
        """``target:kind``."""
        return f"{self.target}:{self.kind}"

    def param(self, name: str) -> FaultParam:
        """The declaration of parameter ``name`` (KeyError when there is none)."""
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(name)


@dataclass(frozen=True, slots=True)
class FaultSpec:
    """One scheduled fault (a validated ``[[fault]]`` table, ``--fault`` or a live one).

    ``params`` holds every parameter of the entry, defaults filled in, in declaration
    order. ``origin`` says where it came from (``fault[2]``, ``--fault``, a ``faults.*``
    key, ``gcs``); it is not part of the schedule.
    """

    target: str
    kind: str
    start_s: float  # [s]
    duration_s: float | None = None  # [s] None: to the end of the run
    params: tuple[tuple[str, FaultValue], ...] = ()
    origin: str = field(default="", compare=False)

    @property
    def name(self) -> str:
        """``target:kind``."""
        return f"{self.target}:{self.kind}"

    @property
    def start_us(self) -> int:
        """[µs] the window's start."""
        return round(self.start_s * US_PER_S)

    @property
    def end_us(self) -> int | None:
        """[µs] the window's end (exclusive), None: to the end of the run."""
        if self.duration_s is None:
            return None
        return round((self.start_s + self.duration_s) * US_PER_S)

    def value(self, name: str) -> Any:
        """Parameter ``name`` (KeyError when the entry has none)."""
        for key, v in self.params:
            if key == name:
                return v
        raise KeyError(name)

    def as_table(self) -> dict[str, Any]:
        """The ``[[fault]]`` table that gives this fault back (duration omitted if None)."""
        table: dict[str, Any] = {"target": self.target, "kind": self.kind, "start_s": self.start_s}
        if self.duration_s is not None:
            table["duration_s"] = self.duration_s
        for key, v in self.params:
            table[key] = list(v) if isinstance(v, tuple) else v
        return table

    def shorthand(self) -> str:
        """``TARGET:KIND@START[+DURATION][,k=v...]`` (the ``--fault`` form)."""
        text = f"{self.name}@{self.start_s:g}"
        if self.duration_s is not None:
            text += f"+{self.duration_s:g}"
        for key, v in self.params:
            shown = "[" + ", ".join(f"{x:g}" for x in v) + "]" if isinstance(v, tuple) else v
            text += f",{key}={shown}"
        return text


__all__ = [
    "STATE_SEVERITY",
    "US_PER_S",
    "Entry",
    "FaultParam",
    "FaultSpec",
    "FaultValue",
    "Reaction",
]
