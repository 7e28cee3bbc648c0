"""Shared strategies and helpers of the protocols tests."""

from __future__ import annotations

import struct

import numpy as np
from hypothesis import strategies as st


def f32(value: float) -> float:
    """The float32 value the wire carries."""
    result: float = struct.unpack("<f", struct.pack("<f", value))[0]
    return result


def floats32(bound: float) -> st.SearchStrategy[float]:
    """Finite float32-representable values in [−bound, bound]."""
    b = float(np.float32(bound))
    if b > bound:  # the largest float32 not above the bound
        b = float(np.nextafter(np.float32(bound), np.float32(0.0)))
    return st.floats(-b, b, allow_nan=False, allow_infinity=False, width=32)
