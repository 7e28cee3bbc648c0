"""The machine-speed yardstick every benchmark prints its figures against.

A fixed pure-Python workload (RK4 of a damped 4-state system with trigonometry, 50,000
steps: about 0.5 s on an idle core of the development machines, 3× more on a slow day).
Benchmarks measure it in their own process, before and after their own work, and print
each figure as a multiple of it ("27 calib"), so figures compare across machines and
loads. ``python benchmarks/calib.py`` prints it alone.
"""

from __future__ import annotations

# ruff: noqa: B905  # zip without strict=: the yardstick is timed as it was written
import math
import statistics
import sys
import time
from typing import Any

State = tuple[float, float, float, float]


def _f(s: Any, t: float) -> State:
    x, y, u, r = s
    return (
        u * math.cos(r) - 0.1 * y,
        u * math.sin(r) + 0.1 * x,
        -1.9 * u - 7.7 * u * abs(u) + math.sin(0.3 * t),
        -2.4 * r + 0.5 * math.cos(0.2 * t),
    )


def work(n: int = 50_000, h: float = 0.002) -> State:
    """The yardstick's workload (the same arithmetic, step for step, on every machine)."""
    s: Any = (0.0, -1.5, 0.0, 0.7)
    t = 0.0
    for _ in range(n):
        k1 = _f(s, t)
        k2 = _f(tuple(a + 0.5 * h * b for a, b in zip(s, k1)), t + 0.5 * h)
        k3 = _f(tuple(a + 0.5 * h * b for a, b in zip(s, k2)), t + 0.5 * h)
        k4 = _f(tuple(a + h * b for a, b in zip(s, k3)), t + h)
        s = tuple(a + h / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(s, k1, k2, k3, k4))
        t += h
    return s  # type: ignore[no-any-return]


def measure(runs: int = 5) -> float:
    """Median wall time of ``runs`` runs of the workload [s]."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        work()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


class Yardstick:
    """Calib measured before and after a benchmark; figures as multiples of their mean."""

    def __init__(self, runs: int = 3) -> None:
        self.runs = runs
        self.before = measure(runs)
        self.after: float | None = None

    def finish(self) -> float:
        """Measure again; return the calib to divide by (the mean of before and after) [s]."""
        self.after = measure(self.runs)
        return self.seconds

    @property
    def seconds(self) -> float:
        """The calib [s]: the mean of the two measurements (before only, until finished)."""
        return self.before if self.after is None else 0.5 * (self.before + self.after)

    def line(self) -> str:
        """What the benchmark prints about the yardstick."""
        after = "" if self.after is None else f", after {self.after:.3f} s"
        return f"calib {self.seconds:.3f} s (before {self.before:.3f} s{after})"

    def multiple(self, seconds: float) -> str:
        """A wall time as a multiple of calib, e.g. ``'27.1 calib (13.5 s)'``."""
        return f"{seconds / self.seconds:.2f} calib ({seconds:.2f} s)"


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    print(f"calib {measure(n):.3f} s (median of {n})")
