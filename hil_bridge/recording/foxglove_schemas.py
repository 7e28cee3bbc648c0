"""Foxglove's well-known message schemas, as JSON schemas (encoding ``jsonschema``).

Foxglove's 3D panel draws a channel by its schema NAME (``foxglove.FrameTransform``,
``foxglove.SceneUpdate``, …) and reads the fields of Foxglove's own definition, so these
follow it field for field: snake_case names, ``time`` and ``duration`` as ``{sec, nsec}``
objects, enums as integer constants, ``bytes`` as base64 strings. A test compares every
schema here with the definition the ``foxglove-sdk`` package ships (names, fields, types).
Descriptions are shortened.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "FRAME_TRANSFORM_SCHEMA",
    "LINE_TYPE",
    "LOG_LEVEL",
    "LOG_SCHEMA",
    "SCENE_UPDATE_SCHEMA",
]

JsonSchema = dict[str, Any]

NSEC_MAX = 999_999_999  # [ns] largest nsec of a time or duration
# foxglove.Log.level values
LOG_LEVEL = {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
# foxglove.LinePrimitive.type values
LINE_TYPE = {"LINE_STRIP": 0, "LINE_LOOP": 1, "LINE_LIST": 2}
_DELETION_TYPE = {"MATCHING_ID": 0, "ALL": 1}


def _field(kind: str, description: str) -> JsonSchema:
    return {"type": kind, "description": description}


def _uint32(description: str) -> JsonSchema:
    return {"type": "integer", "minimum": 0, "description": description}


_INDEX: JsonSchema = {"type": "integer", "minimum": 0}  # an index into a primitive's points


def _time(description: str) -> JsonSchema:
    return {
        "type": "object",
        "title": "time",
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": NSEC_MAX},
        },
        "description": description,
    }


def _duration(description: str) -> JsonSchema:
    return {
        "type": "object",
        "title": "duration",
        "properties": {
            "sec": {"type": "integer"},
            "nsec": {"type": "integer", "minimum": 0, "maximum": NSEC_MAX},
        },
        "description": description,
    }


def _enum(name: str, values: dict[str, int], description: str) -> JsonSchema:
    return {
        "title": name,
        "description": description,
        "oneOf": [{"title": k, "const": v} for k, v in values.items()],
    }


def _message(name: str, description: str, properties: dict[str, JsonSchema]) -> JsonSchema:
    return {
        "title": name,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties),
    }


def _array(items: JsonSchema, description: str) -> JsonSchema:
    return {"type": "array", "items": items, "description": description}


def _xyz(name: str, description: str) -> JsonSchema:
    return _message(name, description, {a: _field("number", f"{a} component") for a in "xyz"})


def _vector3(description: str) -> JsonSchema:
    return _xyz("foxglove.Vector3", description)


def _point3(description: str) -> JsonSchema:
    return _xyz("foxglove.Point3", description)


def _quaternion(description: str) -> JsonSchema:
    return _message(
        "foxglove.Quaternion", description, {a: _field("number", f"{a} value") for a in "xyzw"}
    )


def _pose(description: str) -> JsonSchema:
    return _message(
        "foxglove.Pose",
        description,
        {
            "position": _vector3("Point denoting position in 3D space"),
            "orientation": _quaternion("Quaternion denoting orientation in 3D space"),
        },
    )


def _color(description: str) -> JsonSchema:
    return _message(
        "foxglove.Color",
        description,
        {c: _field("number", f"{name} value between 0 and 1") for c, name in
         (("r", "Red"), ("g", "Green"), ("b", "Blue"), ("a", "Alpha"))},
    )  # fmt: skip


FRAME_TRANSFORM_SCHEMA: JsonSchema = _message(
    "foxglove.FrameTransform",
    "A transform between two reference frames in 3D space",
    {
        "timestamp": _time("Timestamp of transform"),
        "parent_frame_id": _field("string", "Name of the parent frame"),
        "child_frame_id": _field("string", "Name of the child frame"),
        "translation": _vector3("Translation component of the transform"),
        "rotation": _quaternion("Rotation component of the transform"),
    },
)

LOG_SCHEMA: JsonSchema = _message(
    "foxglove.Log",
    "A log message",
    {
        "timestamp": _time("Timestamp of log message"),
        "level": _enum("foxglove.LogLevel", LOG_LEVEL, "Log level"),
        "message": _field("string", "Log message"),
        "name": _field("string", "Process or node name"),
        "file": _field("string", "Filename"),
        "line": _uint32("Line number in the file"),
    },
)

_ARROW = _message(
    "foxglove.ArrowPrimitive",
    "A primitive representing an arrow",
    {
        "pose": _pose("Position of the arrow's tail and orientation of the arrow"),
        "shaft_length": _field("number", "Length of the arrow shaft"),
        "shaft_diameter": _field("number", "Diameter of the arrow shaft"),
        "head_length": _field("number", "Length of the arrow head"),
        "head_diameter": _field("number", "Diameter of the arrow head"),
        "color": _color("Color of the arrow"),
    },
)
_CUBE = _message(
    "foxglove.CubePrimitive",
    "A primitive representing a cube or rectangular prism",
    {
        "pose": _pose("Position of the center of the cube and orientation of the cube"),
        "size": _vector3("Size of the cube along each axis"),
        "color": _color("Color of the cube"),
    },
)
_SPHERE = _message(
    "foxglove.SpherePrimitive",
    "A primitive representing a sphere or ellipsoid",
    {
        "pose": _pose("Position of the center of the sphere and orientation of the sphere"),
        "size": _vector3("Size (diameter) of the sphere along each axis"),
        "color": _color("Color of the sphere"),
    },
)
_CYLINDER = _message(
    "foxglove.CylinderPrimitive",
    "A primitive representing a cylinder, elliptic cylinder, or truncated cone",
    {
        "pose": _pose("Position of the center of the cylinder and orientation of the cylinder"),
        "size": _vector3("Size of the cylinder's bounding box"),
        "bottom_scale": _field("number", "0-1, ratio of the diameter of the bottom face"),
        "top_scale": _field("number", "0-1, ratio of the diameter of the top face"),
        "color": _color("Color of the cylinder"),
    },
)
_LINE = _message(
    "foxglove.LinePrimitive",
    "A primitive representing a series of points connected by lines",
    {
        "type": _enum("foxglove.LineType", LINE_TYPE, "Drawing primitive to use for lines"),
        "pose": _pose("Origin of lines relative to reference frame"),
        "thickness": _field("number", "Line thickness"),
        "scale_invariant": _field("boolean", "Thickness in pixels (true) or meters (false)"),
        "points": _array(_point3("A point representing a position in 3D space"), "Points"),
        "color": _color("Solid color to use for the whole line"),
        "colors": _array(_color("A color in RGBA format"), "Per-point colors"),
        "indices": _array(_INDEX, "Indices into the `points` and `colors` arrays"),
    },
)
_TRIANGLES = _message(
    "foxglove.TriangleListPrimitive",
    "A primitive representing a set of triangles or a surface tiled by triangles",
    {
        "pose": _pose("Origin of triangles relative to reference frame"),
        "points": _array(_point3("A point representing a position in 3D space"), "Vertices"),
        "color": _color("Solid color to use for the whole shape"),
        "colors": _array(_color("A color in RGBA format"), "Per-vertex colors"),
        "indices": _array(_INDEX, "Indices into the `points` and `colors` arrays"),
    },
)
_TEXT = _message(
    "foxglove.TextPrimitive",
    "A primitive representing a text label",
    {
        "pose": _pose("Position of the center of the text box and orientation of the text"),
        "billboard": _field("boolean", "Whether the text should respect `pose.orientation`"),
        "font_size": _field("number", "Font size (height of one line of text)"),
        "scale_invariant": _field("boolean", "Font size in pixels (true) or meters (false)"),
        "color": _color("Color of the text"),
        "text": _field("string", "Text"),
    },
)
_MODEL = _message(
    "foxglove.ModelPrimitive",
    "A primitive representing a 3D model file loaded from an external URL or embedded data",
    {
        "pose": _pose("Origin of model relative to reference frame"),
        "scale": _vector3("Scale factor to apply to the model along each axis"),
        "color": _color("Solid color to use for the whole model"),
        "override_color": _field("boolean", "Whether to use the color instead of the model's"),
        "url": _field("string", "URL pointing to model file"),
        "media_type": _field("string", "Media type of embedded model"),
        "data": {
            "type": "string",
            "contentEncoding": "base64",
            "description": "Embedded model (base64)",
        },
    },
)
_KEY_VALUE = _message(
    "foxglove.KeyValuePair",
    "A key with its associated value",
    {"key": _field("string", "Key"), "value": _field("string", "Value")},
)
_ENTITY = _message(
    "foxglove.SceneEntity",
    "A visual element in a 3D scene",
    {
        "timestamp": _time("Timestamp of the entity"),
        "frame_id": _field("string", "Frame of reference"),
        "id": _field("string", "Identifier for the entity"),
        "lifetime": _duration("Time after which the entity is removed (zero: never)"),
        "frame_locked": _field("boolean", "Whether the entity follows its frame as it moves"),
        "metadata": _array(_KEY_VALUE, "Additional user-provided metadata"),
        "arrows": _array(_ARROW, "Arrow primitives"),
        "cubes": _array(_CUBE, "Cube primitives"),
        "spheres": _array(_SPHERE, "Sphere primitives"),
        "cylinders": _array(_CYLINDER, "Cylinder primitives"),
        "lines": _array(_LINE, "Line primitives"),
        "triangles": _array(_TRIANGLES, "Triangle list primitives"),
        "texts": _array(_TEXT, "Text primitives"),
        "models": _array(_MODEL, "Model primitives"),
    },
)
_DELETION = _message(
    "foxglove.SceneEntityDeletion",
    "Command to remove previously published entities",
    {
        "timestamp": _time("Only matching entities earlier than this are deleted"),
        "type": _enum(
            "foxglove.SceneEntityDeletionType", _DELETION_TYPE, "Type of deletion action"
        ),
        "id": _field("string", "Identifier which must match if `type` is `MATCHING_ID`"),
    },
)
SCENE_UPDATE_SCHEMA: JsonSchema = _message(
    "foxglove.SceneUpdate",
    "An update to the entities displayed in a 3D scene",
    {
        "deletions": _array(_DELETION, "Scene entities to delete"),
        "entities": _array(_ENTITY, "Scene entities to add or replace"),
    },
)
