"""THE channels of a run's ``run.mcap``: one table, topic → schema, for every run mode.

The lockstep run and the real-time run both call :func:`register_channels` first, so a
recording from either mode declares the same topics with the same schemas, in the same
order; a mode that does not observe something leaves that channel empty (``written by``
below). Messages are built by :mod:`~hil_bridge.recording.messages` (``tasr.*``) and
:mod:`~hil_bridge.recording.foxglove_messages` (``foxglove.*``).

=========================  ============================  ==================================
topic                      schema                        written by
=========================  ============================  ==================================
/tick                      tasr.Tick                     both, one per tick
/timing                    tasr.TickTiming               both, one per tick once it is over
/timing/realtime           tasr.RealtimeTickTiming       real time, one per tick
/stm32/io                  tasr.Stm32TickIo              lockstep, one per firmware tick
/uart/jetson_to_stm32      tasr.UartChunk                lockstep, one per write()
/uart/stm32_to_jetson      tasr.UartChunk                lockstep, one per write()
/can/frames                tasr.CanFramesOfTick          both, per tick with frames
/mavlink/decoded           tasr.DecodedMavlinkOfTick     lockstep, per tick with messages
/can/decoded               tasr.DecodedCanOfTick         both, per tick with frames
/tf/truth                  foxglove.FrameTransform       both, one per tick
/tf/reference              foxglove.FrameTransform       both, one per tick
/tf/leso                   foxglove.FrameTransform       lockstep, per tick with a control
                                                         result (needs the position fix)
/scene                     foxglove.SceneUpdate          both, once at t = 0
/log                       foxglove.Log                  both, per event
=========================  ============================  ==================================
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

from hil_bridge.ports.taps import IO_SCHEMA
from hil_bridge.recording.foxglove_schemas import (
    FRAME_TRANSFORM_SCHEMA,
    LOG_SCHEMA,
    SCENE_UPDATE_SCHEMA,
)
from hil_bridge.recording.schemas import (
    CAN_TICK_SCHEMA,
    DECODED_SCHEMA,
    RT_TIMING_SCHEMA,
    TICK_SCHEMA,
    TIMING_SCHEMA,
    UART_CHUNK_SCHEMA,
    can_decoded_schema,
)

__all__ = [
    "CAN_DECODED",
    "CAN_FRAMES",
    "CHANNELS",
    "IO",
    "LOG",
    "MAVLINK_DECODED",
    "RT_TIMING",
    "SCENE",
    "TF_LESO",
    "TF_REFERENCE",
    "TF_TRUTH",
    "TICK",
    "TIMING",
    "UART_TOPICS",
    "ChannelSpec",
    "register_channels",
    "schema_of",
]

TICK = "/tick"
TIMING = "/timing"
RT_TIMING = "/timing/realtime"
IO = "/stm32/io"
UART_TOPICS = {  # link direction → topic
    "jetson_to_stm32": "/uart/jetson_to_stm32",
    "stm32_to_jetson": "/uart/stm32_to_jetson",
}
CAN_FRAMES = "/can/frames"
MAVLINK_DECODED = "/mavlink/decoded"
CAN_DECODED = "/can/decoded"
TF_TRUTH = "/tf/truth"
TF_REFERENCE = "/tf/reference"
TF_LESO = "/tf/leso"
SCENE = "/scene"
LOG = "/log"


@dataclass(frozen=True, slots=True)
class ChannelSpec:
    """One channel: its topic and its JSON schema (whose ``title`` names the schema)."""

    topic: str
    schema: Mapping[str, Any]

    @property
    def schema_name(self) -> str:
        """The MCAP schema name (the schema's ``title``)."""
        return str(self.schema["title"])


CHANNELS: tuple[ChannelSpec, ...] = (
    ChannelSpec(TICK, TICK_SCHEMA),
    ChannelSpec(TIMING, TIMING_SCHEMA),
    ChannelSpec(RT_TIMING, RT_TIMING_SCHEMA),
    ChannelSpec(IO, IO_SCHEMA),
    *(ChannelSpec(topic, UART_CHUNK_SCHEMA) for topic in UART_TOPICS.values()),
    ChannelSpec(CAN_FRAMES, CAN_TICK_SCHEMA),
    ChannelSpec(MAVLINK_DECODED, DECODED_SCHEMA),
    ChannelSpec(CAN_DECODED, can_decoded_schema()),
    ChannelSpec(TF_TRUTH, FRAME_TRANSFORM_SCHEMA),
    ChannelSpec(TF_REFERENCE, FRAME_TRANSFORM_SCHEMA),
    ChannelSpec(TF_LESO, FRAME_TRANSFORM_SCHEMA),
    ChannelSpec(SCENE, SCENE_UPDATE_SCHEMA),
    ChannelSpec(LOG, LOG_SCHEMA),
)
_BY_TOPIC = {c.topic: c for c in CHANNELS}


class _Registers(Protocol):
    def channel(self, topic: str, schema: Mapping[str, Any]) -> int: ...


def register_channels(recorder: _Registers) -> None:
    """Register every channel of :data:`CHANNELS` on ``recorder``, in table order."""
    for c in CHANNELS:
        recorder.channel(c.topic, c.schema)


def schema_of(topic: str) -> Mapping[str, Any]:
    """The schema of ``topic`` (KeyError names the known topics)."""
    try:
        return _BY_TOPIC[topic].schema
    except KeyError:
        raise KeyError(f"{topic!r} is not a recording channel: {', '.join(_BY_TOPIC)}") from None
