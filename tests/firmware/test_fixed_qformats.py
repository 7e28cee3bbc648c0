"""Q formats, counter indices, the integer constants and the HAL-edge conversions."""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_py.errors import ParameterError
from firmware_py.reference.params import BacksteppingGains, ControllerParams, TdParams
from firmware_py.stm32.binding import constants_table, edge_q, params_q, round_q
from firmware_py.stm32.control_q import Lin
from firmware_py.stm32.qformats import (
    ACC_LIMIT,
    ANGLE_FRAC,
    DOT_FRAC,
    FORCE_FRAC,
    MOMENT_FRAC,
    N_SAT,
    POS_FRAC,
    SAT_NAMES,
    SIGNALS,
    VEL_FRAC,
    QFormat,
    Sat,
)
from firmware_py.stm32.qmath import INT32_MAX, INT32_MIN


def _range(frac: int) -> float:
    return QFormat("", frac, "").max_value


def test_formats_hold_the_ranges_the_missions_need() -> None:
    assert _range(POS_FRAC) >= 2 * 100.0  # ±100 m positions, and their differences
    assert _range(ANGLE_FRAC) >= 500.0  # continuous yaw: 80 turns
    assert _range(VEL_FRAC) >= 4 * 4.0  # speeds ±4 m/s with margin, w_d at a 5 m error
    assert _range(DOT_FRAC) >= 20 * 50.0  # z3 up to ±50 m/s² with a ×20 margin
    assert _range(FORCE_FRAC) >= 4.0 and _range(MOMENT_FRAC) >= 0.5
    assert QFormat("Q9.22", ANGLE_FRAC, "rad").lsb == 2.0**-22
    assert {s.q for s in SIGNALS} >= {"Q8.23", "Q9.22", "Q5.26", "Q10.21", "Q3.28", "Q0.31"}


def test_counter_indices_are_dense_and_grouped() -> None:
    assert [getattr(Sat, n) for n in SAT_NAMES] == list(range(N_SAT))
    for ch in ("U", "R", "W"):
        base = getattr(Sat, f"LESO_{ch}_E")
        assert [getattr(Sat, f"LESO_{ch}_{s}") for s in ("Z1", "Z2", "Z3")] == [
            base + 1,
            base + 2,
            base + 3,
        ]
    for td in ("U", "R"):
        base = getattr(Sat, f"TD_{td}_V1")
        assert (getattr(Sat, f"TD_{td}_V2"), getattr(Sat, f"TD_{td}_FH")) == (base + 1, base + 2)
    pq = params_q()
    assert pq.leso_u.sat_index == Sat.LESO_U_E and pq.td_r.sat_index == Sat.TD_R_V1


@given(st.fractions(min_value=-1000, max_value=1000), st.integers(0, 40))
def test_round_q_is_round_half_away_from_zero(value: Fraction, frac: int) -> None:
    x = value * (1 << frac)
    got = round_q(value, frac)
    assert abs(got - x) <= Fraction(1, 2)
    if abs(got - x) == Fraction(1, 2):
        assert abs(got) > abs(x)  # ties away from zero


@given(st.floats(-255.0, 255.0, allow_nan=False))
def test_edge_conversion_is_lroundf_of_the_float32_value(v: float) -> None:
    f = float(np.float32(v))
    want = math.floor(abs(f) * 2**POS_FRAC + 0.5) * (1 if f >= 0 else -1)
    cnt = [0] * N_SAT
    assert edge_q(v, POS_FRAC, cnt) == want
    assert cnt == [0] * N_SAT


def test_edge_conversion_clamps_and_counts() -> None:
    cnt = [0] * N_SAT
    assert edge_q(1000.0, POS_FRAC, cnt) == INT32_MAX
    assert edge_q(-1e30, POS_FRAC, cnt) == INT32_MIN
    assert edge_q(math.nan, POS_FRAC, cnt) == 0
    assert cnt[Sat.INPUT] == 3


def _lins(obj: object) -> list[tuple[str, Lin]]:
    return [
        (f.name, getattr(obj, f.name))
        for f in dataclasses.fields(obj)  # type: ignore[arg-type]
        if isinstance(getattr(obj, f.name), Lin)
    ]


def test_every_accumulator_fits_int64_for_any_int32_operands() -> None:
    pq = params_q()
    bases = {"r_d", "x_bar", "u_d", "w_d", "w_d_dot", "r_d_dot"}
    for name, lin in _lins(pq):
        assert all(abs(c) <= INT32_MAX for c in lin.c), name
        worst = sum(abs(c) << 31 for c in lin.c) + ((1 << 31) << lin.g if name in bases else 0)
        assert worst < ACC_LIMIT, name
        assert 8 <= lin.g <= 31, name
    for leso in (pq.leso_u, pq.leso_r, pq.leso_w):
        for g, cs in ((leso.g1, (leso.t1, leso.nb1)), (leso.g2, (leso.t2, leso.nb2, leso.tb))):
            assert ((1 << 31) << g) + sum(abs(c) << 31 for c in cs) < ACC_LIMIT


def test_constants_are_accurate() -> None:
    table = constants_table()
    assert len(table) > 60
    for e in table:
        assert e.rel_error < 2e-6, (e.equation, e.term)  # at least 19 significant bits
    exact = {(e.equation, e.term): e for e in table}
    assert exact[("Eq. 44 surge z3", "-T b3")].rel_error < 1e-15  # T·β3 = 857.5 is exact


@pytest.mark.parametrize(
    ("params", "match"),
    [
        (ControllerParams(td_u=TdParams(R=10.0, h0=1.5)), "h0"),
        (ControllerParams(td_r=TdParams(R=5000.0, h0=0.06)), "R"),
        (ControllerParams(gains=BacksteppingGains(k6=1e9)), "k6"),
    ],
)
def test_unrepresentable_parameters_are_refused_by_name(
    params: ControllerParams, match: str
) -> None:
    with pytest.raises(ParameterError, match=match):
        params_q(params)
