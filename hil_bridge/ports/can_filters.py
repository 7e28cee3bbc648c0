"""The STM32F4 bxCAN's acceptance filters: what a node's hardware lets into its FIFOs.

14 filter banks; a bank holds four exact standard ids (list mode) or two id/mask pairs
(mask mode) and feeds one of the two receive FIFOs.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from hil_bridge.errors import LinkConfigError
from hil_bridge.ports._common import CAN_MAX_STD_ID, ceil_div, int_param

BXCAN_FILTER_BANKS = 14  # filter banks of an STM32F4 bxCAN (one CAN controller)
BXCAN_LIST_IDS_PER_BANK = 4  # 16-bit identifier-list mode: four exact standard ids a bank
BXCAN_MASKS_PER_BANK = 2  # 16-bit mask mode: two id/mask pairs a bank
BXCAN_FIFOS = 2  # receive FIFOs


@dataclass(frozen=True, slots=True)
class CanFilter:
    """Acceptance filter: a frame passes when ``id & can_mask == can_id & can_mask``; it
    goes to hardware FIFO ``fifo`` (0 or 1)."""

    can_id: int
    can_mask: int = CAN_MAX_STD_ID
    fifo: int = 0

    def accepts(self, arbitration_id: int) -> bool:
        """True if ``arbitration_id`` passes this filter."""
        return (arbitration_id & self.can_mask) == (self.can_id & self.can_mask)


def filter_banks(filters: Iterable[CanFilter]) -> int:
    """bxCAN filter banks ``filters`` take: exact ids four a bank (list mode), id/mask pairs
    two a bank (mask mode); a bank feeds one FIFO."""
    banks = 0
    for fifo in range(BXCAN_FIFOS):
        mine = [f for f in filters if f.fifo == fifo]
        exact = sum(1 for f in mine if f.can_mask == CAN_MAX_STD_ID)
        masked = len(mine) - exact
        banks += ceil_div(exact, BXCAN_LIST_IDS_PER_BANK) + ceil_div(masked, BXCAN_MASKS_PER_BANK)
    return banks


def as_filter(f: object) -> CanFilter:
    """A CanFilter from a CanFilter or a (can_id, can_mask) pair, checked."""
    if isinstance(f, CanFilter):
        flt = f
    elif isinstance(f, tuple) and len(f) == 2 and all(isinstance(v, int) for v in f):
        flt = CanFilter(f[0], f[1])
    else:
        raise LinkConfigError(
            f"CAN filter {f!r} is not allowed: a CanFilter or a (can_id, can_mask) pair"
        )
    int_param("CAN filter id", flt.can_id, 0, CAN_MAX_STD_ID)
    int_param("CAN filter mask", flt.can_mask, 0, CAN_MAX_STD_ID)
    int_param("CAN filter fifo", flt.fifo, 0, BXCAN_FIFOS - 1)
    return flt


def check_filters(filters: tuple[CanFilter, ...]) -> tuple[CanFilter, ...]:
    """``filters`` if they fit the bxCAN's filter banks; raises LinkConfigError."""
    banks = filter_banks(filters)
    if banks > BXCAN_FILTER_BANKS:
        raise LinkConfigError(
            f"{len(filters)} CAN filters take {banks} filter banks: bxCAN has "
            f"{BXCAN_FILTER_BANKS} (four exact ids or two id/mask pairs a bank)"
        )
    return filters
