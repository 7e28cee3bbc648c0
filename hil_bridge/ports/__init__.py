"""Every HAL implementation and transport of the emulator, and the one backend registry.

The firmware sees four small interfaces (:mod:`firmware_py.stm32.hal`): ``Clock``,
``SerialPort``, ``CanPort``, ``PwmOutput``. Each has an emulated implementation for the
lockstep run, in virtual time, and a real one for the real-time run and the bench:

==============  ================================================  ====================  ========
module          port                                              interface             kind
==============  ================================================  ====================  ========
uart_emulated   UartPair ends (UartEndpoint); EmulatedUartLink    SerialPort            emulated
                ends (UartTxEnd, UartRxEnd)
can_emulated    EmulatedCanNode of an EmulatedCanBus              CanPort               emulated
can_faults      CanFault, InjectedFault: faults on that bus       (the bus)             emulated
pty             PtyMasterPort, master end of a PtySerialPair      SerialPort            real
serial_device   PySerialPort: a device, a pty path, loop://       SerialPort            real
metered_serial  MeteredSerial: a port charged to a modelled line  SerialPort            real
python_can      PythonCanPort: any python-can bus                 CanPort               real
horizon         HorizonCanPort: holds frames stamped after t_k    CanPort               real
socketcand_hub  SocketcandHub: the bus behind PythonCanPort       (the bus)             real
wallclock       WallClock: µs since a run's common start          Clock                 real
taps            TapSerial, TapCan: record what a port carries     SerialPort, CanPort   either
taps            CapturePwm: staged writes, committed by push()    PwmOutput             emulated
taps            ReplaySerial, ReplayCan, FixedClock in a          SerialPort, CanPort,  replay
                ReplayHal: a recorded tick played back            Clock
gcs             GcsEndpoint: MAVLink on UDP/TCP for a ground      (no HAL interface)    real
                station
==============  ================================================  ====================  ========

The emulated ``Clock`` is the scheduler's :class:`~hil_bridge.scheduler.VirtualClock`.

:func:`open_serial` and :func:`open_can` choose a serial or CAN port by backend name
(:data:`SERIAL_BACKENDS`, :data:`CAN_BACKENDS`). The real backends import pyserial and
python-can when they are opened, not when this package is imported: the command line's
start-up does not pay for them.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable, Iterable, Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from hil_bridge.errors import BackendError, LinkError
from hil_bridge.ports._common import (
    BXCAN_TX_MAILBOXES,
    DEFAULT_CAN_RX_FIFO,
    DEFAULT_WRITE_TIMEOUT_S,
)

if TYPE_CHECKING:
    from firmware_py.stm32.hal import CanPort, Clock, SerialPort
    from hil_bridge.ports.can_emulated import CanFilter, EmulatedCanBus
    from hil_bridge.ports.pty import PtySerialPair
    from hil_bridge.ports.uart_emulated import UartPair

__all__ = ["CAN_BACKENDS", "SERIAL_BACKENDS", "open_can", "open_serial"]


def _serial_emulated(*, pair: UartPair, end: str) -> SerialPort:
    if end not in ("a", "b"):
        raise BackendError(f"emulated serial end = {end!r} is not allowed: 'a' or 'b'")
    return pair.a if end == "a" else pair.b


def _serial_pty(
    *,
    path: str | None = None,
    pair: PtySerialPair | None = None,
    end: str = "master",
    write_timeout_s: float = DEFAULT_WRITE_TIMEOUT_S,
) -> SerialPort:
    if (path is None) == (pair is None):
        raise BackendError("pty serial needs exactly one of path= (a pty slave) or pair=")
    if path is not None:
        if not os.path.exists(path):
            raise LinkError(f"pty path {path!r} does not exist")
        from hil_bridge.ports.serial_device import PySerialPort  # noqa: PLC0415  # on use only

        return PySerialPort(path, write_timeout_s=write_timeout_s)
    assert pair is not None
    if end == "master":
        return pair.master
    if end == "slave" and pair.slave is not None:
        return pair.slave
    raise BackendError(
        f"pty serial end = {end!r} is not allowed: 'master', or 'slave' when the pair "
        "opened its slave"
    )


def _serial_device(
    *,
    url: str,
    baudrate: int = 115200,
    write_timeout_s: float = DEFAULT_WRITE_TIMEOUT_S,
) -> SerialPort:
    from hil_bridge.ports.serial_device import PySerialPort  # noqa: PLC0415  # on use only

    return PySerialPort(url, baudrate=baudrate, write_timeout_s=write_timeout_s)


def _can_emulated(
    *,
    bus: EmulatedCanBus,
    node: str,
    rx_fifo_frames: int = DEFAULT_CAN_RX_FIFO,
    tx_mailboxes: int = BXCAN_TX_MAILBOXES,
    filters: Iterable[CanFilter | tuple[int, int]] | None = None,
) -> CanPort:
    return bus.attach(node, rx_fifo_frames, tx_mailboxes, filters)


def _can_socketcand(
    *, port: int, host: str = "127.0.0.1", channel: str = "can0", clock: Clock | None = None
) -> CanPort:
    from hil_bridge.ports.python_can import PythonCanPort  # noqa: PLC0415  # on use only

    # tcp_tune sets TCP_NODELAY on the client: without it Nagle + delayed ACK hold every
    # second frame ~40 ms.
    return PythonCanPort.open(
        "socketcand", channel, clock=clock, host=host, port=port, tcp_tune=True
    )


def _can_socketcan(*, channel: str = "can0", clock: Clock | None = None) -> CanPort:
    from hil_bridge.ports.python_can import PythonCanPort  # noqa: PLC0415  # on use only

    return PythonCanPort.open("socketcan", channel, clock=clock)


SERIAL_BACKENDS: Mapping[str, Callable[..., SerialPort]] = MappingProxyType(
    {"emulated": _serial_emulated, "pty": _serial_pty, "device": _serial_device}
)
CAN_BACKENDS: Mapping[str, Callable[..., CanPort]] = MappingProxyType(
    {"emulated": _can_emulated, "socketcand": _can_socketcand, "socketcan": _can_socketcan}
)


def _open(kind: str, registry: Mapping[str, Callable[..., Any]], backend: str, options: Any) -> Any:
    factory = registry.get(backend)
    if factory is None:
        raise BackendError(
            f"{kind} backend {backend!r} is not known: choose one of {', '.join(registry)}"
        )
    sig = inspect.signature(factory)
    try:
        sig.bind(**options)
    except TypeError as exc:
        allowed = ", ".join(
            f"{p.name}{'' if p.default is inspect.Parameter.empty else '=…'}"
            for p in sig.parameters.values()
        )
        raise BackendError(
            f"{kind} backend {backend!r} options {sorted(options)} are not allowed ({exc}): "
            f"it takes {allowed}"
        ) from exc
    return factory(**options)


def open_serial(backend: str, **options: Any) -> SerialPort:
    """Open a serial HAL port by backend name (see :data:`SERIAL_BACKENDS`).

    - ``emulated``: ``pair`` (:class:`~hil_bridge.ports.uart_emulated.UartPair`), ``end``
      ('a' | 'b').
    - ``pty``: ``path`` of a pty slave (opened through pyserial), or ``pair``
      (:class:`~hil_bridge.ports.pty.PtySerialPair`) and ``end`` ('master' | 'slave').
    - ``device``: ``url`` (``/dev/ttyUSB0``, ``loop://``, …) and ``baudrate``.
    """
    port: SerialPort = _open("serial", SERIAL_BACKENDS, backend, options)
    return port


def open_can(backend: str, **options: Any) -> CanPort:
    """Open a CAN HAL port by backend name (see :data:`CAN_BACKENDS`).

    - ``emulated``: ``bus`` (:class:`~hil_bridge.ports.can_emulated.EmulatedCanBus`),
      ``node`` name, ``rx_fifo_frames``, ``tx_mailboxes``, ``filters``.
    - ``socketcand``: ``port``, ``host`` (127.0.0.1), ``channel`` (can0), ``clock``.
    - ``socketcan``: ``channel`` (can0), ``clock`` (a real SocketCAN interface).
    """
    port: CanPort = _open("CAN", CAN_BACKENDS, backend, options)
    return port
