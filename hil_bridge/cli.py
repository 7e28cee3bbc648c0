"""The ``tasr-fil`` command line.

Each sub-command lives in its own module of :mod:`hil_bridge.commands` exposing
``add_arguments(parser)`` and ``run(args) -> int``; :data:`COMMANDS` names them (a small
registry, not if/elif). The command name is read first and only that command's module is
imported and its parser built: ``tasr-fil --help`` and ``--version`` import no command
module, ``tasr-fil params`` none of the run machinery.

Exit status: 0 success; 1 a check that failed (``replay``, ``icd --check``, ``vectors``) or
an internal error; 2 an error of the emulator's own (bad input: arguments, scenario, files,
output directory; a run stopped by ``faults.stop_after_s``); 3 a fatal timing violation;
128 + n on signal n (130 Ctrl-C, 143 SIGTERM). Every error ends in one line on stderr
(``tasr-fil CMD: error: ...``), never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import FrameType
from typing import Any, NoReturn

from hil_bridge.errors import BridgeError, Interrupted, RecordingInterrupted

PROG = "tasr-fil"
DISTRIBUTION = "tasr-fil"  # the installed distribution whose version --version prints
EXIT_INTERNAL = 1
EXIT_USAGE = 2  # bad input: arguments, scenario, files
EXIT_SIGINT = 130  # 128 + SIGINT
EXIT_SIGPIPE = 141  # 128 + SIGPIPE: the reader of our output went away

# name → (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("hil_bridge.commands.run", "run one closed-loop scenario and write its outputs"),
    "reproduce": (
        "hil_bridge.commands.reproduce",
        "reproduce the paper's Tables 2-4 and figures",
    ),
    "params": (
        "hil_bridge.commands.params",
        "list every scenario parameter with range and unit",
    ),
    "icd": ("hil_bridge.commands.icd", "render or check the interface control document"),
    "inspect": (
        "hil_bridge.commands.inspect",
        "summarize a run's recording; recover a truncated one",
    ),
    "replay": (
        "hil_bridge.commands.replay",
        "replay a recording through the firmware, bit for bit",
    ),
    "vectors": (
        "hil_bridge.commands.vectors",
        "export fixed-point golden vectors of a scenario",
    ),
    "campaign": ("hil_bridge.commands.campaign", "run a parameter sweep of many runs on Dask"),
    "faults": ("hil_bridge.commands.faults", "list the fault catalogue; run its fault matrix"),
}

# The other packages' error bases, by module: input errors (exit 2) when raised. They are
# looked up only in modules already imported (an error of a package that was never
# imported cannot have been raised), so the command line imports none of them itself.
INPUT_ERRORS = (
    ("firmware_py.errors", "FirmwareError"),
    ("sim_plant.errors", "PlantError"),
    ("protocols.errors", "ProtocolError"),
)


class ParserExit(Exception):  # noqa: N818  # carries an exit status, not a fault
    """argparse wanted to exit (``--help``, ``--version``, a usage error) with ``status``."""

    def __init__(self, status: int) -> None:
        super().__init__(status)
        self.status = status


class Terminated(BaseException):
    """SIGTERM arrived while no mode had its own handler (a BaseException: only main stops it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


# The signal a handler of ours turned into an exception. An exception raised from a signal
# handler lands at whatever bytecode runs then, and one that lands where Python cannot pass
# it on (a finalizer, an import's clean-up) is lost; main then still reports the signal.
_signalled: list[int] = []


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    _signalled.append(signum)
    raise Terminated(signum)


def _raise_interrupt(signum: int, frame: FrameType | None) -> None:
    _signalled.append(signum)
    raise Interrupted


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` (where it would otherwise kill the process silently).

    A mode that records installs its own handler for its run (finishing the file first);
    a handler already installed by whoever embeds :func:`main` is left alone.
    """
    previous_int: Any = None
    try:
        installed = signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
        if installed:
            signal.signal(signal.SIGTERM, _raise_terminated)
        if signal.getsignal(signal.SIGINT) in (signal.SIG_DFL, signal.default_int_handler):
            # Python's own KeyboardInterrupt (also where a parent left Ctrl-C at its default
            # action: death by signal, no message), remembered as _raise_terminated does
            previous_int = signal.signal(signal.SIGINT, _raise_interrupt)
    except ValueError:  # not the main thread: signals cannot be handled here
        installed = False
    try:
        yield
    finally:
        if installed:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
        if previous_int is not None:
            signal.signal(signal.SIGINT, previous_int)


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line and which never exits itself."""

    def error(self, message: str) -> NoReturn:
        """One line on stderr naming what was wrong and where to look; exit status 2."""
        sys.stderr.write(f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")
        raise ParserExit(EXIT_USAGE)

    def exit(self, status: int = 0, message: str | None = None) -> NoReturn:
        """Print ``message`` and stop parsing with ``status`` (no :class:`SystemExit`)."""
        if message:
            sys.stderr.write(message)
        raise ParserExit(status)


def package_version() -> str:
    """The installed distribution's version, else the source tree's pyproject.toml."""
    import importlib.metadata  # noqa: PLC0415  # --version alone needs it

    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return _pyproject_version()


def _pyproject_version() -> str:
    import tomllib  # noqa: PLC0415  # the fallback alone needs it

    path = Path(__file__).resolve().parents[1] / "pyproject.toml"
    try:
        return str(tomllib.loads(path.read_text(encoding="utf-8"))["project"]["version"])
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError):
        return "unknown"


class _HelpFormatter(argparse.HelpFormatter):
    """Every command's help on its own line (argparse measures them two columns short)."""

    def add_argument(self, action: argparse.Action) -> None:
        super().add_argument(action)
        if action.help is not argparse.SUPPRESS and isinstance(action.choices, dict):
            longest = max((len(name) for name in action.choices), default=0)
            indented = longest + self._current_indent + self._indent_increment
            self._action_max_length = max(self._action_max_length, indented)


class _VersionAction(argparse.Action):
    """``--version``: the version is looked up only when asked for."""

    def __init__(self, option_strings: list[str], dest: str = argparse.SUPPRESS, **kw: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kw)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        print(f"{PROG} {package_version()}")
        parser.exit()


def command_name(argv: Sequence[str]) -> str | None:
    """The registered command ``argv`` names, or None (options only, or an unknown name).

    Only ``-h``/``--help`` and ``--version`` come before the command, so the command is the
    first argument that is not an option.
    """
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in COMMANDS else None


def build_parser(command: str | None = None) -> Parser:
    """The parser: every command listed with its help line, only ``command``'s arguments.

    ``command``'s module is imported to add its arguments; no other command module is.
    """
    parser = Parser(
        prog=PROG,
        description="Firmware-in-the-loop emulator of the TASR amphibious spherical robot.",
        formatter_class=_HelpFormatter,
    )
    parser.add_argument("--version", action=_VersionAction, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == command:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(handler=module.run, parser=p)
    return parser


def parse(argv: Sequence[str]) -> argparse.Namespace:
    """The parsed arguments; an argument the command does not know is its usage error."""
    parser = build_parser(command_name(argv))
    args, extra = parser.parse_known_args(argv)
    if extra:
        getattr(args, "parser", parser).error(f"unrecognized arguments: {' '.join(extra)}")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit status."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    try:
        return _main(args_in)
    except KeyboardInterrupt:  # Ctrl-C on the way out of a command (its own handler done)
        command = command_name(args_in)
        return _fail(f"{PROG} {command}" if command else PROG, "interrupted", EXIT_SIGINT)


def _main(args_in: list[str]) -> int:
    command = command_name(args_in)
    label = f"{PROG} {command}" if command else PROG
    _signalled.clear()
    try:
        with _sigterm_raises():  # from the start: Ctrl-C while a command's modules load too
            args = parse(args_in)
            code: int = args.handler(args)
        sys.stdout.flush()  # a closed pipe is reported here, not at interpreter exit
        if _signalled:  # the signal's exception was lost on the way: the signal still ends it
            signum = _signalled[0]
            reason = "interrupted" if signum == signal.SIGINT else f"terminated by signal {signum}"
            return _fail(label, reason, 128 + signum)
    except ParserExit as stop:
        return stop.status
    except KeyboardInterrupt:
        return _fail(label, "interrupted", EXIT_SIGINT)
    except Terminated as stop:
        return _fail(label, f"terminated by signal {stop.signum}", 128 + stop.signum)
    except RecordingInterrupted as exc:
        return _fail(label, str(exc), 128 + exc.signum)
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_SIGPIPE
    except BridgeError as exc:
        return _fail(label, f"error: {_one_line(exc)}", EXIT_USAGE)
    except OSError as exc:
        return _fail(label, f"error: {_os_error(exc)}", EXIT_USAGE)
    except Exception as exc:
        if isinstance(exc, _input_errors()):
            return _fail(label, f"error: {_one_line(exc)}", EXIT_USAGE)
        text = " ".join(str(exc).split())
        detail = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
        return _fail(label, f"internal error: {detail}", EXIT_INTERNAL)
    return code


def _input_errors() -> tuple[type[BaseException], ...]:
    found: list[type[BaseException]] = []
    for module_name, class_name in INPUT_ERRORS:
        module = sys.modules.get(module_name)
        cls = getattr(module, class_name, None) if module is not None else None
        if isinstance(cls, type) and issubclass(cls, BaseException):
            found.append(cls)
    return tuple(found)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _os_error(exc: OSError) -> str:
    """``PATH: reason`` (both paths for a rename or copy)."""
    reason = exc.strerror or _one_line(exc)
    paths = [
        os.fsdecode(p) if isinstance(p, str | bytes | os.PathLike) else str(p)
        for p in (exc.filename, exc.filename2)
        if p is not None
    ]
    return f"{' → '.join(paths)}: {reason}" if paths else reason


def _fail(label: str, message: str, status: int) -> int:
    try:
        sys.stdout.flush()
    except (BrokenPipeError, ValueError):
        _silence_stdout()
    print(f"{label}: {message}", file=sys.stderr)
    return status


def _silence_stdout() -> None:
    """The reader went away: send what is left to /dev/null so exiting does not fail."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass  # stdout is not a file descriptor (captured in a test): nothing to flush


if __name__ == "__main__":
    sys.exit(main())
