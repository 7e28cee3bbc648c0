"""The fixed-point LESO against the float golden model; saturation and the modular s."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.reference.leso import LesoState, leso_step
from firmware_py.reference.params import ControllerParams
from firmware_py.stm32.binding import ErrorModel, params_q
from firmware_py.stm32.leso_q import LesoStateQ, innovation_q, leso_step_q
from firmware_py.stm32.qformats import (
    ANGLE_FRAC,
    DOT_FRAC,
    FORCE_FRAC,
    MOMENT_FRAC,
    N_SAT,
    POS_FRAC,
    VEL_FRAC,
    Sat,
)
from firmware_py.stm32.qmath import INT32_MAX, INT32_MIN, wrap32

PARAMS = ControllerParams()
PQ = params_q(PARAMS)
MODEL = ErrorModel(PARAMS)
P, A, V, D = 1 << POS_FRAC, 1 << ANGLE_FRAC, 1 << VEL_FRAC, 1 << DOT_FRAC
CHANNELS = {
    # name: (integer params, float params, y scale, τ scale, wrap)
    "surge": (PQ.leso_u, PARAMS.leso_u, P, 1 << FORCE_FRAC, False),
    "yaw": (PQ.leso_r, PARAMS.leso_r, A, 1 << MOMENT_FRAC, True),
    "heave": (PQ.leso_w, PARAMS.leso_w, P, 1 << FORCE_FRAC, False),
}


@settings(max_examples=300, deadline=None)
@given(
    st.sampled_from(sorted(CHANNELS)),
    st.floats(-50.0, 50.0),  # y [m | rad]
    st.floats(-0.05, 0.05),  # z1 − y: the innovation
    st.floats(-3.0, 3.0),  # z2
    st.floats(-60.0, 60.0),  # z3
    st.floats(-1.0, 1.0),  # τ, a fraction of the bound
)
def test_leso_step_matches_float_within_the_derived_bound(  # noqa: PLR0917
    name: str, y: float, e: float, z2: float, z3: float, tau_frac: float
) -> None:
    pq, ch, ys, ts, wrap = CHANNELS[name]
    tau_max = 0.5 if name == "yaw" else 4.0
    y_q = round(y * ys)
    z1_q = round((y + e) * ys)
    z2_q, z3_q, tau_q = round(z2 * V), round(z3 * D), round(tau_frac * tau_max * ts)
    if pq.modular:
        y_q, z1_q = wrap32(y_q), wrap32(z1_q)  # as the firmware stores s and z1u
    cnt = [0] * N_SAT
    got = leso_step_q(pq, LesoStateQ(z1_q, z2_q, z3_q), y_q, tau_q, cnt)
    # the float model on the same real values (unwrapped line for surge)
    y_f, z1_f = y_q / ys, z1_q / ys
    if pq.modular:
        z1_f = y_f + wrap32(z1_q - y_q) / ys
    s_f = LesoState(z1_f, z2_q / V, z3_q / D)
    want = leso_step(ch, s_f, y_f, tau_q / ts, wrap=wrap)
    b1, b2, b3 = MODEL.leso_bound(name, s_f, y_f, tau_q / ts)
    got_z1 = got.z1 / ys
    if pq.modular:
        got_z1 = y_f + wrap32(got.z1 - y_q) / ys
    assert abs(got_z1 - want.z1) <= b1
    assert abs(got.z2 / V - want.z2) <= b2
    assert abs(got.z3 / D - want.z3) <= b3
    assert cnt == [0] * N_SAT


def test_leso_bound_is_about_half_an_lsb() -> None:
    b1, b2, b3 = MODEL.leso_bound("surge", LesoState(1.0, 1.0, 10.0), 1.0, 4.0)
    assert 0.5 / P <= b1 < 0.6 / P
    assert 0.5 / V <= b2 < 1.0 / V  # T b · τ carries the constant's rounding
    assert 0.5 / D <= b3 < 0.6 / D


def test_surge_arc_length_wraps_and_the_innovation_stays_small() -> None:
    pq = PQ.leso_u
    # s just past the wrap (512 m period), z1u just before it: 2 mm apart on the line
    s = wrap32(INT32_MAX + P // 1000)
    z1 = INT32_MAX - P // 1000
    cnt = [0] * N_SAT
    e = innovation_q(pq, z1, s, cnt, Sat.LESO_U_E)
    assert e == -(2 * (P // 1000)) << (28 - POS_FRAC)
    nxt = leso_step_q(pq, LesoStateQ(z1, V // 2, 0), s, 0, cnt)
    assert nxt.z1 < 0  # z1u crossed the wrap too (0.5 m/s · 0.02 s = 1 cm forward)
    assert cnt == [0] * N_SAT  # modular by design: nothing clamped or counted


def test_yaw_innovation_is_wrapped() -> None:
    pq = PQ.leso_r
    cnt = [0] * N_SAT
    z1, y = round(3.1 * A), round(-3.1 * A)
    e = innovation_q(pq, z1, y, cnt, Sat.LESO_R_E) / (1 << 28)
    assert math.isclose(e, 6.2 - 2 * math.pi, abs_tol=1e-6)  # two roundings and 2·PI_Q


def test_heave_innovation_beyond_8_m_is_clamped_and_counted() -> None:
    pq = PQ.leso_w
    cnt = [0] * N_SAT
    e = innovation_q(pq, 20 * P, 0, cnt, Sat.LESO_W_E)
    assert e == INT32_MAX
    assert cnt[Sat.LESO_W_E] == 1


def test_leso_states_saturate_at_the_edges_and_never_wrap() -> None:
    for name in ("heave", "yaw"):
        pq = CHANNELS[name][0]
        i = pq.sat_index
        cnt = [0] * N_SAT
        up = leso_step_q(pq, LesoStateQ(0, INT32_MAX, INT32_MAX), 0, INT32_MAX, cnt)
        assert up.z2 == INT32_MAX  # pushed further up: clamped, not wrapped negative
        down = leso_step_q(pq, LesoStateQ(0, INT32_MIN, INT32_MIN), 0, INT32_MIN, cnt)
        assert down.z2 == INT32_MIN
        assert cnt[i + 2] == 2
        # z3 pushed past its edge by a large innovation (z1 3 m or rad above y)
        big = leso_step_q(pq, LesoStateQ(3 * CHANNELS[name][2], 0, INT32_MIN + 5), 0, 0, cnt)
        assert big.z3 == INT32_MIN
        assert cnt[i + 3] >= 1
