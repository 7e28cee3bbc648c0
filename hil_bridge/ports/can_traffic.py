"""The handle of a periodic frame source on the emulated bus (benign extra load)."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hil_bridge.ports.can_emulated import EmulatedCanNode, _Source


class TrafficSource:
    """Handle of a periodic frame source on an emulated bus (extra bus load)."""

    def __init__(self, source: _Source) -> None:
        self._source = source

    @property
    def node(self) -> EmulatedCanNode:
        """The transmit-only node the source sends from (its counters)."""
        return self._source.node

    @property
    def emitted(self) -> int:
        """Frames the source tried to send (refused ones included)."""
        return self._source.emitted
