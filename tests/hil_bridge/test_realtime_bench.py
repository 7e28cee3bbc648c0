"""Bench rehearsal: a real UART device or a real CAN interface replaces the emulated link
and no firmware process is started (the board is the firmware). Without hardware, a
pyserial ``loop://`` URL and a pty path stand for the device."""

from __future__ import annotations

import pytest

from hil_bridge import config
from hil_bridge.errors import RealtimeChildError
from hil_bridge.modes import realtime
from hil_bridge.ports.pty import PtySerialPair
from protocols.mavlink_codec import DEFAULT_SIGNING_KEY, stm32_receiver
from protocols.mavlink_messages import PositionTargetLocalNed, VisionPositionEstimate

pytestmark = [pytest.mark.realtime, pytest.mark.slow]

TICKS = 50


def _scn(*overrides: str) -> config.Config:
    return config.load("spiral").with_overrides(
        ["mode=realtime", "duration_s=1", "output.figures=false", *overrides]
    )


def test_loop_url_as_the_uart_device_runs_the_world_without_a_firmware_process() -> None:
    # pyserial's loop:// refuses a write longer than its write timeout at the port's baud
    rr = realtime.run(_scn('link.uart.port="loop://"', "link.uart.baud=921600"))
    s = rr.run.summary.as_dict()
    rt = s["realtime"]["timing"]
    assert rt["firmware_process"] is False
    assert rt["stm32"] is None
    assert rt["transports"]["uart"] == "device"
    assert rt["transports"]["uart_world"] == "device loop://"
    assert rt["world"]["ticks"] == TICKS
    assert s["firmware_state"] is None
    # the Jetson's own frames came back through the device: not for its receiver, except
    # its HEARTBEAT, which is valid in both directions
    rx = s["realtime"]["links"]["jetson_mavlink_receiver"]
    assert rx["unknown_id"] > 0
    assert set(s["realtime"]["links"]["jetson"]["telemetry"]) <= {"HEARTBEAT"}
    assert rt["measured"]["uart_stm32_to_jetson"] is False
    # no firmware: no PWM, and the deadline check never armed
    assert s["timing"]["deadline"]["pwm_ticks_received"] == 0
    assert s["timing"]["deadline"]["ticks_checked"] == 0
    assert s["ticks"] == TICKS


def test_a_pty_path_as_the_uart_device_carries_the_jetson_stream() -> None:
    board = PtySerialPair(open_slave=False)  # this test plays the board on the far end
    try:
        rr = realtime.run(_scn(f'link.uart.port="{board.slave_path}"'))
        data = b""
        while chunk := board.master.read():
            data += chunk
    finally:
        board.close()
    assert rr.run.summary.as_dict()["realtime"]["timing"]["firmware_process"] is False
    got = [r.message for r in stm32_receiver(key=DEFAULT_SIGNING_KEY).feed(data)]
    refs = [m for m in got if isinstance(m, PositionTargetLocalNed)]
    fixes = [m for m in got if isinstance(m, VisionPositionEstimate)]
    assert len(refs) == TICKS  # one reference per tick, signed with the link key
    assert len(fixes) >= TICKS - 1
    sent = rr.run.summary.as_dict()["links"]["uart_jetson_to_stm32"]["bytes_written"]
    assert sent == len(data)


@pytest.mark.parametrize(
    ("overrides", "words"),
    [
        (
            ("link.can.interface=socketcan", "link.can.channel=tasrnone0"),
            ("socketcan", "tasrnone0"),
        ),
        (('link.uart.port="/dev/tasr-no-such-tty"',), ("/dev/tasr-no-such-tty",)),
    ],
)
def test_a_missing_bench_device_fails_clearly(
    overrides: tuple[str, ...], words: tuple[str, ...]
) -> None:
    with pytest.raises(RealtimeChildError) as err:
        realtime.run(_scn(*overrides))
    assert err.value.process == "world"
    assert err.value.exitcode == 1
    for word in words:
        assert word in str(err.value)
