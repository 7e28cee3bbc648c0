"""Exception tree of the hil_bridge package (wiring, time, scenarios, recording)."""


class BridgeError(Exception):
    """Base of every error raised by :mod:`hil_bridge`."""


class ScenarioError(BridgeError, ValueError):
    """A scenario file or ``--set`` override is invalid.

    The message names the key, the value given and what is allowed.
    """

    def __init__(self, key: str, value: object, allowed: str, where: str = "") -> None:
        self.key = key
        self.value = value
        self.allowed = allowed
        self.where = where
        loc = f"{where}: " if where else ""
        super().__init__(f"{loc}{key} = {value!r} is not allowed: {allowed}")


class LinkError(BridgeError):
    """A link (serial port, CAN bus) could not be opened or failed."""


class RecordingError(BridgeError):
    """An MCAP recording cannot be written, read or replayed."""
