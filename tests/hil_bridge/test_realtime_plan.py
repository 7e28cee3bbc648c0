"""Real-time configuration: which transports a scenario selects, refused parameters,
and the world's CAN horizon."""

from __future__ import annotations

import re

import pytest

from firmware_py.stm32.hal import CanPort
from hil_bridge import config
from hil_bridge.errors import ScenarioError
from hil_bridge.ports import CAN_BACKENDS, SERIAL_BACKENDS
from hil_bridge.ports.horizon import HorizonCanPort
from hil_bridge.processes.plan import LinkPlan, plan_links
from protocols.frames import CanFrame


def _scn(*overrides: str) -> config.Config:
    return config.load("spiral").with_overrides(["mode=realtime", *overrides])


def test_default_is_a_pty_and_the_hub_with_a_firmware_process() -> None:
    plan = plan_links(_scn())
    assert plan == LinkPlan("pty", "", "socketcand", "can0")
    assert plan.firmware_process
    assert plan.uart in SERIAL_BACKENDS and plan.can in CAN_BACKENDS


def test_a_uart_device_selects_the_device_backend_and_no_firmware_process() -> None:
    plan = plan_links(_scn('link.uart.port="/dev/ttyUSB0"'))
    assert (plan.uart, plan.uart_url, plan.can) == ("device", "/dev/ttyUSB0", "socketcand")
    assert not plan.firmware_process  # the board on the bench is the firmware


def test_socketcan_selects_the_real_interface_and_no_firmware_process() -> None:
    plan = plan_links(_scn("link.can.interface=socketcan", "link.can.channel=can1"))
    assert (plan.uart, plan.can, plan.can_channel) == ("pty", "socketcan", "can1")
    assert plan.can in CAN_BACKENDS
    assert not plan.firmware_process


def test_full_bench_selects_both_real_links() -> None:
    plan = plan_links(_scn('link.uart.port="/dev/ttyACM0"', "link.can.interface=socketcan"))
    assert (plan.uart, plan.can) == ("device", "socketcan")


def test_an_empty_can_channel_is_refused() -> None:
    with pytest.raises(ScenarioError, match=r"link\.can\.channel"):
        plan_links(_scn('link.can.channel=""'))


@pytest.mark.parametrize(
    "override",
    [
        "faults.can_drop_probability=0.1",
        "faults.can_corrupt_probability=0.1",
        "faults.uart_outage=[1.0, 2.0]",
        "faults.stop_after_s=1.0",
        "link.can.extra_traffic=[[16, 8, 1000]]",
    ],
)
def test_lockstep_only_models_are_refused_with_the_key(override: str) -> None:
    key = override.split("=", maxsplit=1)[0]
    with pytest.raises(ScenarioError, match=re.escape(key)) as err:
        _scn(override)
    assert "lockstep" in str(err.value)


def test_defaults_pass_the_realtime_check() -> None:
    assert _scn().mode == "realtime"  # no exception


class _Fifo(CanPort):
    def __init__(self, frames: list[CanFrame]) -> None:
        self.frames = list(frames)
        self.sent: list[tuple[int, bytes]] = []

    def send(self, arbitration_id: int, data: bytes) -> bool:
        self.sent.append((arbitration_id, bytes(data)))
        return True

    def recv(self) -> CanFrame | None:
        return self.frames.pop(0) if self.frames else None


def _drain(port: CanPort) -> list[int]:
    out = []
    while (f := port.recv()) is not None:
        out.append(f.timestamp_us)
    return out


def test_horizon_holds_frames_after_the_tick_instant_in_order() -> None:
    inner = _Fifo([CanFrame(t, 0x200, b"\x00") for t in (10, 19_999, 20_000, 20_001, 25_000)])
    port = HorizonCanPort(inner)
    port.horizon_us = 20_000
    assert _drain(port) == [10, 19_999, 20_000]
    inner.frames.append(CanFrame(26_000, 0x201, b""))
    assert _drain(port) == []  # 20_001 is held; nothing may overtake it
    port.horizon_us = 40_000
    assert _drain(port) == [20_001, 25_000, 26_000]
    assert port.send(0x702, b"\x01")
    assert inner.sent == [(0x702, b"\x01")]


def test_horizon_rebases_kernel_stamps_to_the_common_start() -> None:
    offset = 1_700_000_000_000_000  # [µs] CLOCK_REALTIME at the common start
    inner = _Fifo([CanFrame(offset + 5_000, 0x200, b"\x01"), CanFrame(offset + 21_000, 0x201, b"")])
    port = HorizonCanPort(inner, offset_us=offset)
    port.horizon_us = 20_000
    first = port.recv()
    assert first is not None
    assert (first.timestamp_us, first.arbitration_id, first.data) == (5_000, 0x200, b"\x01")
    assert port.recv() is None
