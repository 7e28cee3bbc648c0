"""The coordinator's side of a real-time run: start the processes, route their messages,
stop them whatever happens, and turn SIGTERM into :class:`~hil_bridge.errors.RunInterrupted`."""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from multiprocessing.connection import wait as mp_wait
from types import FrameType
from typing import Any, NoReturn

from hil_bridge.config import Config
from hil_bridge.errors import BridgeError, RealtimeChildError, RealtimeError, RunInterrupted
from hil_bridge.ports.socketcand_hub import SocketcandHub
from hil_bridge.processes.child import child_main
from hil_bridge.processes.plan import LinkPlan

STOP_TIMEOUT_S = 2.0  # [s] for a stopped process to exit before it is terminated
# [s] after a failure, the longest wait for every process to report and exit: the loop ends
# as soon as they have (milliseconds when idle), so a loaded machine costs only what it needs
SETTLE_S = 15.0


@dataclass
class _Child:
    name: str
    proc: Any  # multiprocessing.context.SpawnProcess
    conn: Connection
    error: str | None = None
    eof: bool = False
    finished: bool = False  # sent what was waited for last


@dataclass
class Supervisor:
    """Starts the processes, routes their messages, and stops them whatever happens."""

    ctx: Any
    children: dict[str, _Child] = field(default_factory=dict)

    def spawn(self, name: str, scn: Config, plan: LinkPlan) -> None:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(
            target=child_main, args=(child, name, scn, plan), name=f"tasr-fil-{name}", daemon=True
        )
        proc.start()
        child.close()
        self.children[name] = _Child(name, proc, parent)

    def send(self, name: str, msg: tuple[Any, ...]) -> None:
        c = self.children[name]
        try:
            c.conn.send(msg)
        except (OSError, ValueError):
            self._fail(c)

    def wait_for(
        self,
        kind: str,
        names: list[str],
        timeout_s: float,
        on_progress: Callable[[int], None] | None = None,
        on_message: Callable[[str, str, Any], None] | None = None,
    ) -> dict[str, Any]:
        """Wait until every process in ``names`` has sent ``kind``; fail on any death.

        Other words go to ``on_message(process, kind, payload)`` (e.g. the world's measured
        tick time, which the coordinator turns into the firmware's phase).
        """
        got: dict[str, Any] = {}
        deadline = time.monotonic() + timeout_s
        while len(got) < len(names):
            left = deadline - time.monotonic()
            if left <= 0:
                missing = ", ".join(n for n in names if n not in got)
                raise RealtimeError(
                    f"timed out after {timeout_s:g} s waiting for the {missing} process "
                    f"to be {kind}"
                )
            objects: dict[Any, tuple[_Child, bool]] = {}
            for c in self.children.values():
                if not c.eof:
                    objects[c.conn] = (c, True)
                if not c.finished:
                    objects[c.proc.sentinel] = (c, False)
            for obj in mp_wait(list(objects), timeout=min(left, 1.0)):
                c, is_conn = objects[obj]
                if not is_conn:
                    self._fail(c)  # it exited before sending what it owed
                try:
                    msg = c.conn.recv()
                except (EOFError, OSError):
                    c.eof = True
                    continue  # its sentinel tells the rest
                if msg[0] == "error":
                    c.error = msg[1]
                    self._fail(c)
                elif msg[0] == "progress" and on_progress is not None:
                    on_progress(int(msg[1]))
                elif msg[0] == kind and c.name in names:
                    got[c.name] = msg[1]
                    c.finished = kind == "done"
                elif on_message is not None and msg[0] != "progress":
                    on_message(c.name, msg[0], msg[1])
        return got

    def _drain_errors(self, c: _Child) -> None:
        with contextlib.suppress(EOFError, OSError):
            while not c.eof and c.conn.poll():
                msg = c.conn.recv()
                if msg[0] == "error":
                    c.error = msg[1]

    def _fail(self, first: _Child) -> NoReturn:
        """Give the others a moment to report, then raise naming the process(es)."""
        end = time.monotonic() + SETTLE_S
        while time.monotonic() < end:
            for c in self.children.values():
                self._drain_errors(c)
            if all(c.proc.exitcode is not None for c in self.children.values()):
                break
            time.sleep(0.02)
        failed = [
            c
            for c in self.children.values()
            if c.error is not None or c.proc.exitcode not in (None, 0)
        ]
        if first not in failed:
            failed.insert(0, first)
        # the one that died without a word is the cause; the others saw its link close
        failed.sort(key=lambda c: (c.error is not None, c is not first))
        head, rest = failed[0], failed[1:]
        detail = head.error or "ended without reporting an error"
        others = "; ".join(
            f"the {c.name} process (exit code {c.proc.exitcode}): "
            f"{c.error or 'ended without reporting an error'}"
            for c in rest
        )
        raise RealtimeChildError(head.name, head.proc.exitcode, detail, others)

    def close_all(self) -> None:
        """Tell the finished processes to close their links, and wait for them."""
        for c in self.children.values():
            with contextlib.suppress(OSError, ValueError):
                c.conn.send(("close",))
        end = time.monotonic() + STOP_TIMEOUT_S
        for c in self.children.values():
            c.proc.join(max(0.0, end - time.monotonic()))

    def shutdown(self) -> None:
        """Stop every process still running: ask, then SIGTERM, then SIGKILL."""
        alive = [c for c in self.children.values() if c.proc.is_alive()]
        for c in alive:
            with contextlib.suppress(OSError, ValueError):
                c.conn.send(("stop",))
        end = time.monotonic() + STOP_TIMEOUT_S
        for c in alive:
            c.proc.join(max(0.0, end - time.monotonic()))
        for c in alive:
            if c.proc.is_alive():
                c.proc.terminate()
                c.proc.join(1.0)
            if c.proc.is_alive():
                c.proc.kill()
                c.proc.join(1.0)
        for c in self.children.values():
            c.conn.close()
            with contextlib.suppress(ValueError):
                c.proc.close()


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """In the main thread, the first SIGTERM raises RunInterrupted; later ones are ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    fired = False

    def handler(signum: int, frame: FrameType | None) -> None:
        nonlocal fired
        if not fired:  # once: a second SIGTERM must not interrupt the cleanup
            fired = True
            raise RunInterrupted(signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def hub_running(hub: SocketcandHub) -> Iterator[SocketcandHub]:
    """The hub's thread for the block; a hub failure is raised only if nothing else was."""
    hub.start()
    try:
        yield hub
    except BaseException:
        with contextlib.suppress(BridgeError):
            hub.stop()
        raise
    hub.stop()
