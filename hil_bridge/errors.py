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


class StateError(BridgeError, ValueError):
    """A node's persistent-storage file (``--state DIR``) cannot be read or written."""


class RecordingError(BridgeError):
    """An MCAP recording cannot be written, read or replayed."""


class LinkConfigError(LinkError, ValueError):
    """A link, bus or transport parameter is out of its allowed range."""


class FrameError(LinkError, ValueError):
    """A frame handed to a link cannot be carried (identifier or length out of range)."""


class PeerClosedError(LinkError):
    """The other end of a real-time link (pty, socket) went away."""


class BackendError(LinkError, ValueError):
    """A transport backend name is unknown or its options are wrong."""


class SchedulerError(BridgeError, ValueError):
    """An event was scheduled in the past, or a period/phase is not allowed."""


class StopRun(BridgeError):  # noqa: N818  # a clean stop, not an error
    """Raised by a scheduled callback to end ``run_until`` cleanly (not a failure)."""


class RecordingInterrupted(RecordingError):  # noqa: N818  # a signal, not a fault
    """SIGTERM arrived while recording; the file was finished before this was raised."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"recording interrupted by signal {signum}; the file was finished")


class Interrupted(KeyboardInterrupt):  # a signal, not a fault
    """Ctrl-C (SIGINT), raised by the signal handlers of the command and of a recording.

    A subclass, never ``KeyboardInterrupt`` itself: CPython 3.11 marks the process to die
    by SIGINT at exit when a bare ``KeyboardInterrupt`` leaves code run by ``exec`` of a
    string (a dataclass being built, say), even if ``main`` catches it afterwards; it
    compares the type exactly, so a subclass leaves the exit status ours (130).
    """


class RealtimeError(BridgeError):
    """A real-time run could not start, or one of its processes failed or hung."""


class RealtimeChildError(RealtimeError):
    """A process of a real-time run died or reported an error.

    ``process`` names it ("firmware" or "world"), ``exitcode`` is its exit status (negative:
    the signal that ended it; None: still running when the run was abandoned), ``detail``
    what it reported.
    """

    def __init__(self, process: str, exitcode: int | None, detail: str, others: str = "") -> None:
        self.process = process
        self.exitcode = exitcode
        self.detail = detail
        how = "" if exitcode is None else f" (exit code {exitcode})"
        extra = f"; {others}" if others else ""
        super().__init__(f"the {process} process failed{how}: {detail}{extra}")


class RunInterrupted(RecordingInterrupted):
    """SIGTERM arrived during a real-time run; its processes were stopped first."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.args = (f"real-time run interrupted by signal {signum}; its processes were stopped",)


class RunAborted(BridgeError, RuntimeError):  # noqa: N818  # a planned stop, not a fault
    """The run was stopped on purpose mid-way (``faults.stop_after_s``, crash rehearsal)."""


class CampaignError(BridgeError):
    """A campaign cannot go on: its results table, its output folder or its cluster."""
