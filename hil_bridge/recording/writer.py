"""One tick of a run onto the shared channels, the same way in every run mode.

A mode hands each tick to :meth:`ChannelWriter.tick` as a :class:`TickView` (what it
observed, in plain values); the writer builds ``/tick``, the three ``/tf/*`` frames and
the ``/log`` events from it, keeping the event detector's state between ticks. The
mode-specific channels (``/stm32/io``, ``/uart/*``, ``/can/*``, ``/timing*``) are written
by the mode with the builders of :mod:`~hil_bridge.recording.messages`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from hil_bridge.recording import channels, templates
from hil_bridge.recording.events import EventState, Freshness, can_fault_events, firmware_events
from hil_bridge.recording.foxglove_messages import (
    LESO_FRAME,
    REFERENCE_FRAME,
    TRUTH_FRAME,
    Point,
    decimate,
    frame_transform,
    scene_update,
)
from hil_bridge.recording.messages import tick_message

if TYPE_CHECKING:
    from hil_bridge.ports.can_faults import BusFrame

__all__ = ["ChannelWriter", "TickView"]

NS_PER_US = 1000


class _Writes(Protocol):
    def channel(self, topic: str, schema: Mapping[str, Any]) -> int: ...

    def write(self, topic: str, t_ns: int, message: Mapping[str, Any]) -> None: ...


@dataclass(frozen=True, slots=True)
class TickView:
    """One control tick as a run mode observed it (plain values, SI units)."""

    k: int  # tick index
    t_us: int  # [µs] sensor instant t_k (truth and reference are for it)
    log_t_us: int  # [µs] when the tick's messages are logged: the firmware tick's time
    state: str  # firmware state name after the tick
    truth: Sequence[float]  # x, y, z [m], θ [rad], u [m/s], r [rad/s], w [m/s]
    reference: Sequence[float]  # the same, of the planner's reference for t_k
    errors: Sequence[float]  # x_e, y_e, z_e [m], θ_e [rad] (Eq. 15, truth)
    firmware: Mapping[str, Any]  # the control output record; empty without a result
    tau_acting: Sequence[float]  # τu [N], τw [N], τr [N·m] acting at t_k
    ages_us: Sequence[int | None] | None = None  # [µs] per input, None: not observed
    pwm_us: Sequence[int] | None = None  # [µs] committed pulses, None: not observed
    fix_xy: tuple[float, float] | None = None  # [m] the position fix the law used


class ChannelWriter:
    """Registers the channel table on a recorder, then writes ticks and events onto it.

    ``limits`` are the firmware's input age limits (for the stale-input events); None
    reports state changes only.
    """

    def __init__(self, recorder: _Writes, limits: Freshness | None = None) -> None:
        channels.register_channels(recorder)
        self._rec = recorder
        self._limits = limits
        self._events = EventState()
        # a recorder that takes a message as its JSON text gets the templates' text
        self._text: Callable[[str, int, str], None] | None = getattr(recorder, "write_text", None)

    def write_text(
        self, topic: str, t_ns: int, text: str | None, message: Callable[[], Any]
    ) -> None:
        """One message as text when the recorder takes text and a template built it, else
        as the dict ``message()`` builds (the same bytes either way)."""
        if text is not None and self._text is not None:
            self._text(topic, t_ns, text)
        else:
            self._rec.write(topic, t_ns, message())

    @property
    def takes_text(self) -> bool:
        """Whether the recorder takes messages as JSON text (the templates are worth it)."""
        return self._text is not None

    def write(self, topic: str, t_ns: int, message: Mapping[str, Any]) -> None:
        """One message on one of the table's channels (the recorder's ``write``)."""
        self._rec.write(topic, t_ns, message)

    def scene(self, t_ns: int, path: Sequence[Point]) -> None:
        """Write the scene once: the reference path (decimated), robot and marker."""
        self._rec.write(channels.SCENE, t_ns, scene_update(t_ns, decimate(path)))

    def tick(self, v: TickView) -> None:
        """/tick, /tf/truth, /tf/reference, /tf/leso (with a control result) and /log."""
        rec, t_ns = self._rec, v.log_t_us * NS_PER_US
        text = self._text
        fw = v.firmware
        if text is not None:  # the same messages, as text from the templates
            values = tuple(fw.values()) if tuple(fw) == templates.FIRMWARE_NAMES else None
            tick_text = (
                templates.tick(
                    v.t_us * 1e-6,
                    v.state,
                    truth=v.truth,
                    reference=v.reference,
                    errors=v.errors,
                    firmware=values,
                    tau_acting=v.tau_acting,
                    ages_us=v.ages_us,
                    pwm_us=v.pwm_us,
                )
                if values is not None or not fw
                else None
            )
        if text is None or tick_text is None:
            rec.write(
                channels.TICK,
                t_ns,
                tick_message(
                    v.t_us * 1e-6,
                    v.state,
                    truth=v.truth,
                    reference=v.reference,
                    errors=v.errors,
                    firmware=fw,
                    tau_acting=v.tau_acting,
                    ages_us=v.ages_us,
                    pwm_us=v.pwm_us,
                ),
            )
        else:
            text(channels.TICK, t_ns, tick_text)
        t_k_ns = v.t_us * NS_PER_US
        for topic, frame, pose in (
            (channels.TF_TRUTH, TRUTH_FRAME, v.truth),
            (channels.TF_REFERENCE, REFERENCE_FRAME, v.reference),
        ):
            x, y, z, theta = pose[:4]
            tf = templates.frame_transform(t_k_ns, frame, (x, y, z), theta) if text else None
            if text is None or tf is None:
                rec.write(topic, t_ns, frame_transform(t_k_ns, frame, (x, y, z), theta))
            else:
                text(topic, t_ns, tf)
        if v.fix_xy is not None and "z1w" in fw and "z1r" in fw:
            # the firmware's view: its position fix, the LESO's depth and yaw
            fx, fy = v.fix_xy
            tf = templates.frame_transform(t_ns, LESO_FRAME, (fx, fy, fw["z1w"]), fw["z1r"])
            if text is None or tf is None:
                leso = frame_transform(t_ns, LESO_FRAME, (fx, fy, fw["z1w"]), fw["z1r"])
                rec.write(channels.TF_LESO, t_ns, leso)
            else:
                text(channels.TF_LESO, t_ns, tf)
        self._events, logs = firmware_events(self._events, t_ns, v.state, v.ages_us, self._limits)
        for log in logs:
            rec.write(channels.LOG, t_ns, log)

    def can_faults(self, t_ns: int, frames: Iterable[BusFrame]) -> None:
        """/log warnings for the frames an injected fault acted on, logged at ``t_ns`` [ns]
        (when they were drained: /log stays in time order) and stamped at their end of frame.
        """
        for log in can_fault_events(frames):
            self._rec.write(channels.LOG, t_ns, log)
