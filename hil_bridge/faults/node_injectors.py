"""Node faults: the Jetson crashes, restarts or runs a wrong clock; the STM32 resets, overruns
its ticks or hangs; the run aborts (crash rehearsal). Events of the lockstep mode's nodes."""

from __future__ import annotations

from typing import Any

from firmware_py.stm32.hal import Hal
from hil_bridge.faults.injectors import _rig, _us
from hil_bridge.faults.runtime import FaultRuntime, Injector

US_PER_S = 1_000_000  # [µs/s]
SENSOR_OF = {"fix": "fix", "imu.yaw": "yaw", "depth": "depth"}
SPOOF_PERIOD_US = 20_000  # [µs] a spoofer sends at the genuine message's 50 Hz
YAW_SPOOF_PHASE_US = 500  # [µs] after the sensor instant: after the IMU's frame, before the tick
PWM_SPOOF_PHASE_US = 1_500  # [µs] after the STM32's PWM frames of the tick
BABBLE_MAILBOXES = 3  # a babbler keeps every mailbox of its controller full
VISION_POSITION_ID, VISION_POSITION_CRC_EXTRA = 102, 158  # VISION_POSITION_ESTIMATE
VISION_POSITION_BASE_LEN = 32  # [B] usec, x, y, z, roll, pitch, yaw (no extensions)
HEADER_LEN, CRC_LEN, SIGNATURE_LEN = 10, 2, 13  # [B] MAVLink 2
TAU_FORCE_LSB_N = 2.0**-12  # [N] TAU_ACHIEVED.TauU raw unit
TAU_SPOOF_N = 4.0  # [N] the surge τ a spoofer of the ideal rig commands: full ahead


class JetsonCrash(Injector):
    """The Jetson stops (crash), or stops and boots again after the window (restart)."""

    side = "lockstep"

    def install(self, rt: FaultRuntime) -> None:
        rig = _rig(rt)
        rt.down.setdefault("jetson", []).append(self.window)
        if self.spec.kind == "restart" and self.window.end_us is not None:

            def boot(now: int) -> None:
                from hil_bridge import assembly  # noqa: PLC0415  # the composition root

                assert rt.world is not None and rt.ports is not None
                fresh = assembly.make_jetson(rt.cfg, rt.world.planner, rt.ports)
                rig.plant_node.on_fix = fresh.set_fix
                rig.replace_jetson(fresh)

            rig.sched.at(self.window.end_us, boot, priority=0)


class JetsonClock(Injector):
    """The Jetson's clock steps by an offset, or drifts at a rate, from the window's start."""

    def install(self, rt: FaultRuntime) -> None:
        assert rt.jetson_clock is not None
        rt.jetson_clock.faults.append(self)

    def offset_us(self, t_us: int) -> int:
        """[µs] the clock's error at true time ``t_us``."""
        if not self.window.active(t_us):
            return 0
        if self.spec.kind == "clock_offset":
            return _us(self.spec.value("offset_s"))
        return round((t_us - self.window.start_us) * float(self.spec.value("ppm")) * 1e-6)


class Stm32Reset(Injector):
    """A brown-out: the STM32 resets and a fresh firmware boots on the same HAL."""

    side = "lockstep"

    def install(self, rt: FaultRuntime) -> None:
        rig = _rig(rt)

        rig.sched.at(self.window.start_us, lambda now: reset_firmware(rt, rig), priority=0)


class Stm32Overrun(Injector):
    """The STM32's ticks take ``overrun_us`` while the window lasts (or hang: a tick that
    never ends). The firmware's clock shows each tick's length when it reads the time
    after the tick's start; a tick due while the previous one runs does not start (the PWM
    timers repeat their last pulses, nothing else happens); a tick running past the
    independent watchdog's timeout resets the STM32: a fresh firmware on the same HAL."""

    side = "lockstep"

    def install(self, rt: FaultRuntime) -> None:
        self.rig = _rig(rt)
        self.rt = rt
        self.busy_until_us = -1  # [µs] the running tick ends (or the watchdog fires) then
        self.hung = False  # a hang is one tick that never ends
        hang = self.spec.kind == "hang"
        self.length_us = 1 << 40 if hang else int(self.spec.value("overrun_us"))
        rt.overruns.append(self)

    def tick_starts(self, now: int) -> bool:
        """True when the STM32's tick due at ``now`` runs (and how long it takes is set)."""
        if now < self.busy_until_us:
            return False  # still running the tick before
        if not self.window.active(now) or self.hung:
            return True
        self.hung = self.spec.kind == "hang"
        watchdog_us = self.rig.app.config.health.timing.watchdog_us
        if self.length_us > watchdog_us:
            # the tick never reaches its end: stuck from its start until the independent
            # watchdog resets the STM32 (a fresh firmware then runs the next tick)
            self.busy_until_us = now + watchdog_us
            self.rig.sched.at(now + watchdog_us, self._watchdog_reset, priority=0)
            return False
        clock = self.rt.stm32_clock
        assert clock is not None
        clock.stretch_us = self.length_us
        self.busy_until_us = now + self.length_us
        return True

    def _watchdog_reset(self, now: int) -> None:
        reset_firmware(self.rt, self.rig)


def reset_firmware(rt: FaultRuntime, rig: Any) -> None:
    """The STM32 resets: a fresh firmware on the same HAL (RAM lost, flash kept)."""
    from hil_bridge import assembly  # noqa: PLC0415  # the composition root

    old = rig.app
    rt.retired_apps.append(old)
    rig.replace_app(
        assembly.build_firmware(rt.cfg, Hal(old.clock, old.uart, old.can, old.pwm, old.nv))
    )


class RunAbort(Injector):
    """The run stops at the fault's start (a crash of the emulator, rehearsed)."""

    side = "lockstep"

    def install(self, rt: FaultRuntime) -> None:
        rt.aborts.append(self.fault)


__all__ = ["JetsonClock", "JetsonCrash", "RunAbort", "Stm32Overrun", "Stm32Reset", "reset_firmware"]
