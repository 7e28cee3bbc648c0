"""Recording of a run: MCAP channels for Foxglove, inspection and replay; tlog and candump.

=====================  ==================================================================
module                 what
=====================  ==================================================================
recorder               :class:`Recorder` (crash-safe MCAP writer), :func:`read_messages`,
                       :func:`summarize`, :func:`recover`, the JSON decoder factory
channels               THE table of channels (topic → schema) and :func:`register_channels`
schemas                the ``tasr.*`` JSON schemas
foxglove_schemas       Foxglove's well-known schemas used (FrameTransform, SceneUpdate, Log)
messages               builders of the ``tasr.*`` messages (no I/O)
foxglove_messages      builders of the Foxglove messages (no I/O)
events                 state changes, stale inputs and CAN faults as ``foxglove.Log``
writer                 :class:`ChannelWriter`: registers the table, writes a mode's ticks
logs                   :class:`TlogWriter` (``run.tlog``), :class:`CandumpWriter` (``run.log``)
=====================  ==================================================================
"""

from __future__ import annotations

from hil_bridge.recording.channels import CHANNELS, ChannelSpec, register_channels
from hil_bridge.recording.logs import CandumpWriter, TlogWriter
from hil_bridge.recording.messages import b64, can_frame_message, uart_chunk_message
from hil_bridge.recording.recorder import (
    DEFAULT_CHUNK_SIZE,
    JsonDecoderFactory,
    Recorder,
    RecoverResult,
    read_messages,
    recover,
    summarize,
)
from hil_bridge.recording.schemas import CAN_FRAME_SCHEMA, UART_CHUNK_SCHEMA, bytes_field
from hil_bridge.recording.writer import ChannelWriter, TickView

__all__ = [
    "CAN_FRAME_SCHEMA",
    "CHANNELS",
    "DEFAULT_CHUNK_SIZE",
    "UART_CHUNK_SCHEMA",
    "CandumpWriter",
    "ChannelSpec",
    "ChannelWriter",
    "JsonDecoderFactory",
    "Recorder",
    "RecoverResult",
    "TickView",
    "TlogWriter",
    "b64",
    "bytes_field",
    "can_frame_message",
    "read_messages",
    "recover",
    "register_channels",
    "summarize",
    "uart_chunk_message",
]
