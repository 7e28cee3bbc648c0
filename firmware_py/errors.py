"""Exception tree of the firmware package.

Infrastructure misuse (bad parameters, a HAL used wrongly) raises these. Firmware logic
itself never raises on bad data: it saturates, drops, counts and flags, as C firmware does.
"""


class FirmwareError(Exception):
    """Base of every error raised by :mod:`firmware_py`."""


class ParameterError(FirmwareError, ValueError):
    """A controller or planner parameter is out of its allowed range."""

    def __init__(self, name: str, value: object, allowed: str) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"parameter {name!r} = {value!r} is not allowed: expected {allowed}")


class TrajectoryError(FirmwareError, ValueError):
    """A trajectory definition cannot produce a feasible reference."""


class QFormatError(ParameterError):
    """A fixed-point format, shift or table index is outside what a primitive supports.

    Raised for programming errors that a C compiler would reject or that are undefined
    behaviour in C (a shift count out of range, a Q format with too many fraction bits,
    a counter index outside the counter array). Arithmetic on valid operands never raises.
    """


class VectorFormatError(FirmwareError, ValueError):
    """A golden-vector file set is malformed: wrong header, checksum or parameters."""
