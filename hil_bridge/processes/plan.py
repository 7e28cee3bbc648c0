"""Which transports a real-time run uses, from the scenario's link keys."""

from __future__ import annotations

from dataclasses import dataclass

from hil_bridge.config import Config
from hil_bridge.errors import ScenarioError
from hil_bridge.ports import CAN_BACKENDS, SERIAL_BACKENDS
from hil_bridge.ports.metered_serial import UartMeterParams


@dataclass(frozen=True, slots=True)
class LinkPlan:
    """Which transports a real-time run uses (backend names of :mod:`hil_bridge.transports`)."""

    uart: str  # SERIAL_BACKENDS key: "pty" (a pty pair) or "device" (a real port / URL)
    uart_url: str  # the device path or URL ("" for a pty)
    can: str  # CAN_BACKENDS key: "socketcand" (the hub) or "socketcan" (a real interface)
    can_channel: str

    @property
    def firmware_process(self) -> bool:
        """True when both links are emulated: the firmware runs in its own process.

        With a real UART device or a real CAN interface the board on the bench is the
        firmware, and none is started.
        """
        return self.uart == "pty" and self.can == "socketcand"


def plan_links(scn: Config) -> LinkPlan:
    """The transports the scenario's ``link.uart.port`` and ``link.can.*`` select."""
    port = scn.link.uart.port
    uart = "device" if port else "pty"
    can = scn.link.can.interface
    if uart not in SERIAL_BACKENDS:  # pragma: no cover - the registry defines both names
        raise ScenarioError("link.uart.port", port, f"one of {', '.join(SERIAL_BACKENDS)}")
    if can not in CAN_BACKENDS or can == "emulated":
        allowed = ", ".join(k for k in CAN_BACKENDS if k != "emulated")
        raise ScenarioError("link.can.interface", can, f"one of {allowed} in real time")
    channel = scn.link.can.channel
    if not channel:
        raise ScenarioError("link.can.channel", channel, "a non-empty channel name")
    return LinkPlan(uart, port, can, channel)


def meter_params(scn: Config) -> UartMeterParams:
    return UartMeterParams(scn.link.uart.baud, scn.link.uart.tx_buffer_bytes)
