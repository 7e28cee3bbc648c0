"""Backend registry: transports chosen by name, unknown names and options refused."""

from __future__ import annotations

import subprocess
import sys

import pytest

from hil_bridge.errors import BackendError
from hil_bridge.ports import CAN_BACKENDS, SERIAL_BACKENDS, open_can, open_serial
from hil_bridge.ports.can_emulated import EmulatedCanBus, EmulatedCanNode
from hil_bridge.ports.pty import PtySerialPair
from hil_bridge.ports.serial_device import PySerialPort
from hil_bridge.ports.uart_emulated import UartPair
from hil_bridge.scheduler import VirtualClock


def test_registered_names() -> None:
    assert set(SERIAL_BACKENDS) == {"emulated", "pty", "device"}
    assert set(CAN_BACKENDS) == {"emulated", "socketcand", "socketcan"}
    with pytest.raises(TypeError):
        SERIAL_BACKENDS["x"] = open_serial  # type: ignore[index]


def test_unknown_backends_list_the_known_ones() -> None:
    with pytest.raises(BackendError, match="emulated, pty, device"):
        open_serial("usb")
    with pytest.raises(BackendError, match="emulated, socketcand, socketcan"):
        open_can("vcan")


def test_wrong_options_name_the_allowed_ones() -> None:
    clock = VirtualClock()
    with pytest.raises(BackendError, match="pair, end"):
        open_serial("emulated", pair=UartPair(115200, clock=clock), side="a")
    with pytest.raises(BackendError, match="'a' or 'b'"):
        open_serial("emulated", pair=UartPair(115200, clock=clock), end="c")
    with pytest.raises(BackendError, match="exactly one"):
        open_serial("pty")


def test_emulated_backends_wire_the_links() -> None:
    clock = VirtualClock()
    pair = UartPair(115200, clock=clock)
    a = open_serial("emulated", pair=pair, end="a")
    b = open_serial("emulated", pair=pair, end="b")
    a.write(b"hello")
    clock.set(1_000)
    assert b.read() == b"hello"
    bus = EmulatedCanBus(clock=clock)
    n1 = open_can("emulated", bus=bus, node="fw", rx_fifo_frames=4)
    n2 = open_can("emulated", bus=bus, node="imu", filters=[(0x100, 0x700)])
    assert isinstance(n1, EmulatedCanNode) and n1.rx_fifo_frames == 4
    n1.send(0x120, b"\x01")
    clock.set(2_000)
    frame = n2.recv()
    assert frame is not None and frame.arbitration_id == 0x120


def test_pty_and_device_backends() -> None:
    with PtySerialPair() as pair:
        master = open_serial("pty", pair=pair, end="master")
        slave = open_serial("pty", pair=pair, end="slave")
        assert master is pair.master and slave is pair.slave
    dev = open_serial("device", url="loop://")
    assert isinstance(dev, PySerialPort)
    dev.write(b"abc")
    assert dev.read() == b"abc"
    dev.close()


def test_the_registry_imports_no_real_backend_until_one_is_opened() -> None:
    # A fresh interpreter: this one has imported pyserial and python-can already.
    code = (
        "import sys, hil_bridge.ports as p\n"
        "eager = {'serial', 'can', 'socket', 'pty', 'termios'} & set(sys.modules)\n"
        "assert not eager, eager\n"
        "p.open_serial('device', url='loop://').close()\n"
        "assert 'serial' in sys.modules and 'can' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
