"""Typed scenario configuration: declared once, parsed and validated once.

``load(name_or_path)`` gives a frozen :class:`Config`; ``cfg.with_overrides([...])`` applies
``--set`` overrides; ``cfg.to_dict()`` is the flat ``{dotted key: value}`` mapping written to
``summary.json`` and recordings. ``PARAMS`` is the table ``tasr-fil params`` prints, derived
from the section dataclasses.
"""

from hil_bridge.config.fields import Param, ParamValue
from hil_bridge.config.loader import (
    builtin_names,
    from_mapping,
    load,
    parse_override,
    replace_values,
    run_duration_s,
    trajectory_params,
    validate_value,
)
from hil_bridge.config.sections import Config
from hil_bridge.config.table import PARAMS, PARAMS_BY_KEY

__all__ = [
    "PARAMS",
    "PARAMS_BY_KEY",
    "Config",
    "Param",
    "ParamValue",
    "builtin_names",
    "from_mapping",
    "load",
    "parse_override",
    "replace_values",
    "run_duration_s",
    "trajectory_params",
    "validate_value",
]
