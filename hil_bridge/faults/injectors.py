"""The injectors: how each catalogue entry acts on the emulator's side of the HAL.

World-side injectors attach to the wrappers of :mod:`hil_bridge.faults.hooks` (sensors,
the Jetson's UART and clock, the plant nodes' CAN ports, the plant); they work in every
mode with a world, real time included. Lockstep injectors use the scheduler, the emulated
CAN bus or the nodes themselves (bus faults, extra nodes, crashes and resets).

Every random draw comes from the fault's own generator (``fault.rng``), and every
decision depends only on simulated time and what crosses the wrapper, so a run repeats
bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from hil_bridge.errors import ScenarioError
from hil_bridge.faults.hooks import Tau, Window
from hil_bridge.faults.runtime import FaultRuntime, Injector
from protocols.can_codec import CanTransmitter
from protocols.frames import CanFrame
from protocols.logformats import iter_tlog, parse_candump_line
from protocols.mavlink_codec import JETSON_COMPONENT_ID, MAGIC_V2, frame_signature
from protocols.timing import can_frame_time_ns
from sim_plant.actuators import ActuatorParams, esc_thrust_command
from sim_plant.sensors import depth_to_pressure_pa, wrap_angle

US_PER_S = 1_000_000  # [µs/s]
SENSOR_OF = {"fix": "fix", "imu.yaw": "yaw", "depth": "depth", "dvl": "velocity"}
VECTOR_SENSORS = ("fix", "velocity")  # two components: the fix's x, y; the DVL's u, w
SPOOF_PERIOD_US = 20_000  # [µs] a spoofer sends at the genuine message's 50 Hz
YAW_SPOOF_PHASE_US = 500  # [µs] after the sensor instant: after the IMU's frame, before the tick
PWM_SPOOF_PHASE_US = 1_500  # [µs] after the STM32's PWM frames of the tick
BABBLE_MAILBOXES = 3  # a babbler keeps every mailbox of its controller full
VISION_POSITION_ID, VISION_POSITION_CRC_EXTRA = 102, 158  # VISION_POSITION_ESTIMATE
VISION_POSITION_BASE_LEN = 32  # [B] usec, x, y, z, roll, pitch, yaw (no extensions)
HEADER_LEN, CRC_LEN, SIGNATURE_LEN = 10, 2, 13  # [B] MAVLink 2
TAU_FORCE_LSB_N = 2.0**-12  # [N] TAU_ACHIEVED.TauU raw unit
TAU_SPOOF_N = 4.0  # [N] the surge τ a spoofer of the ideal rig commands: full ahead


def _rig(rt: FaultRuntime) -> Any:
    if rt.rig is None:  # the config refuses lockstep faults in other modes
        raise ScenarioError("fault", "(lockstep fault)", "mode = 'lockstep'")
    return rt.rig


def _us(seconds: float) -> int:
    return round(seconds * US_PER_S)


# --- sensors ------------------------------------------------------------------------------------


class SensorFault(Injector):
    """The position fix, the IMU yaw, the depth or the DVL: off, stuck, noise, bias, drift,
    jump, slow, delayed, intermittent, and NaN/Inf readings of the yaw, the depth and the DVL
    (the sensor node sends its invalid marker; the fix's NaN is :class:`FixGarbage`)."""

    def install(self, rt: FaultRuntime) -> None:
        self.sensor = SENSOR_OF[self.spec.target]
        self.captured: Any = None
        self.count = 0
        self.queue: deque[tuple[int, Any]] = deque()
        rt.sensors[self.sensor].faults.append(self)

    def apply(self, t_us: int, reading: Any) -> Any:
        """The reading at ``t_us`` as the faulty sensor gives it (None: nothing new)."""
        kind = self.spec.kind
        if not self.window.active(t_us):
            self.queue.clear()  # a delayed sensor back to normal: its late readings are stale
            return reading
        if kind == "off":
            return None
        if kind == "delayed":
            if reading is not None:
                self.queue.append((reading.t_us + _us(self.spec.value("delay_s")), reading))
            out = None
            while self.queue and self.queue[0][0] <= t_us:
                out = self.queue.popleft()[1]
            return out
        if reading is None:
            return None
        if kind == "stuck":
            if self.captured is None:
                self.captured = reading
            return dataclasses.replace(self.captured, t_us=reading.t_us)
        if kind == "slow":
            self.count += 1
            return reading if (self.count - 1) % self.spec.value("factor") == 0 else None
        if kind == "intermittent":
            return None if self.fault.rng.random() < self.spec.value("probability") else reading
        if kind == "nan":  # the sensor node sends its invalid marker and flags its fault
            bad = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}[self.spec.value("value")]
            if self.sensor == "yaw":
                return dataclasses.replace(reading, yaw=bad)
            if self.sensor == "velocity":
                return dataclasses.replace(reading, u=bad, w=bad)
            return dataclasses.replace(reading, depth=bad, z=-bad, pressure_pa=bad)
        return self._offset(reading, self._delta(t_us))

    def _delta(self, t_us: int) -> tuple[float, ...]:
        kind, spec = self.spec.kind, self.spec
        n = 2 if self.sensor in VECTOR_SENSORS else 1
        if kind == "noise":
            return tuple(float(v) for v in self.fault.rng.normal(0.0, spec.value("std"), n))
        value = spec.value("rate" if kind == "drift" else "offset")
        vec = value if isinstance(value, tuple) else (value,)
        if kind == "drift":
            elapsed_s = (t_us - self.window.start_us) / US_PER_S
            return tuple(v * elapsed_s for v in vec)
        return tuple(vec)  # bias, jump

    def _offset(self, r: Any, d: tuple[float, ...]) -> Any:
        if self.sensor == "fix":
            return dataclasses.replace(r, x=r.x + d[0], y=r.y + d[1])
        if self.sensor == "yaw":
            return dataclasses.replace(r, yaw=wrap_angle(r.yaw + d[0]))
        if self.sensor == "velocity":
            return dataclasses.replace(r, u=r.u + d[0], w=r.w + d[1])
        depth = r.depth + d[0]
        return dataclasses.replace(
            r, depth=depth, z=-depth if depth else 0.0, pressure_pa=depth_to_pressure_pa(depth)
        )


class FixGarbage(Injector):
    """NaN/Inf in the position fix the Jetson relays: its VISION_POSITION_ESTIMATE frames
    carry x = y = NaN (or ±Inf), signed with the link key as the Jetson signs what it
    sends; the STM32's receiver drops them as non-finite."""

    def install(self, rt: FaultRuntime) -> None:
        from hil_bridge import assembly  # noqa: PLC0415  # the link's signing configuration

        assert rt.uart is not None
        signing = assembly.signing_config(rt.cfg)
        self.key = signing.key if signing is not None else None
        self.bad = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}[self.spec.value("value")]
        rt.uart.faults.append(self)

    def on_write(self, t_us: int, data: bytes) -> bytes:
        """The Jetson's frames, its position fixes made non-finite (inside the window)."""
        if not self.window.active(t_us):
            return data
        out, pos, n = bytearray(), 0, len(data)
        while pos < n:
            if data[pos] != MAGIC_V2 or n - pos < HEADER_LEN:
                out += data[pos:]
                break
            signed = data[pos + 2] & 0x01
            end = pos + HEADER_LEN + data[pos + 1] + CRC_LEN + (SIGNATURE_LEN if signed else 0)
            frame = data[pos:end]
            msgid = frame[7] | frame[8] << 8 | frame[9] << 16
            out += self._patched(frame) if msgid == VISION_POSITION_ID else frame
            pos = end
        return bytes(out)

    def _patched(self, frame: bytes) -> bytes:
        from pymavlink.generator.mavcrc import x25crc  # noqa: PLC0415

        signed = frame[2] & 0x01
        payload = bytearray(frame[HEADER_LEN : HEADER_LEN + frame[1]])
        payload += bytes(max(0, VISION_POSITION_BASE_LEN - len(payload)))  # MAVLink 2 trims 0s
        struct.pack_into("<ff", payload, 8, self.bad, self.bad)
        while len(payload) > 1 and payload[-1] == 0:
            del payload[-1]
        header = bytearray(frame[:HEADER_LEN])
        header[1] = len(payload)
        crc = x25crc(bytes(header[1:]) + bytes(payload) + bytes((VISION_POSITION_CRC_EXTRA,)))
        out = bytes(header) + bytes(payload) + struct.pack("<H", crc.crc)
        if signed and self.key is not None:
            out += frame[-SIGNATURE_LEN:-6]  # link id and timestamp as the Jetson sent them
            out += frame_signature(self.key, out)
        return out

    def on_read(self, t_us: int, data: bytes) -> bytes:
        """Unchanged."""
        return data


# --- actuators and the plant --------------------------------------------------------------------


class ActuatorFault(Injector):
    """A dead or weak water jet, a stuck ankle servo (the full actuator chain)."""

    def install(self, rt: FaultRuntime) -> None:
        assert rt.plant_hook is not None and rt.world is not None
        self.plant = rt.world.plant_node.plant
        self.channel = self.spec.value("index") - 1  # ESC i is channel i-1, ankle i is 4+i-1
        self.held_pulse: int | None = None
        rt.plant_hook.faults.append(self)

    def inputs(self, t_us: int, pulses: tuple[int, ...], tau: Tau) -> tuple[tuple[int, ...], Tau]:
        """The pulses the jets and servos act on from ``t_us``."""
        if not self.window.active(t_us):
            return pulses, tau
        out = list(pulses)
        kind, ch = self.spec.kind, self.channel
        p = self.plant.actuator_params
        if self.spec.target == "act.servo":
            if self.held_pulse is None:  # the angle at the fault's start, held from then on
                angle = self.plant.actuators.servo_rad[ch]
                self.held_pulse = round(p.servo_center_us + angle * p.servo_us_per_rad)
            out[4 + ch] = self.held_pulse
        elif kind == "off":
            out[ch] = 0  # no pulse: the ESC falls back to neutral, the jet spins down
        else:
            thrust = esc_thrust_command(p, out[ch])
            out[ch] = _esc_pulse_for(p, self.spec.value("factor") * thrust)
        return tuple(out), tau


def _esc_pulse_for(p: ActuatorParams, thrust_n: float) -> int:
    """The ESC pulse [µs] whose steady thrust is ``thrust_n`` (the inverse of its curve)."""
    if thrust_n == 0.0:
        return int(p.esc_neutral_us)
    x = min(1.0, math.sqrt(abs(thrust_n) / p.thrust_max_n))
    span = (p.esc_max_us if thrust_n > 0 else p.esc_min_us) - p.esc_neutral_us
    d = p.esc_deadband_us + x * (abs(span) - p.esc_deadband_us)
    return int(p.esc_neutral_us + math.copysign(round(d), span))


class ActuatorNodeDead(Injector):
    """The actuator node dies: its outputs stop (no pulses: ESCs neutral, servos hold; τ = 0
    with ideal actuators), it reads no frame and sends no heartbeat."""

    def install(self, rt: FaultRuntime) -> None:
        assert rt.plant_hook is not None
        rt.plant_hook.faults.append(self)
        rt.can_ports["act"].faults.append(self)

    def inputs(self, t_us: int, pulses: tuple[int, ...], tau: Tau) -> tuple[tuple[int, ...], Tau]:
        """No pulse on any channel, no τ."""
        if not self.window.active(t_us):
            return pulses, tau
        return (0,) * len(pulses), (0.0, 0.0, 0.0)

    def on_send(self, t_us: int, arbitration_id: int, data: bytes) -> bytes | None:
        """Nothing leaves a dead node."""
        return None if self.window.active(t_us) else data

    def on_recv(self, t_us: int, frame: CanFrame) -> CanFrame | None:
        """Nothing reaches it."""
        return None if self.window.active(t_us) else frame


class EnvironmentFault(Injector):
    """A disturbance impulse (Ω added) or a current step, over the fault's window."""

    def install(self, rt: FaultRuntime) -> None:
        assert rt.disturbance is not None
        if self.spec.kind == "impulse":
            rt.disturbance.omegas.append((self.window, self.spec.value("omega")))
        else:
            rt.disturbance.currents.append((self.window, self.spec.value("velocity")))


class PlantChange(Injector):
    """The plant changes mid-run: input gains (a lost jet's thrust) or damping (drag)."""

    def install(self, rt: FaultRuntime) -> None:
        assert rt.plant_hook is not None and rt.world is not None
        self.plant = rt.world.plant_node.plant
        self.nominal: Any = None
        rt.plant_hook.faults.append(self)

    def inputs(self, t_us: int, pulses: tuple[int, ...], tau: Tau) -> tuple[tuple[int, ...], Tau]:
        """Change the plant's coefficients from the window's start, restore them at its end."""
        active = self.window.active(t_us)
        if active and self.nominal is None:
            self.nominal = self.plant.params
            factor = self.spec.value("factor")
            gain = factor if self.spec.target == "plant.gain" else 1.0
            damping = factor if self.spec.target == "plant.drag" else 1.0
            self.plant.params = self.nominal.scaled(damping=damping, gain=gain)
        elif not active and self.nominal is not None and t_us >= self.window.start_us:
            self.plant.params, self.nominal = self.nominal, None
        return pulses, tau


# --- the UART -----------------------------------------------------------------------------------


class UartFault(Injector):
    """The Jetson's UART: off (both ways), byte loss, bit errors, a noise burst, replay."""

    def install(self, rt: FaultRuntime) -> None:
        assert rt.uart is not None
        self.frames: deque[tuple[int, bytes]] = deque()
        if self.spec.kind == "replay":
            self.frames = deque(_tlog_frames(Path(self.spec.value("file")),
                                             _us(self.spec.value("offset_s"))))  # fmt: skip
        rt.uart.faults.append(self)

    def on_write(self, t_us: int, data: bytes) -> bytes:
        """What of the Jetson's bytes reaches the line."""
        if not self.window.active(t_us) or not data:
            return data
        kind, rng = self.spec.kind, self.fault.rng
        if kind == "off":
            return b""
        buf = np.frombuffer(data, dtype=np.uint8)
        if kind == "loss":
            return bytes(buf[rng.random(len(buf)) >= self.spec.value("probability")])
        if kind == "bit_errors":
            flips = rng.random((len(buf), 8)) < self.spec.value("ber")
            return bytes(buf ^ np.packbits(flips, axis=1)[:, 0])
        if kind == "burst":
            return bytes(buf ^ rng.integers(1, 256, len(buf), dtype=np.uint8))
        # replay: the recorded Jetson frames due by now (relative to the fault's start)
        due = t_us - self.window.start_us
        out = bytearray(data)
        while self.frames and self.frames[0][0] <= due:
            out += self.frames.popleft()[1]
        return bytes(out)

    def on_read(self, t_us: int, data: bytes) -> bytes:
        """The STM32's bytes: lost while the cable is cut."""
        return b"" if self.spec.kind == "off" and self.window.active(t_us) else data


def _tlog_frames(path: Path, offset_us: int) -> list[tuple[int, bytes]]:
    """The Jetson's MAVLink 2 frames of a tlog: (time after ``offset_us`` [µs], frame)."""
    try:
        records = list(iter_tlog(path.read_bytes()))
    except OSError as exc:
        raise ScenarioError("fault.file", str(path), f"a readable .tlog ({exc.strerror})") from exc
    jetson = [(t, f) for t, f in records if f[0] == MAGIC_V2 and f[6] == JETSON_COMPONENT_ID]
    if not jetson:
        return []
    t0 = jetson[0][0] + offset_us
    return [(t - t0, f) for t, f in jetson if t >= t0]


# --- CAN: the bus, its nodes, extra nodes --------------------------------------------------------


class CanBusFault(Injector):
    """Frames dropped or corrupted on the emulated bus (selected by identifier, seeded)."""

    side = "lockstep"

    def install(self, rt: FaultRuntime) -> None:
        from hil_bridge.ports.can_faults import CanFault, FaultKind  # noqa: PLC0415

        bus = _rig(rt).bus
        spec, rng = self.spec, self.fault.rng
        p = float(spec.value("probability"))
        kind = FaultKind.DROP if spec.kind == "drop" else FaultKind.CORRUPT
        extra: dict[str, Any] = {}
        if kind is FaultKind.CORRUPT:
            extra = {"byte_index": spec.value("byte"), "xor_mask": spec.value("mask")}
        ids = frozenset(spec.value("ids"))
        if self.fault.origin.startswith("faults."):
            # the first fault keys: the bus's own generator, as they always drew
            bus.inject(CanFault(kind, probability=p, arbitration_ids=ids, **extra))
            return
        bus.inject(
            CanFault(
                kind,
                arbitration_ids=ids,
                start_us=self.window.start_us,
                end_us=self.window.end_us,
                predicate=lambda _frame: bool(rng.random() < p),
                **extra,
            )
        )


class CanNodeOff(Injector):
    """A plant node goes bus-off: it neither sends nor receives."""

    def install(self, rt: FaultRuntime) -> None:
        rt.can_ports[self.spec.target.split(".")[1]].faults.append(self)

    def on_send(self, t_us: int, arbitration_id: int, data: bytes) -> bytes | None:
        """Refused while bus-off."""
        return None if self.window.active(t_us) else data

    def on_recv(self, t_us: int, frame: CanFrame) -> CanFrame | None:
        """Lost while bus-off."""
        return None if self.window.active(t_us) else frame


def _fault_node(rt: FaultRuntime, fault_index: int, mailboxes: int) -> Any:
    """A transmit-only node of the fault on the bus (its acceptance filter takes nothing)."""
    from hil_bridge.ports.can_emulated import CanFilter  # noqa: PLC0415

    never = CanFilter(0x7FF, 0x7FF)  # only id 0x7FF, which no node of the rig sends
    return _rig(rt).bus.attach(
        f"fault{fault_index}", rx_fifo_frames=1, tx_mailboxes=mailboxes, filters=[never]
    )


class _Periodic:
    """``cb(now)`` every ``period_us`` from a window's start (+ ``phase_us``) to its end."""

    def __init__(
        self, rt: FaultRuntime, window: Window, period_us: int, phase_us: int, cb: Any
    ) -> None:
        self.sched = _rig(rt).sched
        self.window, self.period_us, self.cb = window, period_us, cb
        self.first_us = window.start_us + phase_us
        self.handle: Any = None
        self.sched.at(max(self.first_us, self.sched.now_us), self._begin, priority=3)

    def _begin(self, now: int) -> None:
        self.handle = self.sched.every(
            self.period_us, self._tick, phase_us=self.first_us % self.period_us, priority=3
        )

    def _tick(self, now: int) -> None:
        if self.window.active(now):
            self.cb(now)
        elif self.window.end_us is not None and now >= self.window.end_us:
            self.handle.cancel()


class CanTraffic(Injector):
    """A babbling node (top-priority frames back to back) or benign periodic extra load."""

    side = "lockstep"

    def install(self, rt: FaultRuntime) -> None:
        spec = self.spec
        dlc, fid = int(spec.value("dlc")), int(spec.value("id"))
        if spec.kind == "babble":
            frame_us = can_frame_time_ns(dlc, rt.cfg.link.can.bitrate) // 1000
            period = max(1, frame_us)
            node = _fault_node(rt, self.fault.index, BABBLE_MAILBOXES)
        else:
            period = int(spec.value("period_us"))
            node = _fault_node(rt, self.fault.index, 3)
        payload = bytes(range(dlc))
        _Periodic(rt, self.window, period, 0, lambda now: node.send(fid, payload))


class CanSpoof(Injector):
    """A node impersonating the IMU (IMU_YAW) or the STM32 (PWM_CMD_*), with valid E2E."""

    side = "lockstep"

    def install(self, rt: FaultRuntime) -> None:
        node = _fault_node(rt, self.fault.index, 8)
        tx = CanTransmitter()
        if self.spec.target == "can.yaw":
            raw = round(float(self.spec.value("value")) / 1e-4)  # IMU_YAW.Yaw LSB [rad]

            def send(now: int) -> None:
                node.send(*tx.frame("IMU_YAW", [raw, 0]))

            phase = YAW_SPOOF_PHASE_US
        elif rt.cfg.actuators == "ideal":  # the ideal rig's actuator command is the τ frame
            tau_raw = [round(TAU_SPOOF_N / TAU_FORCE_LSB_N) - 1, 0, 0]

            def send(now: int) -> None:
                node.send(*tx.frame("TAU_ACHIEVED", tau_raw))

            phase = PWM_SPOOF_PHASE_US
        else:
            pulses = [int(self.spec.value("pulse_us"))] * 4 + [1500] * 14

            def send(now: int) -> None:
                for fid, data in tx.pwm_frames(pulses):
                    node.send(fid, data)

            phase = PWM_SPOOF_PHASE_US
        _Periodic(rt, self.window, SPOOF_PERIOD_US, phase, send)


class CanReplay(Injector):
    """Frames of a recorded run's candump log replayed on the bus at their recorded pace."""

    side = "lockstep"

    def install(self, rt: FaultRuntime) -> None:
        path = Path(self.spec.value("file"))
        ids = set(self.spec.value("ids"))
        offset = _us(self.spec.value("offset_s"))
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError("fault.file", str(path), "a readable candump .log") from exc
        frames = [f for line in lines if line.strip() and (f := parse_candump_line(line))[2] in ids]
        node = _fault_node(rt, self.fault.index, 8)
        sched = _rig(rt).sched
        if not frames:
            return
        t0 = frames[0][0] + offset
        start = self.window.start_us
        for t, _channel, fid, data in frames:
            at = start + t - t0
            if t < t0 or (self.window.end_us is not None and at >= self.window.end_us):
                continue

            def send(now: int, fid: int = fid, data: bytes = data) -> None:
                if self.window.active(now):
                    node.send(fid, data)

            sched.at(at, send, priority=3)


# --- the nodes: the Jetson and the STM32 ---------------------------------------------------------


__all__ = [
    "ActuatorFault",
    "ActuatorNodeDead",
    "CanBusFault",
    "CanNodeOff",
    "CanReplay",
    "CanSpoof",
    "CanTraffic",
    "EnvironmentFault",
    "FixGarbage",
    "PlantChange",
    "SensorFault",
    "UartFault",
]
