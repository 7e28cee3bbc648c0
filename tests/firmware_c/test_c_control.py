"""The C control law against control_q.py: random states and inputs, then golden vectors.

The random part starts both implementations from the same arbitrary state (realistic
magnitudes, and the whole int32 range so that every clamp and counter is exercised) and
compares the next state, every output and every saturation counter of one control step
and one observer step. The golden-vector part replays `tasr-fil vectors` sets of every
controller kind through the C law bit for bit.
"""

from __future__ import annotations

import ctypes
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from firmware_py.reference.params import BacksteppingGains, ControllerKind, ControllerParams
from firmware_py.stm32 import c_law
from firmware_py.stm32.binding import params_q
from firmware_py.stm32.control_q import (
    ControlStateQ,
    MeasurementQ,
    ReferenceQ,
    control_step_q,
    observer_step_q,
)
from firmware_py.stm32.leso_q import LesoStateQ
from firmware_py.stm32.qformats import N_SAT
from firmware_py.stm32.td_q import TdStateQ
from firmware_py.stm32.vectors import load_vectors, replay
from hil_bridge.cli import main

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
RNG_SEED = 4401  # [-]
N_CASES = 400  # random steps per controller kind and magnitude


EDGES = np.array([INT32_MIN, INT32_MIN + 1, -(2**30), -1, 0, 1, 2**30, INT32_MAX - 1, INT32_MAX])


def _ints(rng: np.random.Generator, n: int, spread: str) -> list[int]:
    if spread == "realistic":  # |x| ≲ 8 in Q23
        return [int(v) for v in rng.integers(-(2**26), 2**26, size=n)]
    full = rng.integers(INT32_MIN, INT32_MAX, size=n, endpoint=True, dtype=np.int64)
    wide = full >> rng.integers(0, 32, size=n)  # every bit length equally likely
    if spread == "extreme":
        wide = np.where(rng.random(n) < 0.4, rng.choice(EDGES, size=n), wide)
    return [int(v) for v in wide]


def _state(rng: np.random.Generator, spread: str) -> ControlStateQ:
    v = _ints(rng, 24, spread)
    sat = rng.integers(0, 5, size=N_SAT).tolist()
    return ControlStateQ(
        started=bool(rng.integers(0, 4)),  # mostly started
        yaw_raw_prev=v[0], theta=v[1], s=v[2], x_prev=v[3], y_prev=v[4], z=v[5],
        leso_u=LesoStateQ(*v[6:9]), leso_r=LesoStateQ(*v[9:12]), leso_w=LesoStateQ(*v[12:15]),
        td_u=TdStateQ(*v[15:17]), td_r=TdStateQ(*v[17:19]), u_d_prev=v[19], r_d_prev=v[20],
        sat=tuple(sat),
    )  # fmt: skip


def _inputs(rng: np.random.Generator, spread: str) -> tuple[MeasurementQ, ReferenceQ]:
    v = _ints(rng, 17, spread)
    t_us = int(rng.integers(0, 10**9))
    return MeasurementQ(t_us, *v[:7]), ReferenceQ(t_us, *v[7:])


def _c_step(
    lib: ctypes.CDLL, law: c_law.LawParams, s: ControlStateQ, m: MeasurementQ, r: ReferenceQ
) -> tuple[ControlStateQ, object]:
    st = c_law.state_c(s)
    out = c_law.ControlOut()
    lib.tasr_control_step(
        ctypes.byref(law), ctypes.byref(st), ctypes.byref(c_law.meas_c(m)),
        ctypes.byref(c_law.ref_c(r)), ctypes.byref(out),
    )  # fmt: skip
    return c_law.state_from_c(st), c_law.out_from_c(out, st.sat)


def _c_observe(
    lib: ctypes.CDLL,
    law: c_law.LawParams,
    s: ControlStateQ,
    tau: tuple[int, int, int],
    gaps: tuple[int, int, int],
) -> ControlStateQ:
    st = c_law.state_c(s)
    lib.tasr_observer_step(ctypes.byref(law), ctypes.byref(st), *tau, (ctypes.c_int32 * 3)(*gaps))
    return c_law.state_from_c(st)


PARAMS = {
    **{k.value: ControllerParams(kind=k) for k in ControllerKind},
    "tds-leso-bsc, other gains": ControllerParams(
        gains=BacksteppingGains(k1=0.5, k2=3.0, k3=2.0, k4=1.5, k5=4.0, k6=7.0, k7=3.0, k8=5.0)
    ),
}


SPREADS = ("realistic", "wide", "extreme")


@pytest.mark.parametrize("spread", SPREADS)
@pytest.mark.parametrize("name", sorted(PARAMS))
def test_random_steps_are_bit_exact(clib: ctypes.CDLL, name: str, spread: str) -> None:
    p = params_q(PARAMS[name])
    law = c_law.law_params_c(p)
    rng = np.random.default_rng([RNG_SEED, sorted(PARAMS).index(name), SPREADS.index(spread)])
    bad = []
    for case in range(N_CASES):
        s = _state(rng, spread)
        m, r = _inputs(rng, spread)
        want = control_step_q(p, s, m, r)
        got = _c_step(clib, law, s, m, r)
        if got != want:
            bad.append(("control", case))
            continue
        tau = tuple(_ints(rng, 3, spread))
        # missed ticks before the sample: none, within the gain table, beyond it
        gaps = tuple(int(g) for g in rng.choice([0, 0, 1, 2, 5, 31, 32, 33, 1000], size=3))
        got_s = _c_observe(clib, law, want[0], tau, gaps)  # type: ignore[arg-type]
        if got_s != observer_step_q(p, want[0], tau, gaps):  # type: ignore[arg-type]
            bad.append(("observer", case))
    assert bad[:5] == []


def test_a_struct_mirror_round_trips(clib: ctypes.CDLL) -> None:
    rng = np.random.default_rng([RNG_SEED, 99])
    s = _state(rng, "extreme")
    assert c_law.state_from_c(c_law.state_c(s)) == s
    law = c_law.law_params_c(params_q())
    assert law.td_u.d_sq == params_q().td_u.d_sq and law.kind == 0
    assert ctypes.sizeof(law) == clib.tasr_sizeof_law_params()


# --- golden vectors -------------------------------------------------------------------------

VECTOR_SETS = {
    "spiral": ["spiral"],  # the whole default scenario: 100 s, 5000 ticks
    "raster": ["raster"],  # 220 s, 11000 ticks, β = 5
    "raster-bsc": ["raster", "--set", "controller=bsc", "--set", "duration_s=40"],
    "spiral-leso-bsc": ["spiral", "--set", "controller=leso-bsc", "--set", "beta=5"],
}


@pytest.fixture(scope="module", params=sorted(VECTOR_SETS))
def vector_set(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp(f"vectors-{request.param}")
    assert main(["vectors", *VECTOR_SETS[request.param], "--out", str(out), "--no-check"]) == 0
    return out


def test_golden_vectors_replay_bit_for_bit_through_c(clib: ctypes.CDLL, vector_set: Path) -> None:
    gv = load_vectors(vector_set)
    assert len(gv.rows) >= 2000
    assert c_law.replay_vectors(gv) == []


def test_a_changed_vector_is_reported_where_it_is(clib: ctypes.CDLL, vector_set: Path) -> None:
    gv = load_vectors(vector_set)
    col = 2 + 7 + 10 + 1  # the first `out` column after tau_u: out.tau_w
    rows = [list(r) for r in gv.rows]
    rows[77][col] += 1
    bad = c_law.replay_vectors(dataclasses.replace(gv, rows=rows))
    assert [(m.tick, m.column, m.got - m.expected) for m in bad] == [(77, "out.tau_w:Q8.23", -1)]
    assert replay(dataclasses.replace(gv, rows=rows[:100]))[0].tick == 77  # the Python core agrees
