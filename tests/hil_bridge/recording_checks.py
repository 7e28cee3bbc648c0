"""A JSON-schema check for recorded messages, stricter than JSON Schema on one point.

It covers what the recording's schemas use: ``type`` (one or a list), ``properties``,
``required``, ``items``, ``oneOf`` of ``const``, ``minimum``/``maximum``, base64
``contentEncoding``. Where a schema lists ``properties``, a message key it does not list
is an error: Foxglove shows only declared fields, so an undeclared one is a schema bug.
"""

from __future__ import annotations

import binascii
from collections.abc import Mapping
from typing import Any

_TYPES: dict[str, tuple[type, ...]] = {
    "object": (dict,),
    "array": (list,),
    "string": (str,),
    "integer": (int,),
    "number": (int, float),
    "boolean": (bool,),
    "null": (type(None),),
}


def _is(kind: str, value: Any) -> bool:
    if isinstance(value, bool) and kind in ("integer", "number"):
        return False
    return isinstance(value, _TYPES[kind])


def schema_errors(schema: Mapping[str, Any], value: Any, path: str = "$") -> list[str]:
    """Every way ``value`` breaks ``schema`` (empty: valid), each with its JSON path."""
    if "oneOf" in schema:
        consts = [alt["const"] for alt in schema["oneOf"]]
        ok = _is("integer", value) and value in consts
        return [] if ok else [f"{path}: {value!r} is not one of {consts}"]
    kinds = schema.get("type")
    if kinds is not None:
        kinds = [kinds] if isinstance(kinds, str) else list(kinds)
        if not any(_is(k, value) for k in kinds):
            return [f"{path}: {type(value).__name__} {value!r:.60} is not {'/'.join(kinds)}"]
    errors: list[str] = []
    if isinstance(value, dict):
        props = schema.get("properties")
        for name in schema.get("required", []):
            if name not in value:
                errors.append(f"{path}: required field {name!r} missing")
        if props:
            for key, item in value.items():
                if key not in props:
                    errors.append(f"{path}: field {key!r} is not declared in the schema")
                else:
                    errors += schema_errors(props[key], item, f"{path}.{key}")
    elif isinstance(value, list) and "items" in schema:
        for n, item in enumerate(value):
            errors += schema_errors(schema["items"], item, f"{path}[{n}]")
    elif isinstance(value, int | float) and not isinstance(value, bool):
        if "minimum" in schema and value < schema["minimum"]:
            errors.append(f"{path}: {value} < minimum {schema['minimum']}")
        if "maximum" in schema and value > schema["maximum"]:
            errors.append(f"{path}: {value} > maximum {schema['maximum']}")
    elif isinstance(value, str) and schema.get("contentEncoding") == "base64":
        try:
            binascii.a2b_base64(value.encode("ascii"), strict_mode=True)
        except (binascii.Error, UnicodeEncodeError) as exc:
            errors.append(f"{path}: not base64 ({exc})")
    return errors


def assert_valid(schema: Mapping[str, Any], value: Any, where: str = "") -> None:
    """Fail with the first few violations of ``schema`` by ``value``."""
    errors = schema_errors(schema, value)
    assert not errors, f"{where}: " + "; ".join(errors[:5])
