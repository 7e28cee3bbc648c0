"""The processes of the real-time mode (:mod:`hil_bridge.modes.realtime`).

- :mod:`.plan`: which transports the scenario selects;
- :mod:`.sides`: the firmware side and the world side, each built by the assembly;
- :mod:`.child`: a process's entry point and its conversation with the coordinator;
- :mod:`.supervisor`: starting, watching and stopping the processes;
- :mod:`.reports` and :mod:`.results`: what they send back and how it is merged.
"""
