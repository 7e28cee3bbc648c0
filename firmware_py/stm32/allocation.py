"""Thrust allocation of the STM32F4 firmware: τ = (τu, τw, τr) → jet thrusts F, ankle angles γ.

Two implementations of one algorithm: :func:`allocate` in float64 (the golden model) and
:func:`allocate_q` in integers only (the firmware; its C twin is a line-by-line copy).

Geometry ("H" mode, Eqs. 1-2, with the lever arm l this project adds, SPEC §1)::

    τu = -F1 cos γ1 + F2 cos γ2 + F3 cos γ3 - F4 cos γ4
    τw = -F1 sin γ1 - F2 sin γ2 - F3 sin γ3 - F4 sin γ4
    τr = l (F1 cos γ1 - F2 cos γ2 + F3 cos γ3 - F4 cos γ4)

With h_i = F_i cos γ_i, v_i = F_i sin γ_i and m = τr / l the equations split into

    h1 - h2 = (m - τu) / 2 =: A12     h3 - h4 = (m + τu) / 2 =: A34     Σ v_i = -τw

so surge and yaw fix only the DIFFERENCE inside each pair: the null space
{[1,1,0,0], [0,0,1,1]} adds a common n to a pair without changing τu or τr. A jet can give
|v_i| ≤ min(t |h_i|, sqrt(Fm² - h_i²)), t = tan(γmax), Fm = 0.95 N, and the best a pair
with difference a = |A| can give is (``pair_heave_capacity``)::

    P(a) = t · max(a, 2hc - a)        0 ≤ a ≤ 2hc        hc = Fm cos γmax
    P(a) = sqrt(4 Fm² - a²)           2hc ≤ a ≤ 2 Fm

(common-mode pair for small a, n = hc - a/2; split pair above). P dips to Fm/2 at a = hc:
the feasible set is NOT convex, and heave capacity H(τu, m) = P(|A12|) + P(|A34|) is
non-monotone in τu (with m = 0: 1.9 N at τu = 0 and at |τu| = 4hc = 3.29 N, 0.95 N at
|τu| = 2hc).

Priority when τ cannot be achieved (lexicographic):

1. yaw: m is clamped to |m| ≤ 4 Fm (|τr| ≤ 0.475 N·m); never traded for heave or surge;
2. surge is clamped to the horizontal budget |τu| ≤ 4 Fm - |m|;
3. heave: if |τw| ≤ H(τu, m) the command is achieved exactly. Otherwise let H* be the best
   capacity on the SEGMENT from the surge command to 0 (surge is only reduced, never
   amplified or reversed) and V* = min(|τw|, H*) - ε, ε = ``heave_slack_n`` (0 by
   default). If H(τu, m) ≥ V*, surge is kept and heave is H(τu, m); else surge is given up
   just enough: the largest |τu| on the segment with H ≥ V*, heave V*. A slack ε > 0 keeps
   newtons of surge from being thrown away for millinewtons of heave where the command sits
   on the upper branch, at the price of ε of heave on every tick that heave is short.
   (``heave_over_surge = False`` selects the other order for experiments: surge kept, heave
   clamped to H(τu, m).)

Reversal hold (:func:`allocate_step`, :func:`allocate_step_q`: the allocation with its
memory, what the firmware runs). H has two branches: the LOWER one, |τu| + |m| ≤ 2hc,
where each pair's jets push the same way and the null space carries the heave, and the
UPPER one, where a pair's jets push against each other (H back at 1.9 N at |τu| = 4hc,
every jet at Fm and 30°). Moving between them reverses two jets: their thrust passes
through zero (50 ms ESC lag) and their ankles swing through 2γmax = 60° (0.1 s at 600°/s),
with the jets' heave component shrinking and even pointing the wrong way meanwhile — a loss
the static B(γ)F does not show, and on the spiral at β = 5, where heave has no reserve,
a depth error nothing recovers. A memoryless stage 3 jumps between the branches whenever
the surge command crosses the upper branch's reach, which the surge loop, seeing the jump,
does again a tick later. So while heave is short and the last allocation was on the lower
branch, stage 3 searches the lower branch only, for at most ``reversal_hold_ticks``
consecutive ticks (50: 1 s, against a 0.15 s reversal); then the upper branch is allowed
again, so that a surge demand the lower branch cannot serve (the raster's 0.5 m/s legs)
is not starved. The way down (upper → lower, heave first) is never held.
:func:`allocate` and :func:`allocate_q` are one tick without memory (no hold).

H is piecewise affine or monotone between at most 9 breakpoints (where |A| crosses 0, hc,
2hc), so stage 3 is a scan of ≤ 9 closed-form values, then one root: exact linear
interpolation on affine pieces, a fixed-length bisection on the rare pieces where a pair
is circle-limited (|τu| + |m| > 4hc = 3.29 N). No data-dependent loop is longer than that.

Then each pair's heave share is proportional to its capacity, the pair's common mode is
n = min(|Vp| / 2t, hc - |A|/2) (0 when no heave is asked: no internal fight), both jets of a
pair tilt by the same |γ| with tan γ = Vp / (|h_a| + |h_b|), and F_i = h_i sqrt(1 + tan² γ_i).
The ACHIEVED τ (what the firmware feeds back to the LESO) is B(γ)F of the returned F, γ.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

from firmware_py.errors import ParameterError, QFormatError
from firmware_py.signals import Wrench
from firmware_py.stm32.qformats import FORCE_FRAC, MOMENT_FRAC
from firmware_py.stm32.qmath import (
    ANGLE_FRAC_BITS,
    INT32_MAX,
    count_event,
    isqrt_u64,
    q_div,
    q_mul,
    q_neg,
    q_rescale,
    require_int32,
    rshift_round,
    sat32,
)

N_JETS = 4
THRUST_LIMIT_N = 0.95  # [N] |F_i| per jet (Table 1: 3.8 N in total)
ANKLE_LIMIT_RAD = math.pi / 6  # [rad] |γ_i| ≤ π/6 (paper Sec. 2.3)
LEVER_ARM_M = 0.125  # [m] l in τr (assumption, ~ hull radius; SPEC §1)

# Saturation counter offsets (C: sat_count[index + SAT_*]).
SAT_SURGE = 0  # τu reduced: horizontal budget or heave priority
SAT_HEAVE = 1  # τw reduced: beyond the heave capacity
SAT_YAW = 2  # τr reduced: |τr| > 4 Fm l
N_SAT_COUNTERS = 3

FORCE_FRAC_BITS = FORCE_FRAC  # Q8.23 forces [N] inside the allocator and for F (LSB 1.19e-7 N)
GAMMA_FRAC_BITS = ANGLE_FRAC_BITS  # Q9.22 ankle angles [rad], the firmware's angle format
FLOAT_BISECT_STEPS = 48  # bisection steps on a circle-limited piece (float): width 2^-48 · 3.8 N
TELEMETRY_BISECT_STEPS = 16  # the same for the capacity telemetry: 3.8 N · 2^-16 = 58 µN
Q_BISECT_STEPS = 27  # bisection steps (fixed point): 3.8 N · 2^23 < 2^27 LSB → 1 LSB
FLUSH_TO_ZERO_N = 1e-300  # [N, N·m] flushed to 0: subnormals start at 2.2e-308; a margin for
# the halvings and sums of the allocation
FLOAT_TIE_N = 1e-12  # [N] capacities closer than this are a tie (flat pieces of H)
Q_TIE_LSB = 3  # [Q8.23 LSB] the same in fixed point (two rounded products per capacity)
# The hold keeps the lower branch only where that costs no heave; the branches' best heave
# differ in fixed point by rounding alone where they are equal (6 LSB at |m| = 0: t·2hc
# against the thrust circle's sqrt): a difference below this is no cost.
Q_HOLD_TIE_LSB = 16  # [Q8.23 LSB] 1.9 µN
FLOAT_HOLD_TIE_N = Q_HOLD_TIE_LSB * 2.0**-FORCE_FRAC  # [N] the same in the float model
REVERSAL_HOLD_TICKS = 50  # [ticks] 1 s at 50 Hz: ≫ a two-jet reversal (0.05 s ESC lag + 0.1 s
# ankle swing of 60° at 600°/s), so that at most one reversal pair happens per second
MAX_REVERSAL_HOLD_TICKS = 3000  # [ticks] 60 s: a longer hold starves surge for good


@dataclass(frozen=True, slots=True)
class AllocParams:
    """Actuator limits and geometry of the allocation ("H" mode, SPEC §1)."""

    thrust_max_n: float = THRUST_LIMIT_N  # [N] Fm, |F_i| ≤ Fm
    ankle_limit_rad: float = ANKLE_LIMIT_RAD  # [rad] γmax, |γ_i| ≤ γmax
    lever_arm_m: float = LEVER_ARM_M  # [m] l
    heave_over_surge: bool = True  # stage 3 order; False: surge kept, heave clamped
    heave_slack_n: float = 0.0  # [N] heave shortfall accepted before surge is given up
    reversal_hold_ticks: int = REVERSAL_HOLD_TICKS  # [ticks] lower branch kept while heave is
    # short (allocate_step only); 0: no hold
    _tan_limit: float = field(init=False, repr=False, compare=False)  # tan γmax, once
    _h_corner: float = field(init=False, repr=False, compare=False)  # Fm cos γmax [N], once

    def __post_init__(self) -> None:
        _in_range("thrust_max_n", self.thrust_max_n, 1e-3, 8.0, "[N]")
        # tan γmax ≤ 1 keeps the tilt ratio in Q0.31 (fixed point); ≥ 1° keeps 1/(2t) < 29.
        _in_range("ankle_limit_rad", self.ankle_limit_rad, math.pi / 180, math.pi / 4, "[rad]")
        # 1/l < 64 and l < 1 keep 1/l in Q8.23 and l in Q0.31.
        _in_range("lever_arm_m", self.lever_arm_m, 1 / 64, 0.999, "[m]")
        _in_range("heave_slack_n", self.heave_slack_n, 0.0, 0.5, "[N]")
        if not isinstance(self.heave_over_surge, bool):
            raise ParameterError("heave_over_surge", self.heave_over_surge, "True or False")
        hold = self.reversal_hold_ticks
        if type(hold) is not int or not 0 <= hold <= MAX_REVERSAL_HOLD_TICKS:
            raise ParameterError(
                "reversal_hold_ticks", hold, f"an int in 0..{MAX_REVERSAL_HOLD_TICKS} [ticks]"
            )
        # frozen: the derived constants are set once, here (the capacity needs them per call)
        object.__setattr__(self, "_tan_limit", math.tan(self.ankle_limit_rad))
        object.__setattr__(self, "_h_corner", self.thrust_max_n * math.cos(self.ankle_limit_rad))

    @property
    def tan_limit(self) -> float:
        """t = tan γmax: |v_i| ≤ t |h_i|."""
        return self._tan_limit

    @property
    def h_corner(self) -> float:
        """hc = Fm cos γmax [N]: the horizontal part of a full, fully tilted jet."""
        return self._h_corner


def _in_range(name: str, value: float, lo: float, hi: float, unit: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(name, value, f"a number in [{lo:.6g}, {hi:.6g}] {unit}")
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ParameterError(name, value, f"a number in [{lo:.6g}, {hi:.6g}] {unit}")


@dataclass(frozen=True, slots=True)
class BranchState:
    """The reversal hold's memory between ticks (C: a static struct beside the allocator).

    Shared by the float and the fixed-point allocation: a flag and a tick count.
    """

    upper: bool = False  # the last allocation was on the upper branch (|τu| + |m| > 2hc)
    held_ticks: int = 0  # consecutive ticks the upper branch was asked for and refused


def next_branch(hold_ticks: int, state: BranchState, upper: bool, contested: bool) -> BranchState:
    """The hold's memory after a tick that ended on ``upper`` (float and fixed point).

    ``contested``: heave was short and the surge command reached beyond the lower branch
    while the allocation was on it. The count saturates at ``hold_ticks`` (C: no wrap).
    """
    if upper or state.upper or not contested:
        return BranchState(upper, 0)
    return BranchState(upper, min(state.held_ticks + 1, hold_ticks))


def _hold_applies(hold_ticks: int, state: BranchState | None) -> bool:
    """The lower branch is held this tick (if the command asks beyond it while heave is short)."""
    return state is not None and not state.upper and state.held_ticks < hold_ticks


@dataclass(frozen=True, slots=True)
class Allocation:
    """Result of :func:`allocate` (float golden model)."""

    F: tuple[float, float, float, float]  # [N] jet thrusts F1..F4, |F_i| ≤ Fm
    gamma: tuple[float, float, float, float]  # [rad] ankle angles γ1..γ4, |γ_i| ≤ γmax
    achieved: Wrench  # τ = B(γ) F actually produced (τu [N], τw [N], τr [N·m])
    sat_surge: bool  # τu was reduced
    sat_heave: bool  # τw was reduced
    sat_yaw: bool  # τr was reduced

    @property
    def saturated(self) -> bool:
        """True if any component of τ could not be achieved."""
        return self.sat_surge or self.sat_heave or self.sat_yaw


# --------------------------------------------------------------------------------------
# Float golden model
# --------------------------------------------------------------------------------------


def pair_heave_capacity(params: AllocParams, a: float) -> float:
    """Largest |v_a + v_b| [N] a jet pair gives when its horizontal difference is |a| [N].

    P(a) = t·max(a, 2hc - a) for a ≤ 2hc, sqrt(4Fm² - a²) up to 2Fm, 0 beyond.
    """
    a = abs(a)
    fm = params.thrust_max_n
    hc2 = 2.0 * params.h_corner
    if a >= 2.0 * fm:
        return 0.0
    if a >= hc2:
        return math.sqrt(4.0 * fm * fm - a * a)  # both jets on the thrust circle
    return params.tan_limit * max(a, hc2 - a)  # both jets at the tilt limit


def heave_capacity(tau_u: float, tau_r: float, params: AllocParams | None = None) -> float | None:
    """Largest |τw| [N] achievable together with exactly (τu [N], τr [N·m]).

    None if (τu, τr) alone exceed the horizontal budget |τu| + |τr|/l ≤ 4 Fm.
    """
    p = params if params is not None else AllocParams()
    m = tau_r / p.lever_arm_m
    if abs(tau_u) + abs(m) > 4.0 * p.thrust_max_n:
        return None
    return _capacity(p, abs(tau_u), abs(m))


def _capacity(p: AllocParams, s: float, mu: float) -> float:
    """H(s, μ) = P(|μ - s|/2) + P((μ + s)/2): heave capacity at |τu| = s, |m| = μ."""
    return pair_heave_capacity(p, (mu - s) / 2.0) + pair_heave_capacity(p, (mu + s) / 2.0)


def _breakpoints(s1: float, mu: float, hc: float) -> list[float]:
    """Where a pair difference |A| crosses 0, hc or 2hc on s ∈ [0, s1], descending."""
    cands = (mu, mu + 2 * hc, mu - 2 * hc, mu + 4 * hc, mu - 4 * hc, 2 * hc - mu, 4 * hc - mu)
    inner = {c for c in cands if 0.0 < c < s1}
    return sorted({s1, 0.0} | inner, reverse=True)


def _surge_for_heave(
    p: AllocParams, s1: float, mu: float, v: float, steps: int = FLOAT_BISECT_STEPS
) -> tuple[float, float]:
    """Stage 3 of the priority: (|τu| kept, |heave| achieved) when H(s1, μ) < v."""
    hc = p.h_corner
    bs = _breakpoints(s1, mu, hc)
    hs = [_capacity(p, b, mu) for b in bs]
    hmax = max(hs)
    target = min(v, hmax) - p.heave_slack_n  # heave may fall short by the slack, not more
    if hs[0] >= target:  # within the slack at the commanded surge: surge is kept
        return s1, hs[0]
    if target >= hmax - FLOAT_TIE_N:  # (slack 0) keep the largest surge reaching the best
        # capacity; H has flat pieces: rounding must not pick the wrong end of one
        k = next(i for i in range(len(bs)) if hs[i] >= hmax - FLOAT_TIE_N)
        return bs[k], hs[k]
    k = next(i for i in range(1, len(bs)) if hs[i] >= target - FLOAT_TIE_N)
    lo, hi = bs[k], bs[k - 1]  # H(lo) ≥ target > H(hi)
    mid = 0.5 * (lo + hi)
    if abs(mu - mid) < 4 * hc and mu + mid < 4 * hc:  # affine piece: interpolation is exact
        s = lo + (hs[k] - target) * (hi - lo) / (hs[k] - hs[k - 1])
        return min(max(s, lo), hi), target
    for _ in range(steps):  # monotone piece with a circle-limited pair
        mid = 0.5 * (lo + hi)
        if _capacity(p, mid, mu) >= target:
            lo = mid
        else:
            hi = mid
    return lo, target


def _pair(p: AllocParams, a: float, vp: float) -> tuple[float, float, float, float]:
    """Jets of one pair: (h_a, h_b, v_a, v_b) with h_a - h_b = a and v_a + v_b = vp."""
    hc = p.h_corner
    t = p.tan_limit
    half = 0.5 * abs(a)
    n = 0.0 if half >= hc else min(abs(vp) / (2.0 * t), hc - half)  # null-space common mode
    h_a = 0.5 * a + n
    h_b = h_a - a
    s = abs(h_a) + abs(h_b)
    r = 0.0 if s == 0.0 else min(max(vp / s, -t), t)  # tan γ of both jets (up to sign h)
    return h_a, h_b, r * abs(h_a), r * abs(h_b)


def _jet(h: float, v: float) -> tuple[float, float]:
    """(F, γ) with F cos γ = h, F sin γ = v, cos γ > 0 (F takes the sign of h)."""
    if h == 0.0:
        return 0.0, 0.0
    f = math.copysign(math.hypot(h, v), h)
    return f, math.atan(v / h)


def allocate(
    tau_u: float, tau_w: float, tau_r: float, params: AllocParams | None = None
) -> Allocation:
    """Allocate τ (τu [N], τw [N], τr [N·m]) to four jets and four ankles (float golden).

    One tick without memory (no reversal hold): the priority of the module docstring;
    returns F, γ, the achieved τ and which components saturated. Raises
    :class:`ParameterError` for a non-finite τ.
    """
    p = params if params is not None else AllocParams()
    return _allocate(p, tau_u, tau_w, tau_r, None)[0]


def allocate_step(
    state: BranchState,
    tau_u: float,
    tau_w: float,
    tau_r: float,
    params: AllocParams | None = None,
) -> tuple[BranchState, Allocation]:
    """One tick of the allocation with its reversal hold (float golden of the firmware's).

    As :func:`allocate`, but while heave is short and ``state`` is on the lower branch,
    surge stays on the lower branch for up to ``reversal_hold_ticks`` ticks (module
    docstring). Returns the next state and the allocation.
    """
    p = params if params is not None else AllocParams()
    out, upper, contested = _allocate(p, tau_u, tau_w, tau_r, state)
    return next_branch(p.reversal_hold_ticks, state, upper, contested), out


def _flushed(tau_u: float, tau_w: float, tau_r: float) -> tuple[float, float, float]:
    """τ checked finite and flushed to zero below :data:`FLUSH_TO_ZERO_N`."""
    for name, val in (("tau_u", tau_u), ("tau_w", tau_w), ("tau_r", tau_r)):
        if isinstance(val, bool) or not isinstance(val, numbers.Real) or not math.isfinite(val):
            raise ParameterError(name, val, "a finite number (τu, τw [N], τr [N·m])")
    # flush to zero, as the M4's FPU in flush-to-zero mode does: a (near-)subnormal command
    # has lost the relative precision that the tan(π/6) tilt limit is checked with
    u, w, r = (0.0 if abs(v) < FLUSH_TO_ZERO_N else float(v) for v in (tau_u, tau_w, tau_r))
    return u, w, r


@dataclass(frozen=True, slots=True)
class _Stages:
    """Stages 1-3 and the hold (float): the horizontal parts and heave to give the jets."""

    m: float  # [N] τr / l after the yaw clamp
    m_cmd: float  # [N] τr / l asked
    u: float  # [N] surge to give
    v: float  # [N] Σ v_i = -τw to give
    sat_heave: bool
    upper: bool  # |u| + |m| > 2hc: the upper branch
    contested: bool  # the hold was asked for (see allocate_step)


def _stages(
    p: AllocParams,
    tau_u: float,
    tau_w: float,
    tau_r: float,
    state: BranchState | None,
    *,
    steps: int = FLOAT_BISECT_STEPS,
) -> _Stages:
    fm4 = 4.0 * p.thrust_max_n
    m_cmd = tau_r / p.lever_arm_m  # m = τr / l [N]
    m = min(max(m_cmd, -fm4), fm4)  # stage 1: yaw
    s_max = fm4 - abs(m)
    u1 = min(max(float(tau_u), -s_max), s_max)  # stage 2: horizontal budget
    v_cmd = -float(tau_w)  # Σ v_i = -τw
    mu, s1 = abs(m), abs(u1)
    v_abs = abs(v_cmd)
    s_lower = max(0.0, 2.0 * p.h_corner - mu)  # the lower branch ends at |τu| = 2hc - |m|
    cap1 = _capacity(p, s1, mu)
    if v_abs <= cap1 + FLOAT_TIE_N:  # a rounding shortfall is a tie
        s, v_ok = s1, v_abs
    elif p.heave_over_surge:  # stage 3: heave before surge
        s, v_ok = _surge_for_heave(p, s1, mu, v_abs, steps)
    else:  # stage 3, the alternative: surge kept, heave clamped to what is left
        s, v_ok = s1, cap1
    # the reversal hold: surge would go to the upper branch (two jets reverse) while heave
    # asks more than the lower branch's end gives
    h_lower = _capacity(p, s_lower, mu)
    contested = p.heave_over_surge and 0.0 < s_lower < s and v_abs > h_lower + FLOAT_TIE_N
    if contested and _hold_applies(p.reversal_hold_ticks, state):
        s_low, v_low = (
            (s_lower, v_abs) if v_abs <= h_lower else _surge_for_heave(p, s_lower, mu, v_abs, steps)
        )
        if v_low >= v_ok - FLOAT_HOLD_TIE_N:  # held only where that costs no heave
            s, v_ok = s_low, v_low
    return _Stages(
        m=m,
        m_cmd=m_cmd,
        u=math.copysign(s, u1),
        v=math.copysign(v_ok, v_cmd),
        sat_heave=v_ok < v_abs,
        upper=s + mu > 2.0 * p.h_corner,
        contested=contested,
    )


def _allocate(
    p: AllocParams, tau_u: float, tau_w: float, tau_r: float, state: BranchState | None
) -> tuple[Allocation, bool, bool]:
    """The allocation, whether it ended on the upper branch, and whether the hold was asked."""
    tau_u, tau_w, tau_r = _flushed(tau_u, tau_w, tau_r)
    st = _stages(p, tau_u, tau_w, tau_r, state)
    m, u, v = st.m, st.u, st.v
    a12 = 0.5 * (m - u)  # h1 - h2
    a34 = 0.5 * (m + u)  # h3 - h4
    cap12 = pair_heave_capacity(p, a12)
    cap34 = pair_heave_capacity(p, a34)
    cap = cap12 + cap34
    v12 = 0.0 if cap == 0.0 else v * cap12 / cap  # share ∝ capacity
    h1, h2, v1, v2 = _pair(p, a12, v12)
    h3, h4, v3, v4 = _pair(p, a34, v - v12)
    jets = (_jet(h1, v1), _jet(h2, v2), _jet(h3, v3), _jet(h4, v4))
    F = (jets[0][0], jets[1][0], jets[2][0], jets[3][0])
    gamma = (jets[0][1], jets[1][1], jets[2][1], jets[3][1])
    achieved = Wrench(
        tau_u=-h1 + h2 + h3 - h4,  # Eq. 2, from the jets' own components
        tau_w=-(v1 + v2 + v3 + v4),
        tau_r=p.lever_arm_m * (h1 - h2 + h3 - h4),
    )
    out = Allocation(
        F=F,
        gamma=gamma,
        achieved=achieved,
        sat_surge=u != tau_u,
        sat_heave=st.sat_heave,
        sat_yaw=m != st.m_cmd,
    )
    return out, st.upper, st.contested


def capacity(
    tau_u: float,
    tau_w: float,
    tau_r: float,
    params: AllocParams | None = None,
    state: BranchState | None = None,
) -> Wrench:
    """Per axis, the largest |τ| the allocation gives on it this tick (telemetry) [N, N·m].

    What the allocation (with ``state``: with its reversal hold) achieves on one axis when
    that axis asks for more than the jets can give and the other two keep their command:
    yaw the whole horizontal budget 4 Fm l (it comes first); heave the best on the surge
    segment the allocation may use; surge the most that still leaves the heave command (or,
    beyond reach, the most heave). The feasible set is not convex: a smaller command is
    not always achieved (H dips between the branches). Resolution: the bisection of
    :data:`TELEMETRY_BISECT_STEPS` (58 µN) where a root lies on a circle-limited piece.
    """
    p = params if params is not None else AllocParams()
    tau_u, tau_w, tau_r = _flushed(tau_u, tau_w, tau_r)
    beyond = 8.0 * p.thrust_max_n  # [N] more than the four jets give on any axis
    heave = _stages(p, tau_u, beyond, tau_r, state, steps=TELEMETRY_BISECT_STEPS).v
    surge = _stages(p, beyond, tau_w, tau_r, state, steps=TELEMETRY_BISECT_STEPS).u
    return Wrench(tau_u=abs(surge), tau_w=abs(heave), tau_r=4.0 * p.thrust_max_n * p.lever_arm_m)


# --------------------------------------------------------------------------------------
# Fixed point: atan
# --------------------------------------------------------------------------------------

# atan(x) ≈ x · Σ c_k x^(2k), k = 0..8, |x| ≤ 1: near-minimax fit (iteratively reweighted
# least squares on 400,001 points of [0, 1]) of degree 17, coefficients rounded to Q1.30.
# Error budget [q31 LSB]: fit 12.5 + coefficient rounding 9 × 1 + Horner roundings 8 × 1
# + final rounding 0.5 + x² rounding 0.2 ≤ 30.2; measured 18.6 on 2^20 + 1 points.
ATAN_COEFFS_Q30 = (
    1073741702,
    -357906040,
    214597112,
    -152055558,
    112733507,
    -77687725,
    42719512,
    -15466279,
    2638631,
)
ATAN_MAX_ERROR_LSB = 31  # [q31 LSB] bound on |atan_q31(x) - atan(x)|: 1.4e-8 rad


def atan_q31(x_q31: int) -> int:
    """atan of a Q0.31 number x ∈ [-1, 1), in Q0.31 radians (|atan| ≤ π/4).

    Odd polynomial of degree 17 in Horner form on z = x² (Q0.31), coefficients and
    accumulator in Q1.30, every product rounded (:func:`q_mul`); exact odd symmetry
    (evaluated on |x|). Error ≤ ``ATAN_MAX_ERROR_LSB`` q31 LSB (1.4e-8 rad).
    """
    ax = -x_q31 if x_q31 < 0 else x_q31  # |INT32_MIN| = 2^31 = 1.0: still fine below
    z = (ax * ax + (1 << 30)) >> 31  # x² in Q0.31 (≤ 2^31, held in int64 in C)
    c = ATAN_COEFFS_Q30
    acc = c[8]
    for k in range(7, -1, -1):  # Horner: acc = c_k + acc · z
        acc = c[k] + ((acc * z + (1 << 30)) >> 31)
    y = (acc * ax + (1 << 29)) >> 30  # Q1.30 · Q0.31 → Q0.31
    return -y if x_q31 < 0 else y


# --------------------------------------------------------------------------------------
# Fixed point: parameters, result
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class AllocParamsQ:
    """Integer constants of :func:`allocate_q`, made by :func:`quantize_params`.

    Forces in Q8.23 [N], τr in Q(31-m).m [N·m] with m = ``moment_frac_bits``, τu and τw in
    Q(31-f).f [N] with f = ``force_frac_bits`` (the caller's formats, in and out).
    """

    force_frac_bits: int  # f of τu, τw (in and out)
    moment_frac_bits: int  # f of τr (in and out)
    fm: int  # Q8.23 [N] Fm
    hc: int  # Q8.23 [N] hc = Fm cos γmax
    fm4_sq: int  # Q17.46 [N²] 4 Fm² (int64)
    t_q30: int  # Q1.30 t = tan γmax
    t_q31: int  # Q0.31 t (≤ INT32_MAX)
    inv_2t: int  # Q8.23 1/(2t)
    inv_l: int  # Q8.23 [1/m] 1/l
    l_q31: int  # Q0.31 [m] l
    gamma_max: int  # Q9.22 [rad] γmax
    heave_over_surge: bool  # stage 3 order (see AllocParams)
    heave_slack: int  # Q8.23 [N] heave shortfall accepted before surge is given up
    reversal_hold_ticks: int  # [ticks] the lower branch held while heave is short


def quantize_params(
    params: AllocParams | None = None,
    force_frac_bits: int = FORCE_FRAC,
    moment_frac_bits: int = MOMENT_FRAC,
) -> AllocParamsQ:
    """Integer constants of the allocation for the caller's τ formats (HAL/config edge).

    ``force_frac_bits`` (τu, τw) and ``moment_frac_bits`` (τr) in 16..30: at least 16
    fraction bits keep the LSB below 1.6e-5 N, at most 30 keep ±2 N·m representable.
    """
    p = params if params is not None else AllocParams()
    for name, f in (("force_frac_bits", force_frac_bits), ("moment_frac_bits", moment_frac_bits)):
        if type(f) is not int or not 16 <= f <= 30:
            raise ParameterError(name, f, "an int in 16..30 (fraction bits of τ)")
    one = 1 << FORCE_FRAC_BITS
    fm = round(p.thrust_max_n * one)
    t = p.tan_limit
    return AllocParamsQ(
        force_frac_bits=force_frac_bits,
        moment_frac_bits=moment_frac_bits,
        fm=fm,
        hc=round(p.h_corner * one),
        fm4_sq=4 * fm * fm,
        t_q30=round(t * (1 << 30)),
        t_q31=min(round(t * (1 << 31)), INT32_MAX),
        inv_2t=round(one / (2.0 * t)),
        inv_l=round(one / p.lever_arm_m),
        l_q31=round(p.lever_arm_m * (1 << 31)),
        gamma_max=round(p.ankle_limit_rad * (1 << GAMMA_FRAC_BITS)),
        heave_over_surge=p.heave_over_surge,
        heave_slack=round(p.heave_slack_n * one),
        reversal_hold_ticks=p.reversal_hold_ticks,
    )


@dataclass(frozen=True, slots=True)
class AllocationQ:
    """Result of :func:`allocate_q`: integers in the formats named on each field."""

    F_q: tuple[int, int, int, int]  # Q8.23 [N] jet thrusts F1..F4
    gamma_q: tuple[int, int, int, int]  # Q9.22 [rad] ankle angles γ1..γ4
    tau_u_q: int  # achieved τu, Q(31-f).f [N], f = force_frac_bits
    tau_w_q: int  # achieved τw, Q(31-f).f [N]
    tau_r_q: int  # achieved τr, Q(31-m).m [N·m], m = moment_frac_bits
    sat_surge: bool
    sat_heave: bool
    sat_yaw: bool


# --------------------------------------------------------------------------------------
# Fixed point: the allocation
# --------------------------------------------------------------------------------------


def check_counter_block(counters: list[int], index: int, n: int) -> None:
    """Raise :class:`QFormatError` unless ``counters[index : index + n]`` all exist."""
    if type(index) is not int or index < 0 or index + n > len(counters):
        raise QFormatError("index", index, f"an int in 0..{len(counters) - n} ({n} counters)")


def _half_q(x: int) -> int:
    """x / 2 rounded half away from zero (so |half(x)| = half(|x|))."""
    return (x + 1) >> 1 if x >= 0 else -((1 - x) >> 1)


def _pair_cap_q(q: AllocParamsQ, a: int) -> int:
    """P(|a|) in Q8.23 (a = h_a - h_b in Q8.23), the twin of :func:`pair_heave_capacity`."""
    a = -a if a < 0 else a
    hc2 = q.hc << 1
    if a >= q.fm << 1:
        return 0
    if a >= hc2:
        n = q.fm4_sq - a * a  # Q17.46, > 0
        r = isqrt_u64(n)
        return r + 1 if n - r * r > r else r  # sqrt rounded to nearest, Q8.23
    return q_mul(q.t_q30, a if a > hc2 - a else hc2 - a, 30)


def _capacity_q(q: AllocParamsQ, s: int, mu: int) -> int:
    return _pair_cap_q(q, _half_q(mu - s)) + _pair_cap_q(q, _half_q(mu + s))


def _surge_for_heave_q(q: AllocParamsQ, s1: int, mu: int, v: int) -> tuple[int, int]:
    """Twin of :func:`_surge_for_heave` (≤ 9 breakpoints, one root)."""
    hc2, hc4 = q.hc << 1, q.hc << 2
    cands = (mu, mu + hc2, mu - hc2, mu + hc4, mu - hc4, hc2 - mu, hc4 - mu)
    bs = sorted({s1, 0} | {c for c in cands if 0 < c < s1}, reverse=True)  # C: ≤ 9, insertion
    hs = [_capacity_q(q, b, mu) for b in bs]
    hmax = max(hs)
    target = min(v, hmax) - q.heave_slack
    if hs[0] >= target:
        return s1, hs[0]
    if target >= hmax - Q_TIE_LSB:
        k = next(i for i in range(len(bs)) if hs[i] >= hmax - Q_TIE_LSB)
        return bs[k], hs[k]
    k = next(i for i in range(1, len(bs)) if hs[i] >= target - Q_TIE_LSB)
    lo, hi = bs[k], bs[k - 1]
    mid = (lo + hi) >> 1
    if abs(mu - mid) < hc4 and mu + mid < hc4:  # affine: interpolate, floor toward lo
        return lo + max(hs[k] - target, 0) * (hi - lo) // (hs[k] - hs[k - 1]), target
    for _ in range(Q_BISECT_STEPS):  # C: for (i = 0; i < 27 && hi - lo > 1; i++)
        if hi - lo <= 1:
            break
        mid = (lo + hi) >> 1
        if _capacity_q(q, mid, mu) >= target:
            lo = mid
        else:
            hi = mid
    return lo, target


def _pair_q(q: AllocParamsQ, a: int, vp: int) -> tuple[int, int, int, int, int]:
    """Twin of :func:`_pair`: (h_a, h_b, v_a, v_b, r) in Q8.23, r = tan γ in Q0.31."""
    aa = -a if a < 0 else a
    half = (aa + 1) >> 1
    if half >= q.hc:
        n = 0
    else:
        n = q_mul(-vp if vp < 0 else vp, q.inv_2t, FORCE_FRAC_BITS)
        n = min(n, q.hc - half)
    h_a = _half_q(a) + n
    h_b = h_a - a
    s = abs(h_a) + abs(h_b)
    r = 0 if s == 0 else q_div(vp, s, 31)
    r = min(max(r, -q.t_q31), q.t_q31)
    return h_a, h_b, q_mul(r, abs(h_a), 31), q_mul(r, abs(h_b), 31), r


def _jet_q(q: AllocParamsQ, h: int, r: int) -> tuple[int, int]:
    """(F in Q8.23, γ in Q9.22) of a jet with horizontal part h and tan of its tilt |r|."""
    if h == 0:
        return 0, 0
    rr = (r * r + (1 << 30)) >> 31  # r² in Q0.31
    n = ((1 << 31) + rr) << 29  # (1 + r²) in Q2.60, < 2^62
    sq = isqrt_u64(n)
    if n - sq * sq > sq:
        sq += 1  # sqrt(1 + r²) in Q1.30, rounded
    f = min(q_mul(abs(h), sq, 30), q.fm)  # rounding may pass Fm by an LSB
    g = min(rshift_round(atan_q31(r), 31 - GAMMA_FRAC_BITS), q.gamma_max)
    g = max(g, -q.gamma_max)
    return (f, g) if h > 0 else (-f, -g)  # γ = atan(v/h): v = r|h| flips with the sign of h


def allocate_q(
    q: AllocParamsQ,
    tau_u_q: int,
    tau_w_q: int,
    tau_r_q: int,
    *,
    counters: list[int] | None = None,
    index: int = 0,
) -> AllocationQ:
    """Fixed-point twin of :func:`allocate`: integers in, integers out, no float.

    One tick without memory (no reversal hold; C: ``tasr_allocate``). τu, τw in
    Q(31-f).f [N] (f = ``q.force_frac_bits``), τr in Q(31-m).m [N·m]
    (m = ``q.moment_frac_bits``), int32. Returns F in Q8.23 [N], γ in Q9.22 [rad], the
    achieved τ in the input formats and the saturation flags; each flag set increments
    ``counters[index + SAT_SURGE | SAT_HEAVE | SAT_YAW]`` (sticky, qmath convention) when
    ``counters`` is given. Never raises on data; a non-int32 operand or a counter block
    outside ``counters`` raises :class:`~firmware_py.errors.QFormatError` (a programming
    error).
    """
    return _allocate_q(q, tau_u_q, tau_w_q, tau_r_q, state=None, counters=counters, index=index)[0]


def allocate_step_q(
    q: AllocParamsQ,
    state: BranchState,
    tau_u_q: int,
    tau_w_q: int,
    tau_r_q: int,
    *,
    counters: list[int] | None = None,
    index: int = 0,
) -> tuple[BranchState, AllocationQ]:
    """Fixed-point twin of :func:`allocate_step`: the firmware's allocation, with the hold.

    Formats, flags and counters as :func:`allocate_q`; returns the next state and the
    allocation.
    """
    out, upper, contested = _allocate_q(
        q, tau_u_q, tau_w_q, tau_r_q, state=state, counters=counters, index=index
    )
    return next_branch(q.reversal_hold_ticks, state, upper, contested), out


def _allocate_q(
    q: AllocParamsQ,
    tau_u_q: int,
    tau_w_q: int,
    tau_r_q: int,
    *,
    state: BranchState | None,
    counters: list[int] | None,
    index: int,
) -> tuple[AllocationQ, bool, bool]:
    """The allocation, whether it ended on the upper branch, and whether the hold was asked."""
    if counters is not None:
        check_counter_block(counters, index, N_SAT_COUNTERS)
    ff = q.force_frac_bits
    mf = q.moment_frac_bits
    u_cmd = q_rescale(require_int32(tau_u_q, "tau_u_q"), ff, FORCE_FRAC_BITS)
    w_cmd = q_rescale(require_int32(tau_w_q, "tau_w_q"), ff, FORCE_FRAC_BITS)
    m_cmd = q_mul(require_int32(tau_r_q, "tau_r_q"), q.inv_l, mf)  # m = τr / l, Q8.23
    fm4 = q.fm << 2
    m = min(max(m_cmd, -fm4), fm4)  # stage 1: yaw
    s_max = fm4 - abs(m)
    u1 = min(max(u_cmd, -s_max), s_max)  # stage 2: horizontal budget
    v_cmd = q_neg(w_cmd)
    mu, s1 = abs(m), abs(u1)
    v_abs = abs(v_cmd)
    hc2 = q.hc << 1
    s_lower = max(0, hc2 - mu)  # the lower branch ends at |τu| = 2hc - |m|
    # surge asked beyond the lower branch with more heave than its end gives: a reversal
    cap1 = _capacity_q(q, s1, mu)
    if v_abs <= cap1 + Q_TIE_LSB:  # a rounding shortfall is a tie
        s, v_ok = s1, v_abs
    elif q.heave_over_surge:  # stage 3: heave before surge
        s, v_ok = _surge_for_heave_q(q, s1, mu, v_abs)
    else:  # stage 3, the alternative: surge kept, heave clamped to what is left
        s, v_ok = s1, cap1
    # the reversal hold: surge would go to the upper branch (two jets reverse) while heave
    # asks more than the lower branch's end gives
    h_lower = _capacity_q(q, s_lower, mu)
    contested = q.heave_over_surge and 0 < s_lower < s and v_abs > h_lower + Q_TIE_LSB
    if contested and _hold_applies(q.reversal_hold_ticks, state):
        if v_abs <= h_lower:
            s_low, v_low = s_lower, v_abs
        else:
            s_low, v_low = _surge_for_heave_q(q, s_lower, mu, v_abs)
        if v_low >= v_ok - Q_HOLD_TIE_LSB:  # held only where that costs no heave
            s, v_ok = s_low, v_low
    sat_heave = v_ok < v_abs
    u = s if u1 >= 0 else -s
    v = v_ok if v_cmd >= 0 else -v_ok
    a12 = _half_q(m - u)
    a34 = _half_q(m + u)
    cap12 = _pair_cap_q(q, a12)
    cap34 = _pair_cap_q(q, a34)
    cap = cap12 + cap34
    v12 = 0 if cap == 0 else q_div(v * cap12, cap, 0)
    h1, h2, v1, v2, r12 = _pair_q(q, a12, v12)
    h3, h4, v3, v4, r34 = _pair_q(q, a34, v - v12)
    f1, g1 = _jet_q(q, h1, r12)
    f2, g2 = _jet_q(q, h2, r12)
    f3, g3 = _jet_q(q, h3, r34)
    f4, g4 = _jet_q(q, h4, r34)
    u_a = -h1 + h2 + h3 - h4  # Eq. 2 from the jets' components, exact in Q8.23
    v_a = v1 + v2 + v3 + v4
    m_a = h1 - h2 + h3 - h4
    out = AllocationQ(
        F_q=(f1, f2, f3, f4),
        gamma_q=(g1, g2, g3, g4),
        tau_u_q=q_rescale(u_a, FORCE_FRAC_BITS, ff),
        tau_w_q=q_rescale(sat32(-v_a), FORCE_FRAC_BITS, ff),
        tau_r_q=q_mul(m_a, q.l_q31, FORCE_FRAC_BITS + 31 - mf),  # τr = l · m
        sat_surge=u != u_cmd,
        sat_heave=sat_heave,
        sat_yaw=m != m_cmd,
    )
    if counters is not None:
        if out.sat_surge:
            count_event(counters, index + SAT_SURGE)
        if out.sat_heave:
            count_event(counters, index + SAT_HEAVE)
        if out.sat_yaw:
            count_event(counters, index + SAT_YAW)
    return out, abs(u) + mu > hc2, contested
