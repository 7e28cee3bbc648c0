"""The campaign file: what it may say, and one-line refusals naming what is wrong."""

from __future__ import annotations

from pathlib import Path

import pytest

from hil_bridge.campaign import design, spec
from hil_bridge.errors import ScenarioError
from tests.campaign.helpers import TINY, write

MINIMAL = '[campaign]\nbase = "spiral"\n[[axis]]\nkey = "beta"\nvalues = [0, 5]\n'


def _refused(tmp_path: Path, text: str) -> str:
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        design.build(spec.load(str(path)))
    message = str(err.value)
    assert "\n" not in message
    assert str(path) in message
    return message


def test_the_tiny_campaign_loads(tmp_path: Path) -> None:
    s = spec.load(str(write(tmp_path, TINY)))
    assert s.name == "tiny"
    assert [a.keys for a in s.axes] == [("controller",), ("beta",)]
    assert s.axes[1].points == ((0.0,), (5.0,))  # typed as the key declares: floats
    assert s.settings == {"duration_s": 2.0, "mode": "inprocess"}
    assert [c.name for c in s.criteria] == ["heave", "sway"]
    assert design.size(s) == 4


def test_builtin_campaigns_are_listed_and_load() -> None:
    assert "paper-robustness" in spec.builtin_names()
    s = spec.load("paper-robustness")
    d = design.build(s, max_runs=3)
    assert design.size(s) == 180  # β 6 × damping 3 × controller 2 × seeds 5
    assert d.total == 180 and len(d.rows) == 3
    assert d.base.duration_s == 40.0 and d.base.sensors.depth_noise_m > 0
    assert {e.shape for e in s.expectations} == {"flat", "grows"}


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ("[campain]\nx = 1\n", "campain = '(unknown key)' is not allowed: did you mean campaign"),
        ("[set]\nbetta = 1\n", "betta = '(unknown key)' is not allowed: a declared parameter; did"),
        ("[set]\nbeta = 50\n", "beta = 50 is not allowed: a number >= 0 and <= 20"),
        ("[set]\noutput.mcap = false\n", "output.mcap = '(set by the campaign)'"),
        ("[set]\nmode = 'realtime'\n", "mode = 'realtime' is not allowed: lockstep or inprocess"),
        ("[set]\ngcs.url = 'udpout:127.0.0.1:14550'\n", "gcs.url = 'udpout:127.0.0.1:14550'"),
        (
            "[[axis]]\nkey = 'beta'\nvalues = [1]\n",
            "axis.key = 'beta' is not allowed: a key varied",
        ),
        ("[[axis]]\nkey = 'seed'\nvalues = [1, 1]\n", "values = 1 is not allowed: distinct values"),
        ("[[axis]]\nkey = 'seed'\n", "exactly one of values, linspace, range, uniform"),
        ("[[axis]]\nkey = 'seed'\nvalues = [1]\nrange = [0, 2]\n", "(found values, range)"),
        ("[[axis]]\nkey = 'seed'\nlinspace = [0, 1, 3]\n", "a key that takes a number"),
        ("[[axis]]\nkey = 'seed'\nuniform = [0, 1]\n", "a key of that type (use integers)"),
        ("[[axis]]\nkey = 'settle_s'\nuniform = [0, 1]\n", "sampled axes settle_s"),
        ("[[axis]]\nkey = 'settle_s'\nvalues = [1]\n[sampling]\ncount = 3\n", "no [sampling]"),
        ("[[axis]]\nkey = 'output.figures'\nvalues = [true]\n", "(set by the campaign)"),
        ("[[axis]]\nkey = ['seed', 'beta']\nvalues = [[1, 2], [3]]\n", "a list of 2 values"),
        ("[criteria]\nok = 'rms.z + 1 < 2'\n", "criteria.ok = 'rms.z + 1 < 2' is not allowed"),
        ("[criteria]\n'bad name' = 'rms.z < 2'\n", "a name of letters, digits and '_'"),
        ("[keep]\nrecordings = 'some'\n", "keep.recordings = 'some' is not allowed: one of none"),
        (
            "[report]\nmetrics = ['rms']\n",
            "report.metrics = 'rms' is not allowed: a summary key (rms is a table",
        ),
        (
            "[[expect]]\nclaim = 'c'\nmetric = 'rms.z'\nalong = 'seed'\nshape = 'flat'\n",
            "expect.along = 'seed' is not allowed: a numeric axis key (beta)",
        ),
        (
            "[[axis]]\nkey = 'controller'\nvalues = ['lqr']\n",
            "controller = 'lqr' is not allowed: one of",
        ),
    ],
)
def test_refusals_name_the_file_the_key_and_what_is_allowed(
    tmp_path: Path, extra: str, expected: str
) -> None:
    assert expected in _refused(tmp_path, MINIMAL + extra)


def test_a_row_that_breaks_a_cross_key_rule_is_named(tmp_path: Path) -> None:
    text = TINY + "[[axis]]\nkey = 'settle_s'\nvalues = [1.0, 30.0]\n"
    message = _refused(tmp_path, text)
    assert "row 1 (controller = 'tds-leso-bsc', beta = 0.0, settle_s = 30.0)" in message
    assert "settle_s = 30.0 is not allowed: a time before the end of the run" in message


def test_a_missing_base_and_file_are_refused(tmp_path: Path) -> None:
    assert "campaign.base" in _refused(tmp_path, "[campaign]\nname = 'x'\n")
    with pytest.raises(ScenarioError, match=r"a built-in campaign .* or an existing \.toml file"):
        spec.load(str(tmp_path / "nope.toml"))
    message = _refused(tmp_path, TINY.replace('base = "spiral"', 'base = "missing.toml"'))
    assert "campaign.base" in message


def test_a_base_file_is_read_beside_the_campaign(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    write(tmp_path / "sub", 'name = "mine"\nbeta = 2.5\n', "base.toml")
    path = write(tmp_path / "sub", TINY.replace('base = "spiral"', 'base = "base.toml"'))
    d = design.build(spec.load(str(path)))
    assert d.base.name == "mine" and d.base.source == str(tmp_path / "sub" / "base.toml")


def test_a_scheduler_address_is_checked(tmp_path: Path) -> None:
    text = TINY.replace('base = "spiral"', 'base = "spiral"\nscheduler = "127.0.0.1"')
    assert "a Dask scheduler address such as tcp://HOST:8786" in _refused(tmp_path, text)
    ok = TINY.replace('base = "spiral"', 'base = "spiral"\nscheduler = "tcp://127.0.0.1:8786"')
    assert spec.load(str(write(tmp_path, ok))).scheduler == "tcp://127.0.0.1:8786"
