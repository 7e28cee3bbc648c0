"""The design: grid order, sampled axes, linked keys, config hashes that rebuild the config."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hil_bridge import config
from hil_bridge.campaign import design, rows, spec
from tests.campaign.helpers import TINY, write

SAMPLED = """
[campaign]
base = "spiral"
[set]
duration_s = 2.0
[[axis]]
key = "controller"
values = ["tds-leso-bsc", "bsc"]
[[axis]]
key = "beta"
uniform = [0.0, 5.0]
[[axis]]
key = "seed"
integers = [10, 19]
[[axis]]
key = "disturbance.current"
choice = [[0, 0, 0], [0.1, 0, 0]]
[sampling]
method = "{method}"
count = 20
seed = {seed}
"""


def _design(tmp_path: Path, text: str, max_runs: int | None = None) -> design.Design:
    return design.build(spec.load(str(write(tmp_path, text))), max_runs)


def test_the_grid_is_crossed_in_file_order(tmp_path: Path) -> None:
    d = _design(tmp_path, TINY)
    assert [r.values for r in d.rows] == [
        {"controller": "tds-leso-bsc", "beta": 0.0},
        {"controller": "tds-leso-bsc", "beta": 5.0},
        {"controller": "bsc", "beta": 0.0},
        {"controller": "bsc", "beta": 5.0},
    ]
    assert [r.index for r in d.rows] == [0, 1, 2, 3]
    cfg = d.rows[3].config
    assert (cfg.controller, cfg.beta, cfg.duration_s, cfg.mode) == ("bsc", 5.0, 2.0, "inprocess")
    # the campaign's runs write nothing; a rerun of the same config records and draws
    assert cfg.output.mcap and cfg.output.figures
    assert _design(tmp_path, TINY, max_runs=3).rows == d.rows[:3]


def test_a_config_hash_rebuilds_the_same_config(tmp_path: Path) -> None:
    for r in _design(tmp_path, TINY).rows:
        assert rows.config_hash(r.config_json) == r.config_hash
        back = rows.config_from_json(r.config_json)
        assert back == r.config and back.source == r.config.source == "spiral"
        doc = json.loads(r.config_json)
        assert doc["config"]["beta"] == r.config.beta
    hashes = {r.config_hash for r in _design(tmp_path, TINY).rows}
    assert len(hashes) == 4  # and the same every time the campaign is loaded
    assert hashes == {r.config_hash for r in _design(tmp_path, TINY).rows}


def test_the_hash_is_the_config_not_how_it_was_written(tmp_path: Path) -> None:
    by_set = config.load("spiral").with_overrides(
        ["duration_s=2", "mode=inprocess", "controller=bsc", "beta=5"]
    )
    row = _design(tmp_path, TINY).rows[3]
    assert rows.config_json(by_set) == row.config_json


@pytest.mark.parametrize("method", ["random", "latin-hypercube"])
def test_sampled_axes_repeat_from_their_seed_and_stay_in_range(tmp_path: Path, method: str) -> None:
    d = _design(tmp_path, SAMPLED.format(method=method, seed=3))
    assert len(d.rows) == 40  # 2 controllers × 20 samples
    again = _design(tmp_path, SAMPLED.format(method=method, seed=3))
    assert [r.config_hash for r in d.rows] == [r.config_hash for r in again.rows]
    other = _design(tmp_path, SAMPLED.format(method=method, seed=4))
    assert [r.config_hash for r in d.rows] != [r.config_hash for r in other.rows]
    betas = [r.values["beta"] for r in d.rows[:20]]
    assert all(isinstance(b, float) and 0.0 <= b <= 5.0 for b in betas)
    assert {r.values["seed"] for r in d.rows} <= set(range(10, 20))
    assert {r.values["disturbance.current"] for r in d.rows} == {(0, 0, 0), (0.1, 0, 0)}
    # the sample design is the same under each grid point (crossed, innermost)
    assert [r.values["beta"] for r in d.rows[20:]] == betas


def test_a_latin_hypercube_puts_one_point_in_each_stratum(tmp_path: Path) -> None:
    d = _design(tmp_path, SAMPLED.format(method="latin-hypercube", seed=0))
    betas = np.array([r.values["beta"] for r in d.rows[:20]])
    strata = np.floor(betas / 5.0 * 20).astype(int)
    assert sorted(strata) == list(range(20))
    seeds = [r.values["seed"] for r in d.rows[:20]]
    assert all(seeds.count(s) == 2 for s in range(10, 20))  # 20 points over 10 integers


def test_linked_keys_vary_together(tmp_path: Path) -> None:
    text = TINY.replace(
        '[[axis]]\nkey = "controller"\nvalues = ["tds-leso-bsc", "bsc"]',
        '[[axis]]\nkey = ["controller", "firmware"]\nvalues = [["tds-leso-bsc", "fixed"], '
        '["bsc", "float"]]',
    )
    d = _design(tmp_path, text)
    assert [(r.config.controller, r.config.firmware) for r in d.rows[::2]] == [
        ("tds-leso-bsc", "fixed"),
        ("bsc", "float"),
    ]
    assert d.spec.axes[0].label == "controller+firmware"


def test_linspace_and_range(tmp_path: Path) -> None:
    text = (
        '[campaign]\nbase = "spiral"\n[[axis]]\nkey = "uncertainty.damping_scale"\n'
        'linspace = [0.8, 1.2, 3]\n[[axis]]\nkey = "seed"\nrange = [0, 6, 2]\n'
    )
    d = _design(tmp_path, text)
    assert [r.values["uncertainty.damping_scale"] for r in d.rows[::3]] == pytest.approx(
        [0.8, 1.0, 1.2]
    )
    assert [r.values["seed"] for r in d.rows[:3]] == [0, 2, 4]
