"""Exception tree of the protocols package.

Decoders never raise on bad bytes (they drop and count, as firmware does); these are for
misuse: encoding a value that cannot be represented, a broken database, a bad config.
"""


class ProtocolError(Exception):
    """Base of every error raised by :mod:`protocols`."""


class EncodeError(ProtocolError, ValueError):
    """A value cannot be encoded into its wire field."""


class DatabaseError(ProtocolError):
    """The CAN database (DBC) is missing or inconsistent with the code."""


class BudgetError(ProtocolError):
    """A link configuration does not fit its per-tick budget."""


class LogFormatError(ProtocolError, ValueError):
    """A log line or record (candump ``.log``, MAVLink tlog) is malformed."""
