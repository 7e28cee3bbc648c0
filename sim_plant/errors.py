"""Exception tree of the sim_plant package.

Misuse of the simulated plant (a parameter out of range, a pulse list of the wrong
length, time going backwards) raises these, each message naming what was wrong and what
is allowed.
"""


class PlantError(Exception):
    """Base of every error raised by :mod:`sim_plant`."""


class PlantParameterError(PlantError, ValueError):
    """A plant, actuator, disturbance or sensor parameter is out of its allowed range."""

    def __init__(self, name: str, value: object, allowed: str) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"parameter {name!r} = {value!r} is not allowed: expected {allowed}")


class PlantInputError(PlantError, ValueError):
    """A run-time input (command, pulse widths, duration, sample time) is invalid."""

    def __init__(self, name: str, value: object, allowed: str) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"input {name!r} = {value!r} is not allowed: expected {allowed}")
