"""Fault injection on the emulated CAN bus: which frames a fault selects and what it does.

:meth:`~hil_bridge.ports.can_emulated.EmulatedCanBus.inject` arms a :class:`CanFault`
and returns its :class:`InjectedFault` handle; the bus applies the armed faults to every
frame as it completes (:class:`BusFrame` is that frame as the bus logs it).
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from hil_bridge.errors import LinkConfigError
from hil_bridge.ports._common import NS_PER_US, int_param
from protocols.timing import CAN_MAX_DLC

if TYPE_CHECKING:  # the bus imports this module: no import cycle at run time
    from hil_bridge.ports.can_emulated import EmulatedCanBus

__all__ = ["BusFrame", "CanFault", "FaultKind", "InjectedFault", "apply_faults"]


@dataclass(frozen=True, slots=True)
class BusFrame:
    """One frame as it went over the bus (for recording and fault tests)."""

    start_ns: int  # [ns] start of frame (arbitration won)
    end_ns: int  # [ns] end of frame (intermission included)
    sender: str  # node name
    arbitration_id: int
    data: bytes  # payload as delivered (after any corruption)
    bits: int  # [bit] worst-case frame length charged to the bus
    faults: tuple[str, ...] = ()  # kinds of the faults applied, in order


class FaultKind(enum.Enum):
    """What an injected fault does to a selected frame."""

    DROP = "drop"  # no node receives it (the bus time is still used)
    CORRUPT = "corrupt"  # payload[byte_index] ^= xor_mask, delivered (CRC assumed to pass)
    DELAY = "delay"  # delivered delay_us later than its end of frame
    DUPLICATE = "duplicate"  # delivered twice, back to back in each rx FIFO


@dataclass(frozen=True, slots=True)
class CanFault:
    """A fault for :meth:`EmulatedCanBus.inject`.

    A completed frame is selected when every given condition holds: its end of frame
    is in [start_us, end_us), its identifier is in ``arbitration_ids`` (None: any), its
    sender is in ``senders`` (None: any), ``predicate(frame)`` is true (None: always),
    the fault has been applied fewer than ``max_count`` times (None: no limit), and a
    draw from the bus's seeded generator is below ``probability`` (no draw is made when
    the probability is 0 or 1). Faults are tried in injection order; a DROP ends the
    chain for that frame.
    """

    kind: FaultKind
    probability: float = 1.0
    arbitration_ids: frozenset[int] | None = None
    senders: frozenset[str] | None = None
    start_us: int = 0  # [µs]
    end_us: int | None = None  # [µs] exclusive; None: forever
    max_count: int | None = None
    predicate: Callable[[BusFrame], bool] | None = None
    delay_us: int = 0  # [µs] DELAY only
    byte_index: int = 0  # CORRUPT only: payload byte to flip
    xor_mask: int = 0xFF  # CORRUPT only: bits to flip

    def __post_init__(self) -> None:
        if not isinstance(self.kind, FaultKind):
            allowed = ", ".join(k.name for k in FaultKind)
            raise LinkConfigError(f"fault kind {self.kind!r} is not allowed: one of {allowed}")
        if not 0.0 <= self.probability <= 1.0:
            raise LinkConfigError(
                f"fault probability = {self.probability!r} is not allowed: expected 0..1"
            )
        int_param("fault start_us", self.start_us, 0)
        if self.end_us is not None:
            int_param("fault end_us", self.end_us, self.start_us)
        if self.max_count is not None:
            int_param("fault max_count", self.max_count, 0)
        if self.kind is FaultKind.DELAY:
            int_param("fault delay_us", self.delay_us, 1)
        if self.kind is FaultKind.CORRUPT:
            int_param("fault byte_index", self.byte_index, 0, CAN_MAX_DLC - 1)
            int_param("fault xor_mask", self.xor_mask, 1, 0xFF)


@dataclass(eq=False)
class InjectedFault:
    """Handle of an injected fault: how often it was applied; ``remove()`` disarms it."""

    fault: CanFault
    bus: EmulatedCanBus
    applied: int = 0
    active: bool = True

    def remove(self) -> None:
        """Stop applying this fault to frames ending after now."""
        self.bus._advance_to_now()  # frames that ended before now still get the fault
        self.active = False


def apply_faults(
    faults: Sequence[InjectedFault], rng: np.random.Generator, frame: BusFrame
) -> tuple[bytes, int, int, tuple[str, ...]]:
    """The armed ``faults`` on one completed ``frame``, in injection order: (payload as
    delivered, extra delay [ns], copies delivered, kinds applied in order).

    ``rng`` is the bus's seeded generator, drawn once per fault whose probability is
    strictly between 0 and 1 and whose other conditions hold.
    """
    data = frame.data
    delay_ns = 0
    copies = 1
    applied: list[str] = []
    probe = frame
    for handle in faults:
        if not handle.active or not _selects(handle, probe, rng):
            continue
        fault = handle.fault
        if fault.kind is FaultKind.CORRUPT and fault.byte_index >= len(data):
            continue  # no such payload byte: nothing to corrupt
        handle.applied += 1
        applied.append(fault.kind.value)
        if fault.kind is FaultKind.DROP:
            copies = 0
            break
        if fault.kind is FaultKind.CORRUPT:
            buf = bytearray(data)
            buf[fault.byte_index] ^= fault.xor_mask
            data = bytes(buf)
            probe = replace(probe, data=data)  # later predicates see the corrupted payload
        elif fault.kind is FaultKind.DELAY:
            delay_ns += fault.delay_us * NS_PER_US
        else:
            copies = 2
    return data, delay_ns, copies, tuple(applied)


def _selects(handle: InjectedFault, frame: BusFrame, rng: np.random.Generator) -> bool:
    f = handle.fault
    end_us = frame.end_ns // NS_PER_US
    if end_us < f.start_us or (f.end_us is not None and end_us >= f.end_us):
        return False
    if f.arbitration_ids is not None and frame.arbitration_id not in f.arbitration_ids:
        return False
    if f.senders is not None and frame.sender not in f.senders:
        return False
    if f.max_count is not None and handle.applied >= f.max_count:
        return False
    if f.predicate is not None and not f.predicate(frame):
        return False
    if f.probability >= 1.0:
        return True
    if f.probability <= 0.0:
        return False
    return bool(rng.random() < f.probability)
