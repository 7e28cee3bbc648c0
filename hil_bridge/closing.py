"""A mixin for resources used as context managers: ``with X(...) as x:`` closes x on exit."""

from __future__ import annotations

from types import TracebackType
from typing import Self


class ClosesOnExit:
    """``__enter__`` returns the object; ``__exit__`` calls its ``close()``."""

    def close(self) -> None:
        """Release the resource (each subclass implements it)."""
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
