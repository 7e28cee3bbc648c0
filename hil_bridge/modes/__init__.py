"""The run modes. Each picks its ports and drives time; none imports another.

- :mod:`~hil_bridge.modes.inprocess`: the firmware's control law bound in-process to the
  plant, one call per tick (no links);
- :mod:`~hil_bridge.modes.lockstep`: firmware-in-the-loop over emulated UART and CAN in
  virtual time, one integer-µs scheduler;
- :mod:`~hil_bridge.modes.realtime`: world and firmware in separate processes over a pty
  and a CAN hub, paced by the wall clock.

Every mode returns a :class:`~hil_bridge.summary.RunResult` whose summary has the same keys.
"""
