"""The report: claims checked against the medians, heat maps and tables from the rows alone."""

from __future__ import annotations

import json
from pathlib import Path

from hil_bridge.campaign import report, spec
from tests.campaign.helpers import write

CLAIMS = """
[campaign]
name = "claims"
base = "spiral"
[[axis]]
key = "controller"
values = ["tds-leso-bsc", "bsc"]
[[axis]]
key = "beta"
values = [0, 1, 5]
[[axis]]
key = "seed"
range = [0, 3]
[criteria]
heave = "rms_settled.z < 0.01"
[report]
metrics = ["rms_settled.z"]
[[expect]]
claim = "ours is flat"
metric = "rms_settled.z"
along = "beta"
where = 'controller == "tds-leso-bsc"'
shape = "flat"
spread = 0.002
[[expect]]
claim = "theirs grows"
metric = "rms_settled.z"
along = "beta"
where = 'controller == "bsc"'
shape = "grows"
factor = 10
[[expect]]
claim = "theirs is flat"
metric = "rms_settled.z"
along = "beta"
where = 'controller == "bsc"'
shape = "flat"
ratio = 2
"""


def _rows() -> list[dict[str, object]]:
    rows = []
    n = 0
    for controller in ("tds-leso-bsc", "bsc"):
        for beta in (0.0, 1.0, 5.0):
            for seed in range(3):
                z = 0.003 + 0.0001 * seed if controller == "tds-leso-bsc" else 0.004 * (1 + beta**2)
                error = controller == "bsc" and beta == 5.0 and seed == 2
                rows.append({
                    "row": n, "config_hash": f"h{n}", "status": "error" if error else "ok",
                    "error": "RunAborted: stopped" if error else None, "wall_s": 1.0,
                    "axis.controller": controller, "axis.beta": beta, "axis.seed": seed,
                    "controller": controller, "rms_settled.z": None if error else z,
                    "passed": None if error else z < 0.01,
                    "pass.heave": None if error else z < 0.01,
                })  # fmt: skip
                n += 1
    return rows


def test_claims_are_checked_against_the_medians(tmp_path: Path) -> None:
    s = spec.load(str(write(tmp_path, CLAIMS)))
    flat, grows, not_flat = (report.check(e, s, _rows()) for e in s.expectations)
    assert flat.holds is True and [m for _, m in flat.medians] == [0.0031] * 3
    assert grows.holds is True and "last/first median 26" in grows.detail
    assert not_flat.holds is False and "largest/smallest median 26" in not_flat.detail


def test_the_report_is_written_from_the_rows(tmp_path: Path) -> None:
    s = spec.load(str(write(tmp_path, CLAIMS)))
    written = report.write(s, _rows(), tmp_path, "runs/claims")
    text = written[0].read_text()
    assert written[0].name == "report.md"
    assert "18 runs in the table: 15 passed, 2 failed, 1 errors, 0 lost" in text
    assert "- ours is flat: **holds**" in text and "- theirs is flat: **does not hold**" in text
    assert "| heave | `rms_settled.z < 0.01` | 15 | 2 | 0 |" in text
    assert "![controller × beta](fig_pass_controller__beta.png)" in text  # the seed is pooled
    assert "| bsc | 0.004 | 0.008 | 0.104 |" in text  # medians along β, side by side
    assert "`tasr-fil campaign rerun runs/claims 17`" in text  # the error first among the worst
    assert "| `RunAborted: stopped` | 1 | 17 |" in text
    assert {p.name for p in written[1:]} == {
        "fig_pass_controller__beta.png", "fig_controllers_beta.png", "fig_metrics.png"
    }  # fmt: skip
    assert all(p.stat().st_size > 1000 for p in written)
    json.dumps(text)  # plain text
