"""docs/icd.md is what the code renders (the CLI front end: tests/hil_bridge/test_cli_icd.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from protocols import budget as bd
from protocols import icd
from protocols.can_codec import load_database
from protocols.mavlink_codec import LINK_MESSAGES

ROOT = Path(__file__).resolve().parents[2]


def test_committed_icd_matches_the_code() -> None:
    assert (ROOT / "docs" / "icd.md").read_text(encoding="utf-8") == icd.render_icd()


def test_icd_lists_every_message_with_its_real_size() -> None:
    text = icd.render_icd()
    for recs in LINK_MESSAGES.values():
        for r in recs:
            assert f"| {r.msg_name()}" in text
    for m in load_database().messages:
        assert f"| 0x{m.frame_id:03X} | {m.name} | {m.dlc} |" in text
    for e in bd.schedule("default"):
        size = bd.frame_size(e.key, e.direction, e.key in bd.signed_keys(e.direction))
        assert f"| {e.key} |" in text and f"| {size} |" in text
    for baud in icd.UART_BAUDS:
        assert f"| {baud} |" in text
    for br in icd.CAN_BITRATES:
        assert f"| {br // 1000} k |" in text


def test_protocols_imports_no_other_package() -> None:
    code = (
        "import sys, pkgutil, importlib, protocols\n"
        "for m in pkgutil.iter_modules(protocols.__path__):\n"
        "    importlib.import_module('protocols.' + m.name)\n"
        "others = ('firmware_py', 'sim_plant', 'hil_bridge')\n"
        "bad = [n for n in sys.modules if n.split('.')[0] in others]\n"
        "print(bad)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
        timeout=60,
    )
    assert out.stdout.strip() == "[]"
