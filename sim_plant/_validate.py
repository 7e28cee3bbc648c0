"""Small validators shared by the sim_plant parameter records."""

from __future__ import annotations

import math
import numbers

from sim_plant.errors import PlantParameterError


def finite(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise if it is not a finite real number."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise PlantParameterError(name, value, "a finite real number")
    if not math.isfinite(value):
        raise PlantParameterError(name, value, "a finite real number")
    return float(value)


def positive(name: str, value: float) -> float:
    """Return ``value`` if finite and > 0."""
    v = finite(name, value)
    if v <= 0.0:
        raise PlantParameterError(name, value, "a finite number > 0")
    return v


def non_negative(name: str, value: float) -> float:
    """Return ``value`` if finite and ≥ 0."""
    v = finite(name, value)
    if v < 0.0:
        raise PlantParameterError(name, value, "a finite number ≥ 0")
    return v


def non_positive(name: str, value: float) -> float:
    """Return ``value`` if finite and ≤ 0 (a damping coefficient)."""
    v = finite(name, value)
    if v > 0.0:
        raise PlantParameterError(name, value, "a finite number ≤ 0 (damping)")
    return v


def integer(name: str, value: int, low: int, high: int | None = None) -> int:
    """Return ``value`` if it is an int in [low, high] (high None: unbounded)."""
    allowed = f"an integer in [{low}, {high}]" if high is not None else f"an integer ≥ {low}"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise PlantParameterError(name, value, allowed)
    if value < low or (high is not None and value > high):
        raise PlantParameterError(name, value, allowed)
    return int(value)
