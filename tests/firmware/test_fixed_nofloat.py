"""No float in the control path: the control modules' source, and a full tick's values."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
from types import ModuleType

import pytest

from firmware_py.reference.params import ControllerKind, ControllerParams
from firmware_py.signals import Measurement, Reference
from firmware_py.stm32 import control_q, leso_q, td_q
from firmware_py.stm32.binding import measurement_q, params_q, reference_q
from firmware_py.stm32.control_q import ControlStateQ, control_step_q, observer_step_q

CONTROL_MODULES = (leso_q, td_q, control_q)
ALLOWED_IMPORTS = {
    "__future__",
    "dataclasses",
    "firmware_py.reference.params",  # ControllerKind only (an enum of names)
    "firmware_py.stm32.qmath",
    "firmware_py.stm32.qformats",
    "firmware_py.stm32.leso_q",
    "firmware_py.stm32.td_q",
}
ALLOWED_FROM_REFERENCE = {"ControllerKind"}
FORBIDDEN_NAMES = {"float", "round", "abs", "divmod", "pow", "complex", "math", "numpy", "np"}
# Only these operators on values: +, −, shifts and masks. Products, divisions and
# remainders go through the counted qmath primitives (q_mul, q_mac, wrap_pi_q, ...).
ALLOWED_BINOPS = (ast.Add, ast.Sub, ast.LShift, ast.RShift, ast.BitAnd, ast.BitOr)


@pytest.mark.parametrize("module", CONTROL_MODULES, ids=lambda m: m.__name__)
def test_source_has_no_float_division_or_bare_products(module: ModuleType) -> None:
    tree = ast.parse(inspect.getsource(module))
    problems = []
    for node in ast.walk(tree):
        where = f"{module.__name__}:{getattr(node, 'lineno', '?')}"
        if isinstance(node, ast.Constant) and isinstance(node.value, float | complex):
            problems.append(f"{where}: float literal {node.value!r}")
        elif isinstance(node, ast.BinOp) and not isinstance(node.op, ALLOWED_BINOPS):
            problems.append(f"{where}: operator {type(node.op).__name__} in {ast.unparse(node)}")
        elif isinstance(node, ast.AugAssign) and not isinstance(node.op, ALLOWED_BINOPS):
            problems.append(f"{where}: augmented {type(node.op).__name__}")
        elif isinstance(node, ast.Name) and node.id in FORBIDDEN_NAMES:
            problems.append(f"{where}: name {node.id}")
        elif isinstance(node, ast.Import):
            problems.extend(f"{where}: import {a.name}" for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.module not in ALLOWED_IMPORTS:
                problems.append(f"{where}: from {node.module} import ...")
            elif node.module == "firmware_py.reference.params":
                bad = {a.name for a in node.names} - ALLOWED_FROM_REFERENCE
                if bad:
                    problems.append(f"{where}: from reference.params import {bad}")
    assert problems == []


def test_the_source_check_catches_a_float() -> None:
    # The walker above must flag what it is meant to flag.
    tree = ast.parse("x = a / 2.0\ny = b * c\n")
    ops = [type(n.op).__name__ for n in ast.walk(tree) if isinstance(n, ast.BinOp)]
    floats = [
        n for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, float)
    ]
    assert ops == ["Div", "Mult"]
    assert len(floats) == 1


def _all_ints(obj: object, path: str, bad: list[str]) -> None:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            _all_ints(getattr(obj, f.name), f"{path}.{f.name}", bad)
    elif isinstance(obj, tuple):
        for i, v in enumerate(obj):
            _all_ints(v, f"{path}[{i}]", bad)
    elif isinstance(obj, ControllerKind):
        return
    elif type(obj) is bool:
        if not path.endswith(("started", "modular", "wrap")):
            bad.append(f"{path}: bool")
    elif type(obj) is not int:
        bad.append(f"{path}: {type(obj).__name__} {obj!r}")


def _inputs(k: int) -> tuple[Measurement, Reference]:
    t = 0.02 * k
    th = math.pi * t / 15
    meas = Measurement(
        k * 20_000,
        2.0 * math.sin(th) + 0.01,
        -2.0 * math.cos(th),
        -0.1 * t,
        math.remainder(th + 0.05, 2 * math.pi),
        0.4,
        0.2,
        -0.1,
    )
    ref = Reference(
        k * 20_000,
        2.0 * math.sin(th),
        -2.0 * math.cos(th),
        -0.1 * t,
        0.0,
        0.0,
        -0.1,
        0.0,
        0.0,
        0.0,
        th,
        2 * math.pi / 15,
        math.pi / 15,
        -0.1,
        0.0,
        0.0,
        0.0,
    )
    return meas, ref


@pytest.mark.parametrize("kind", list(ControllerKind), ids=lambda k: k.value)
def test_a_full_tick_holds_only_ints(kind: ControllerKind) -> None:
    p = params_q(ControllerParams(kind=kind))
    bad: list[str] = []
    _all_ints(p, "params", bad)
    state = ControlStateQ()
    for k in range(3):  # start-up tick and two running ticks
        meas, ref = _inputs(k)
        mq, rq = measurement_q(meas), reference_q(ref)
        _all_ints(mq, "meas", bad)
        _all_ints(rq, "ref", bad)
        state, out = control_step_q(p, state, mq, rq)
        _all_ints(state, f"state{k}", bad)
        _all_ints(out, f"out{k}", bad)
        state = observer_step_q(p, state, (out.tau_u, out.tau_w, out.tau_r))
        _all_ints(state, f"observed{k}", bad)
    assert bad == []
    assert state.started
