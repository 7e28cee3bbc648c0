"""Config files and --set overrides are validated with clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from hil_bridge import config
from hil_bridge.config import PARAMS
from hil_bridge.errors import ScenarioError


def test_builtin_scenarios_load() -> None:
    assert {"spiral", "raster"} <= set(config.builtin_names())
    spiral = config.load("spiral")
    assert spiral.trajectory.kind == "spiral"
    assert spiral.duration_s == 100.0
    raster = config.load("raster")
    assert raster.beta == 5.0
    assert raster.duration_s == 220.0


def test_every_builtin_scenario_validates() -> None:
    for name in config.builtin_names():
        assert config.load(name).source == name


def _write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_unknown_key_is_refused_with_a_suggestion(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError) as err:
        config.load(_write(tmp_path, "[plant]\nsubstep_usec = 1000\n"))
    msg = str(err.value)
    assert "plant.substep_usec" in msg
    assert "plant.substep_us" in msg  # the close match
    assert "s.toml" in msg


def test_wrong_type_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"beta = 'five'.*a number"):
        config.load(_write(tmp_path, 'beta = "five"\n'))


def test_out_of_range_is_refused_with_the_range(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"beta = 50.0 is not allowed: a number >= 0 and <= 20"):
        config.load(_write(tmp_path, "beta = 50.0\n"))


def test_bad_choice_lists_the_choices() -> None:
    with pytest.raises(ScenarioError, match="'tds-leso-bsc', 'leso-bsc', 'bsc'"):
        config.load("spiral").with_overrides(["controller=pid"])


def test_invalid_toml_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="valid TOML"):
        config.load(_write(tmp_path, "beta = = 1\n"))


def test_missing_file_is_refused() -> None:
    with pytest.raises(ScenarioError, match="built-in name"):
        config.load("no-such-scenario")


def test_overrides_parse_toml_values_and_bare_words() -> None:
    scn = config.load("spiral").with_overrides(
        [
            "beta=5",
            "controller=bsc",
            "output.figures=false",
            "disturbance.current=[0.1, 0, 0]",
            "plant.substep_us=1000",
        ]
    )
    assert scn.beta == 5.0
    assert scn.controller == "bsc"
    assert scn.output.figures is False
    assert scn.disturbance.current == (0.1, 0.0, 0.0)
    assert scn.plant.substep_us == 1000


def test_override_without_equals_is_refused() -> None:
    with pytest.raises(ScenarioError, match="key=value"):
        config.load("spiral").with_overrides(["beta"])


def test_integer_parameter_refuses_a_float() -> None:
    with pytest.raises(ScenarioError, match="an integer"):
        config.load("spiral").with_overrides(["seed=1.5"])


def test_declared_defaults_are_valid() -> None:
    for p in PARAMS:
        if p.default is not None:
            assert config.validate_value(p.key, p.default) == p.default
