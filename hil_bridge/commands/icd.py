"""``tasr-fil icd [--out FILE | --check FILE]``: render or check the interface control document.

The document itself is rendered by :func:`protocols.icd.render_icd` from the codecs and the
link budgets; this is its command-line front end. Without options it prints the document;
``--check`` exits 1 when the file differs from what the code renders (the diff on stdout).
"""

from __future__ import annotations

import argparse
import difflib
import sys
from pathlib import Path

from hil_bridge.errors import BridgeError

EXIT_DIFFERS = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--out FILE`` or ``--check FILE`` (else print)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--out", type=Path, metavar="FILE", help="write the ICD to FILE")
    group.add_argument(
        "--check",
        type=Path,
        metavar="FILE",
        help="exit 1 with a diff if FILE differs from the ICD the code renders",
    )


def _read(path: Path) -> str:
    if path.is_dir():
        raise BridgeError(f"{path} is a directory, not an ICD file")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise BridgeError(f"{path} is not UTF-8 text (byte {exc.start})") from exc


def run(args: argparse.Namespace) -> int:
    """Print, write or check the ICD; 0 when written or identical, 1 when it differs."""
    from protocols.icd import render_icd  # noqa: PLC0415  # pymavlink, cantools: when run

    text = render_icd()
    if args.check is not None:
        current = _read(args.check)
        if current == text:
            return 0
        diff = difflib.unified_diff(
            current.splitlines(keepends=True),
            text.splitlines(keepends=True),
            fromfile=str(args.check),
            tofile="rendered by protocols/icd.py",
        )
        sys.stdout.writelines(diff)
        print(
            f"tasr-fil icd: {args.check} differs from the code (diff above); "
            f"regenerate it with `tasr-fil icd --out {args.check}`",
            file=sys.stderr,
        )
        return EXIT_DIFFERS
    if args.out is not None:
        if args.out.is_dir():
            raise BridgeError(f"--out {args.out} is a directory: give a file name")
        args.out.write_text(text, encoding="utf-8")
        return 0
    sys.stdout.write(text)
    return 0
