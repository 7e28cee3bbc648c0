"""Declaring a scenario parameter on a dataclass field, and checking one value against it.

As PX4's ``*_params.yaml``: every key a scenario file or ``--set`` may name is declared once,
here as a field of a frozen section dataclass (:mod:`hil_bridge.config.sections`) carrying
its type, default, range, unit and description. The parameter table (``tasr-fil params``,
the did-you-mean errors) is derived from those fields. Lists are declared by shape
(:class:`Vector`, :class:`Rows`, :class:`Choices`, :class:`Interval`): length, element type
and range are checked, and the value is stored as a tuple (the sections are frozen).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

ParamValue = bool | int | float | str | tuple[Any, ...]
_KIND_NAMES = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}


class ShapeError(ValueError):
    """A list value does not have its declared shape (the message says what is wrong)."""


def _range_text(minimum: float | None, maximum: float | None, unit: str = "") -> str:
    lo = "" if minimum is None else f" >= {minimum:g}"
    hi = "" if maximum is None else f" <= {maximum:g}"
    rng = f"{lo}{' and' if lo and hi else ''}{hi}"
    return f"{rng}{f' [{unit}]' if unit else ''}"


def _number(value: object, kind: type, minimum: float | None, maximum: float | None) -> float:
    """One element of a list: an int or finite float in range, converted to ``kind``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ShapeError(f"element {value!r} is not a number")
    if kind is int and not isinstance(value, int):
        raise ShapeError(f"element {value!r} is not an integer")
    if isinstance(value, float) and not math.isfinite(value):
        raise ShapeError(f"element {value!r} is not finite")
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        raise ShapeError(f"element {value!r} is out of range{_range_text(minimum, maximum)}")
    return kind(value)  # type: ignore[no-any-return]


def _as_list(value: object) -> Sequence[Any]:
    if not isinstance(value, list | tuple):
        raise ShapeError(f"{value!r} is not a list")
    return value


@dataclass(frozen=True, slots=True)
class Vector:
    """Exactly ``length`` numbers of one kind, each within [minimum, maximum]."""

    length: int
    names: str  # what each element is, e.g. "vx, vy, vz"
    kind: type = float
    minimum: float | None = None
    maximum: float | None = None

    def describe(self) -> str:
        """What is allowed, in words."""
        kind = "numbers" if self.kind is float else "integers"
        return f"a list of {self.length} {kind} [{self.names}]" + _range_text(
            self.minimum, self.maximum
        )

    def convert(self, value: object) -> tuple[Any, ...]:
        """The value as a tuple of ``kind``; raises :class:`ShapeError`."""
        items = _as_list(value)
        if len(items) != self.length:
            raise ShapeError(f"{len(items)} elements, not {self.length}")
        return tuple(_number(v, self.kind, self.minimum, self.maximum) for v in items)


@dataclass(frozen=True, slots=True)
class Rows:
    """A list of ``row`` vectors, between ``min_rows`` and ``max_rows`` of them."""

    row: Vector | IntRow
    min_rows: int = 0
    max_rows: int = 10_000

    def describe(self) -> str:
        """What is allowed, in words."""
        return f"a list of {self.min_rows} to {self.max_rows} rows, each {self.row.describe()}"

    def convert(self, value: object) -> tuple[Any, ...]:
        """The value as a tuple of row tuples; raises :class:`ShapeError`."""
        items = _as_list(value)
        if not self.min_rows <= len(items) <= self.max_rows:
            raise ShapeError(f"{len(items)} rows, not {self.min_rows} to {self.max_rows}")
        out = []
        for n, item in enumerate(items):
            try:
                out.append(self.row.convert(item))
            except ShapeError as exc:
                raise ShapeError(f"row {n}: {exc}") from exc
        return tuple(out)


@dataclass(frozen=True, slots=True)
class IntRow:
    """Integers, one range per position; the trailing ``optional`` ones may be left out."""

    names: tuple[str, ...]
    ranges: tuple[tuple[int, int], ...]
    optional: int = 0

    def describe(self) -> str:
        """What is allowed, in words."""
        parts = [f"{n} in {lo}..{hi}" for n, (lo, hi) in zip(self.names, self.ranges, strict=True)]
        opt = f" (the last {self.optional} optional)" if self.optional else ""
        return f"[{', '.join(parts)}] of integers{opt}"

    def convert(self, value: object) -> tuple[int, ...]:
        """The row as a tuple of ints; raises :class:`ShapeError`."""
        items = _as_list(value)
        full = len(self.names)
        if not full - self.optional <= len(items) <= full:
            raise ShapeError(f"{len(items)} elements, not {full - self.optional} to {full}")
        return tuple(
            int(_number(v, int, lo, hi)) for v, (lo, hi) in zip(items, self.ranges, strict=False)
        )


@dataclass(frozen=True, slots=True)
class Choices:
    """A list of distinct strings, each one of ``choices``."""

    choices: tuple[str, ...]

    def describe(self) -> str:
        """What is allowed, in words."""
        return "a list of distinct names from " + ", ".join(repr(c) for c in self.choices)

    def convert(self, value: object) -> tuple[str, ...]:
        """The value as a tuple of strings; raises :class:`ShapeError`."""
        items = _as_list(value)
        for item in items:
            if not isinstance(item, str) or item not in self.choices:
                raise ShapeError(f"element {item!r} is not one of {', '.join(self.choices)}")
        if len(set(items)) != len(items):
            raise ShapeError("a name is repeated")
        return tuple(items)


@dataclass(frozen=True, slots=True)
class Interval:
    """``[]`` (none) or ``[start, end]`` with start < end, both within [minimum, maximum]."""

    minimum: float
    maximum: float
    unit: str

    def describe(self) -> str:
        """What is allowed, in words."""
        rng = _range_text(self.minimum, self.maximum, self.unit)
        return f"[] or [start, end] with start < end{rng}"

    def convert(self, value: object) -> tuple[float, ...]:
        """The value as an empty tuple or (start, end); raises :class:`ShapeError`."""
        items = _as_list(value)
        if not items:
            return ()
        if len(items) != 2:
            raise ShapeError(f"{len(items)} elements, not 0 or 2")
        start, end = (_number(v, float, self.minimum, self.maximum) for v in items)
        if not start < end:
            raise ShapeError(f"start {start:g} is not before end {end:g}")
        return (start, end)


class TableShape(Protocol):
    """A shape declared outside this module (the ``fault`` tables): it names its own keys."""

    def describe(self) -> str:
        """What is allowed, in words."""

    def convert(self, value: object) -> tuple[Any, ...]:
        """The value as a tuple; raises ``ValueError`` (or a ``ScenarioError``)."""


Shape = Vector | Rows | Choices | Interval | TableShape


@dataclass(frozen=True, slots=True)
class Param:
    """One declared scenario parameter (derived from a section field)."""

    key: str  # dotted key, e.g. "plant.substep_us"
    kind: type  # bool, int, float, str or tuple (a list in TOML)
    default: ParamValue | None  # None: derived at run time (e.g. duration from trajectory)
    description: str
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    shape: Shape | None = None
    modes: tuple[str, ...] = ()  # the run modes that model it ('' = every mode)

    def allowed(self) -> str:
        """Human-readable statement of the allowed values."""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.shape is not None:
            unit = f" [{self.unit}]" if self.unit and not isinstance(self.shape, Interval) else ""
            return self.shape.describe() + unit
        return _KIND_NAMES[self.kind] + _range_text(self.minimum, self.maximum, self.unit)


def param(
    kind: type,
    default: Any,
    description: str,
    *,
    unit: str = "",
    minimum: float | None = None,
    maximum: float | None = None,
    choices: tuple[str, ...] = (),
    shape: Shape | None = None,
    modes: tuple[str, ...] = (),
) -> Any:
    """A dataclass field declaring a scenario parameter (its key is the field's path)."""
    meta = Param("", kind, default, description, unit, minimum, maximum, choices, shape, modes)
    return field(default=default, metadata={"param": meta})


def section(cls: type) -> Any:
    """A dataclass field holding a nested section (its fields' keys get the section prefix)."""
    return field(default_factory=cls, metadata={"section": True})


def check_value(p: Param, value: object) -> ParamValue:
    """Check one value against its declaration; return it in its declared type.

    Raises ``ValueError`` with what is wrong (the caller names key and place).
    """
    if p.kind is bool:
        if isinstance(value, bool):
            return value
    elif p.kind is int:
        if isinstance(value, int) and not isinstance(value, bool) and _in_range(p, value):
            return value
    elif p.kind is float:
        if (
            isinstance(value, int | float)
            and not isinstance(value, bool)
            and math.isfinite(value)
            and _in_range(p, value)
        ):
            return float(value)
    elif p.kind is str:
        if isinstance(value, str) and (not p.choices or value in p.choices):
            return value
    elif p.shape is not None:
        return p.shape.convert(value)
    raise ValueError(p.allowed())


def _in_range(p: Param, value: float) -> bool:
    return not (
        (p.minimum is not None and value < p.minimum)
        or (p.maximum is not None and value > p.maximum)
    )
