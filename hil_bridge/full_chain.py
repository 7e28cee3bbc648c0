"""The full actuator chain under heavy disturbance: demand against capacity, and the
controlled experiments of ``tasr-fil reproduce`` (its full-chain section, docs/actuators.md §8).

A full-chain run's control law is a :class:`~firmware_py.stm32.chain.FixedControlChain`
recording one :class:`~firmware_py.stm32.chain.CapacitySample` per tick; with the run's time
series this gives, per axis, the bounded command, the τ the allocation achieved, the most
the allocation can give there (its capacity) and the force that tracking the reference
takes against the true lumped disturbance, −f(v_ref)/b: the time series' f (``f_u``,
``f_w``, ``f_r``) moved from the vehicle's velocity v to the reference's v_ref with the
nominal damping, b the nominal input gain (the reference's acceleration, zero on the
spiral and on the raster's legs, is left out). Where that force is beyond the capacity, no
control law can track: physics; where the achieved τ falls short of a command inside the
capacity, or capacity is lost to the chain's own switching, the chain is at fault.

Every mode writes summary.json's ``allocation`` section with :func:`allocation_section`
and the per-tick demand (``fig_demand_capacity.png``) with :func:`capacity_rows` and
:func:`demand_from_rows`, from the laws a :class:`LawLog` saw the firmware start.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from firmware_py.reference.params import NominalModel
from firmware_py.stm32.allocation import AllocParams, heave_capacity
from firmware_py.stm32.chain import CapacitySample, FixedControlChain, LesoInput
from firmware_py.tick import TickFirmware
from hil_bridge import assembly
from hil_bridge.config import Config
from hil_bridge.errors import BridgeError
from hil_bridge.summary import RunResult
from hil_bridge.timeseries import FloatArray, TimeSeries

if TYPE_CHECKING:
    from firmware_py.stm32.app import FirmwareApp

# The allocation before the reversal hold: one tick without memory, and heave allowed to
# fall 0.05 N short before surge is given up (the "before" rows).
MEMORYLESS_ALLOCATION = AllocParams(heave_slack_n=0.05, reversal_hold_ticks=0)
NO_HOLD_ALLOCATION = AllocParams(reversal_hold_ticks=0)  # the strict order, memoryless
SURGE_FIRST_ALLOCATION = AllocParams(heave_over_surge=False)
CHANNELS = ("u", "w", "r")
BEFORE = "memoryless, ε = 0.05 N (before)"  # the variant names in the report
AS_BUILT = "reversal hold (as built)"


def chain_law(
    alloc: AllocParams | None = None, leso_input: LesoInput = LesoInput.ACHIEVED
) -> Callable[[Config], TickFirmware]:
    """A factory of full chains that record demand against capacity (``alloc``: default)."""

    def make(cfg: Config) -> TickFirmware:
        return FixedControlChain(
            assembly.make_controller_params(cfg), alloc,
            record_capacity=True, leso_input=leso_input,
        )  # fmt: skip

    return make


def demand_series(result: RunResult, chain: FixedControlChain) -> dict[str, FloatArray]:
    """Per tick [N, N·m]: ``t_s``; for c in u, w, r ``tau_c`` (bounded command),
    ``tau_c_alloc`` (achieved by the allocation), ``cap_c`` (capacity) and ``dist_c``
    (−f_c(v_ref)/b_c, the force tracking the reference takes against the disturbance), of
    an in-process run whose law was ``chain`` (one sample per tick)."""
    trace = chain.capacity_trace
    if trace is None:
        raise BridgeError("the chain was built without record_capacity=True")
    n = min(result.series.rows, len(trace))
    return demand_from_rows(result.series, result.scenario, _sample_rows(trace[:n]))


# --- every mode: the laws the firmware ran, their allocation section, the per-tick demand ---

# The columns of :func:`capacity_rows`: bounded command, achieved τ, capacity [N, N, N·m].
CAPACITY_COLUMNS = tuple(f"{k}_{c}" for k in ("tau", "alloc", "cap") for c in CHANNELS)


@dataclass
class LawLog:
    """The control laws a firmware app started, in order (it starts a fresh one each time it
    enters TRACKING); every full chain among them records its demand against capacity."""

    laws: list[TickFirmware] = field(default_factory=list)

    def watch(self, app: FirmwareApp) -> None:
        """Log every law ``app`` starts from now on (call again for an app that replaces it)."""
        make = app.control_factory

        def started() -> TickFirmware:
            law = make()
            record_demand(law)
            self.laws.append(law)
            return law

        app.control_factory = started


def record_demand(law: TickFirmware) -> None:
    """Make a full chain that does not yet keep one keep its per-tick capacity samples
    (telemetry at the edge: the control path never reads them)."""
    if isinstance(law, FixedControlChain) and law.capacity_trace is None:
        law.capacity_trace = []


def _chains(laws: Iterable[object]) -> list[FixedControlChain]:
    return [law for law in laws if isinstance(law, FixedControlChain)]


# How the per-axis entries of ``demand_vs_capacity`` combine over successive laws.
_AXIS_MAX = frozenset({"peak_command", "peak_bounded", "peak_achieved", "shortfall_max"})
_AXIS_MIN = frozenset({"capacity_min"})
_AXIS_MEAN = frozenset({"capacity_mean", "over_capacity_fraction", "shortfall_mean"})


def allocation_section(laws: Sequence[object], ticks: int) -> dict[str, Any] | None:
    """summary.json's ``allocation`` section over every law the firmware ran (in every mode).

    None without a full chain. One law (the in-process mode, a run without a restart):
    its :meth:`~firmware_py.stm32.chain.FixedControlChain.allocation_report` over ``ticks``,
    the run's ticks. Several (the firmware re-entered TRACKING): counters summed, peaks and
    minima over all, means and fractions weighted by the ticks each law ran, and
    ``fraction_reduced`` over ``ticks``.
    """
    chains = _chains(laws)
    reports: list[dict[str, Any]] = [c.allocation_report(ticks) for c in chains]
    if len(chains) <= 1:
        return reports[0] if reports else None
    weights = []
    for c in chains:
        if c.capacity_trace is None:
            raise BridgeError("merging the laws' allocation needs record_capacity=True")
        weights.append(len(c.capacity_trace))
    ran = [(r, n) for r, n in zip(reports, weights, strict=True) if n > 0] or [(reports[0], 1)]
    out: dict[str, Any] = {}
    for key, value in reports[0].items():
        if key == "demand_vs_capacity":
            out[key] = {ch: _merge_axis([(r[key][ch], n) for r, n in ran]) for ch in value}
        elif key != "fraction_reduced":
            out[key] = sum(int(r[key]) for r in reports)
        else:
            out[key] = None  # below, once ticks_reduced is summed
    out["fraction_reduced"] = out["ticks_reduced"] / ticks if ticks else 0.0
    return out


def _merge_axis(parts: Sequence[tuple[dict[str, float], int]]) -> dict[str, float]:
    total = sum(n for _, n in parts)
    out: dict[str, float] = {}
    for key in parts[0][0]:
        values = [p[key] for p, _ in parts]
        if key in _AXIS_MAX:
            out[key] = max(values)
        elif key in _AXIS_MIN:
            out[key] = min(values)
        elif key in _AXIS_MEAN:
            out[key] = sum(p[key] * n for p, n in parts) / total
        else:
            raise BridgeError(f"no rule to merge the allocation's per-axis entry {key!r}")
    return out


def _sample_rows(samples: Sequence[CapacitySample]) -> FloatArray:
    """One row of :data:`CAPACITY_COLUMNS` per sample."""
    rows = np.empty((len(samples), len(CAPACITY_COLUMNS)))
    for i, name in enumerate(("tau_u", "tau_w", "tau_r")):
        rows[:, i] = [getattr(s.bounded, name) for s in samples]
        rows[:, 3 + i] = [getattr(s.achieved, name) for s in samples]
        rows[:, 6 + i] = [getattr(s.capacity, name) for s in samples]
    return rows


def capacity_rows(laws: Sequence[object], ran: Sequence[bool]) -> FloatArray | None:
    """Per run tick, :data:`CAPACITY_COLUMNS` [N, N, N·m]; NaN where no law ran.

    ``ran[k]``: the firmware's law ran at tick k (a control result). The laws' samples,
    in the order the laws started, are those ticks in order. None without a full chain.
    """
    chains = _chains(laws)
    if not chains:
        return None
    samples: list[CapacitySample] = []
    for c in chains:
        if c.capacity_trace is None:
            raise BridgeError("the chain was built without record_capacity=True")
        samples.extend(c.capacity_trace)
    ticks = np.flatnonzero(np.asarray(ran, dtype=bool))
    if ticks.size != len(samples):
        raise BridgeError(
            f"{len(samples)} capacity samples for {ticks.size} ticks the law ran: "
            "a law ran outside the log"
        )
    out = np.full((len(ran), len(CAPACITY_COLUMNS)), np.nan)
    if samples:
        out[ticks] = _sample_rows(samples)
    return out


def demand_from_rows(ts: TimeSeries, cfg: Config, rows: FloatArray) -> dict[str, FloatArray]:
    """:func:`demand_series`'s columns from a run's time series and its
    :func:`capacity_rows` (NaN where the law did not run), over their common ticks."""
    n = min(ts.rows, rows.shape[0])
    nominal: NominalModel = assembly.make_controller_params(cfg).model
    model = {  # input gain, linear and quadratic damping (SPEC §1), velocity columns
        "u": (nominal.a3, nominal.a1, nominal.a2, "u", "u_ref"),
        "w": (nominal.c3, nominal.c1, nominal.c2, "w", "w_ref"),
        "r": (nominal.b3, nominal.b1, nominal.b2, "r", "r_ref"),
    }
    out: dict[str, FloatArray] = {"t_s": ts.col("t_s")[:n].copy()}
    for i, c in enumerate(CHANNELS):
        out[f"tau_{c}"] = rows[:n, i].copy()
        out[f"tau_{c}_alloc"] = rows[:n, 3 + i].copy()
        out[f"cap_{c}"] = rows[:n, 6 + i].copy()
        b, lin, quad, vel, vel_ref = model[c]
        v, v_ref = ts.col(vel)[:n], ts.col(vel_ref)[:n]
        damping = lin * (v_ref - v) + quad * (v_ref * np.abs(v_ref) - v * np.abs(v))
        out[f"dist_{c}"] = -(ts.col(f"f_{c}")[:n] + damping) / b
    return out


def disturbance_against_capacity(
    d: dict[str, FloatArray], settle_s: float, alloc: AllocParams | None = None
) -> dict[str, Any]:
    """Is the disturbance within what the jets give? Settled ticks (t ≥ ``settle_s``) [N].

    Per axis u, w: the peak of |−f(v_ref)/b|, the capacity at that tick, the fraction of
    ticks where it exceeds the capacity. ``at_heave_peak``: at the heave force's peak, the
    heave and surge forces, the allocation's heave capacity and the heave the jets could
    give together with that surge force (H of SPEC §1's geometry). ``joint_beyond_fraction``:
    ticks where the surge and heave forces together are beyond the jets, so that one of the
    two must be given up; ``heave_alone_fraction``: of those, the ticks where heave alone
    would fit (heave first can hold depth by giving up surge).
    """
    p = alloc if alloc is not None else AllocParams()
    mask = d["t_s"] >= settle_s - 1e-9
    t = d["t_s"][mask]
    du, dw, tr = (d[k][mask] for k in ("dist_u", "dist_w", "tau_r"))
    out: dict[str, Any] = {}
    if not t.size:
        return out
    for c, dist in (("u", np.abs(du)), ("w", np.abs(dw))):
        cap = d[f"cap_{c}"][mask]
        k = int(np.argmax(dist))
        out[c] = {
            "peak_n": float(dist[k]),
            "capacity_at_peak_n": float(cap[k]),
            "t_peak_s": float(t[k]),
            "beyond_capacity_fraction": float(np.mean(dist > cap)),
        }
    k = int(np.argmax(np.abs(dw)))
    out["at_heave_peak"] = {
        "t_s": float(t[k]),
        "heave_n": float(abs(dw[k])),
        "surge_n": float(abs(du[k])),
        "heave_capacity_n": float(d["cap_w"][mask][k]),
        "heave_capacity_with_surge_n": heave_capacity(float(du[k]), float(tr[k]), p) or 0.0,
    }
    joint = np.array(
        [abs(w) > (heave_capacity(u, r, p) or 0.0) for u, w, r in zip(du, dw, tr, strict=True)]
    )
    alone = np.array(
        [abs(w) <= (heave_capacity(0.0, r, p) or 0.0) for w, r in zip(dw, tr, strict=True)]
    )
    out["joint_beyond_fraction"] = float(np.mean(joint))
    out["heave_alone_fraction"] = float(np.mean(alone[joint])) if joint.any() else 0.0
    return out


@dataclass(frozen=True, slots=True)
class Entry:
    """One full-chain run of the section: its label, what was varied, its result."""

    label: str
    variant: str  # e.g. "reversal hold (as built)", "memoryless, ε = 0.05 N"
    result: RunResult


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def comparison_table(entries: Sequence[Entry]) -> list[str]:
    """The full-chain runs side by side: tracking, branch changes, demand against capacity."""
    lines = [
        "| run | allocation | e_z settled [m] | e_x settled [m] | branch changes | "
        "heave over capacity | heave short, mean [N] | surge over capacity | "
        "surge short, mean [N] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for e in entries:
        s = e.result.summary
        a = s.allocation or {}
        dvc = a.get("demand_vs_capacity", {})
        w, u = dvc.get("w", {}), dvc.get("u", {})
        lines.append(
            f"| {e.label} | {e.variant} | {s.rms_settled['z']:.4f} | {s.rms_settled['x']:.4f} "
            f"| {a.get('branch_changes', '—')} | {_pct(w.get('over_capacity_fraction', 0.0))} "
            f"| {w.get('shortfall_mean', 0.0):.3f} | {_pct(u.get('over_capacity_fraction', 0.0))} "
            f"| {u.get('shortfall_mean', 0.0):.3f} |"
        )
    return lines


def explanation(dist: dict[str, Any], before: RunResult, after: RunResult) -> list[str]:
    """The paragraph that says what is physics and what was a defect, with the numbers."""
    pk = dist["at_heave_peak"]
    short = pk["heave_n"] - pk["heave_capacity_n"]
    fit = (
        f"{1000 * short:.0f} mN more than the jets give with no surge at all"
        if short > 0
        else f"within {1000 * -short:.0f} mN of what the jets give with no surge at all"
    )
    zb, za = before.summary.rms_settled["z"], after.summary.rms_settled["z"]
    xb, xa = before.summary.rms_settled["x"], after.summary.rms_settled["x"]
    ab, aa = before.summary.allocation or {}, after.summary.allocation or {}
    return [
        f"Physics. At the disturbance's peak (t = {pk['t_s']:.1f} s) tracking the reference "
        f"takes {pk['heave_n']:.3f} N of heave, {fit} ({pk['heave_capacity_n']:.3f} N, the "
        f"yaw command's share taken), and {pk['surge_n']:.2f} N of surge; with that surge the "
        f"jets give at most {pk['heave_capacity_with_surge_n']:.3f} N of heave. Surge and "
        f"heave together are beyond the four jets in {_pct(dist['joint_beyond_fraction'])} "
        f"of the settled ticks, heave alone fits in {_pct(dist['heave_alone_fraction'])} of "
        "those: there surge must be given up, whatever the control law. That is the paper's "
        "'limited thrust capability'; with heave first it costs along-track error "
        f"(settled e_x {xa:.3f} m), not depth.",
        "",
        "Defect (fixed). The capacity has two branches (|τu| + |m| below or above 2hc = "
        "1.645 N); a memoryless allocation giving heave first jumped between them whenever "
        "the surge command crossed the upper branch's reach, reversing two jets (ESC through "
        "zero, ankles through 60°) every tick or two, with the jets' heave collapsing in "
        "each reversal while the LESO was told the static B(γ)F; its 0.05 N slack kept heave "
        f"short on top. {ab.get('branch_changes', 0)} branch changes; with no heave reserve "
        f"at the peak the depth error grew to a settled RMS of {zb:.3f} m (e_x {xb:.3f} m). "
        "The reversal hold keeps the lower branch while heave is tight, for at most 1 s at "
        "a time so that a sustained surge demand still gets the upper branch, and the slack "
        f"is 0: {aa.get('branch_changes', 0)} branch changes, settled heave RMS {za:.3f} m. "
        "What remains is the once-a-second visit to the upper branch that surge is allowed.",
    ]
