"""Pass/fail criteria: expressions over summary keys, parsed safely and checked once.

A criterion reads like Python: ``rms_settled.z < 0.01 and timing.violations.deadline == 0``,
``firmware_state.final == "TRACKING"``. Allowed are comparisons (``<``, ``<=``, ``>``,
``>=``, ``==``, ``!=``, chained), ``and``, ``or``, ``not``, numbers (a leading ``-``
included), strings, ``true``/``false`` and dotted summary keys. The text is parsed with
:mod:`ast` and only those nodes are accepted: nothing is ever handed to ``eval``.

The keys are checked against the layout of summary.json
(:class:`hil_bridge.summary.RunSummary`) when the campaign is loaded, so a typo is refused
before any run. A key that a row holds as null (the settled RMS of a run shorter than the
settled window, the timing of an in-process run) or lacks (an error counter that never
counted) makes its comparison *unknown*; unknown goes through ``not``, ``and`` and ``or``
as in SQL (Kleene logic), and a criterion that is unknown does not pass.
"""

from __future__ import annotations

import ast
import dataclasses
import operator
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Union

from hil_bridge.config import PARAMS_BY_KEY
from hil_bridge.errors import ScenarioError
from hil_bridge.summary import RunSummary

Verdict = bool | None  # None: unknown (a key missing or null)
Scalar = bool | int | float | str

MAX_LENGTH = 1000  # [characters] of one expression
COMPARISONS: dict[type[ast.cmpop], Callable[[Any, Any], bool]] = {
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
}
SYMBOLS = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}
LITERAL_NAMES = {"true": True, "false": False}
ALLOWED = (
    "comparisons (< <= > >= == !=), and, or, not, numbers, strings, true/false and dotted "
    "summary keys"
)


# --- the parsed expression ---------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Key:
    """A dotted summary key, e.g. ``rms_settled.z``."""

    path: str


@dataclass(frozen=True, slots=True)
class Const:
    """A number, string or boolean written in the expression."""

    value: Scalar


@dataclass(frozen=True, slots=True)
class Compare:
    """``left op1 right1 op2 right2 ...`` (chained as in Python)."""

    left: Operand
    ops: tuple[type[ast.cmpop], ...]
    rights: tuple[Operand, ...]


@dataclass(frozen=True, slots=True)
class Not:
    """``not x``."""

    operand: Node


@dataclass(frozen=True, slots=True)
class BoolOp:
    """``a and b and ...`` (``all`` true) or ``a or b or ...`` (``all`` false)."""

    conjunction: bool  # True: and; False: or
    operands: tuple[Node, ...]


Operand = Key | Const
Node = Compare | Not | BoolOp | Key | Const


@dataclass(frozen=True, slots=True)
class Criterion:
    """One named criterion: its text, its parsed form and the keys it reads."""

    name: str
    text: str
    tree: Node
    keys: tuple[str, ...]
    judges_errors: ClassVar[bool] = False  # a run that raised has no summary: unknown

    def evaluate(self, row: Mapping[str, Any]) -> Verdict:
        """True, False, or None when a key it needs is missing or null in ``row``."""
        value = _evaluate(self.tree, row)
        return value if value is None else bool(value)


# --- parsing ---------------------------------------------------------------------------------


class _RefusedError(ValueError):
    """An expression node that is not allowed (the message says which)."""


def _dotted(node: ast.expr) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_dotted(node.value)}.{node.attr}"
    raise _RefusedError(f"{type(node).__name__} in a dotted key")


def _operand(node: ast.expr) -> Operand:
    if isinstance(node, ast.Constant):
        value = node.value
        if isinstance(value, bool | int | float | str):
            return Const(value)
        raise _RefusedError(f"the constant {value!r}")
    if (
        isinstance(node, ast.UnaryOp)
        and isinstance(node.op, ast.USub)
        and isinstance(node.operand, ast.Constant)
        and isinstance(node.operand.value, int | float)
        and not isinstance(node.operand.value, bool)
    ):
        return Const(-node.operand.value)
    if isinstance(node, ast.Name) and node.id in LITERAL_NAMES:
        return Const(LITERAL_NAMES[node.id])
    if isinstance(node, ast.Name | ast.Attribute):
        return Key(_dotted(node))
    raise _RefusedError(f"{type(node).__name__} ({ast.unparse(node)})")


def _node(node: ast.expr) -> Node:
    if isinstance(node, ast.BoolOp):
        return BoolOp(isinstance(node.op, ast.And), tuple(_node(v) for v in node.values))
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
        return Not(_node(node.operand))
    if isinstance(node, ast.Compare):
        ops = []
        for op in node.ops:
            if type(op) not in COMPARISONS:
                raise _RefusedError(f"the operator {type(op).__name__}")
            ops.append(type(op))
        return Compare(
            _operand(node.left), tuple(ops), tuple(_operand(c) for c in node.comparators)
        )
    return _operand(node)


def _keys(node: Node) -> list[str]:
    if isinstance(node, Key):
        return [node.path]
    if isinstance(node, Const):
        return []
    if isinstance(node, Compare):
        return [k for part in (node.left, *node.rights) for k in _keys(part)]
    if isinstance(node, Not):
        return _keys(node.operand)
    return [k for part in node.operands for k in _keys(part)]


def parse(name: str, text: object, where: str = "") -> Criterion:
    """Parse and check one criterion; raises :class:`ScenarioError` naming what is wrong."""
    key = f"criteria.{name}"
    if not isinstance(text, str) or not text.strip():
        raise ScenarioError(key, text, f"an expression (a non-empty string) of {ALLOWED}", where)
    if len(text) > MAX_LENGTH:
        raise ScenarioError(key, text[:40] + "...", f"at most {MAX_LENGTH} characters", where)
    try:
        tree = ast.parse(text.strip(), mode="eval").body
        node = _node(tree)
    except SyntaxError as exc:
        raise ScenarioError(
            key, text, f"a valid expression ({exc.msg}) of {ALLOWED}", where
        ) from None
    except (_RefusedError, RecursionError) as exc:
        raise ScenarioError(key, text, f"only {ALLOWED} (found {exc})", where) from None
    keys = tuple(dict.fromkeys(_keys(node)))
    if not keys:
        raise ScenarioError(key, text, "an expression over summary keys, not a constant", where)
    for path in keys:
        problem = key_problem(path)
        if problem:
            raise ScenarioError(key, text, f"summary keys only: {problem}", where)
    return Criterion(name, text.strip(), node, keys)


# --- the layout of summary.json ---------------------------------------------------------------


def _strip_optional(tp: Any) -> Any:
    if typing.get_origin(tp) in (Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0] if len(args) == 1 else Any
    return tp


def _fields(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: _strip_optional(hints[f.name]) for f in dataclasses.fields(cls)}


def key_problem(path: str) -> str | None:
    """Why ``path`` is not a key of summary.json, or None when it is one.

    Walks :class:`RunSummary`'s fields; a table keyed by names (``rms``, ``timing.uart``)
    accepts any name; ``parameters.<key>`` must be a declared scenario parameter.
    """
    parts = path.split(".")
    if parts[0] == "parameters":
        rest = ".".join(parts[1:])
        if rest in PARAMS_BY_KEY:
            return None
        return f"{path}: {rest or '(nothing)'} is not a scenario parameter (see `tasr-fil params`)"
    tp: Any = RunSummary
    for n, part in enumerate(parts):
        where = ".".join(parts[:n]) or "the summary"
        if tp is Any:
            return None
        if dataclasses.is_dataclass(tp):
            fields = _fields(tp)  # type: ignore[arg-type]
            if part not in fields:
                return f"{where} has no key {part!r} (its keys: {', '.join(fields)})"
            tp = fields[part]
        elif typing.get_origin(tp) is dict:
            tp = typing.get_args(tp)[1]
        else:
            return f"{where} is a value, it has no key {part!r}"
    if dataclasses.is_dataclass(tp):
        return f"{path} is a table: name one of its keys ({', '.join(_fields(tp))})"  # type: ignore[arg-type]
    if typing.get_origin(tp) is dict:
        return f"{path} is a table: name one of its keys"
    return None


# --- evaluation ------------------------------------------------------------------------------


def _value(operand: Operand, row: Mapping[str, Any]) -> Any:
    if isinstance(operand, Const):
        return operand.value
    return row.get(operand.path)


def _compare(node: Compare, row: Mapping[str, Any]) -> Verdict:
    left = _value(node.left, row)
    result: Verdict = True
    for op, right_operand in zip(node.ops, node.rights, strict=True):
        right = _value(right_operand, row)
        if left is None or right is None:
            result = None
        else:
            try:
                holds = COMPARISONS[op](left, right)
            except TypeError:  # a string against a number: not decidable
                holds = None
            if holds is False:
                return False
            if holds is None:
                result = None
        left = right
    return result


def _evaluate(node: Node, row: Mapping[str, Any]) -> Any:
    if isinstance(node, Compare):
        return _compare(node, row)
    if isinstance(node, Not):
        inner = _evaluate(node.operand, row)
        return None if inner is None else not inner
    if isinstance(node, BoolOp):
        unknown = False
        for part in node.operands:
            v = _evaluate(part, row)
            if v is None:
                unknown = True
            elif bool(v) is not node.conjunction:
                return not node.conjunction  # and: one false decides; or: one true
        return None if unknown else node.conjunction
    return _value(node, row)
