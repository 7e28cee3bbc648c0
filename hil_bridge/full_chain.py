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
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from firmware_py.reference.params import NominalModel
from firmware_py.stm32.allocation import AllocParams, heave_capacity
from firmware_py.stm32.chain import FixedControlChain, LesoInput
from firmware_py.tick import TickFirmware
from hil_bridge import assembly
from hil_bridge.config import Config
from hil_bridge.errors import BridgeError
from hil_bridge.summary import RunResult
from hil_bridge.timeseries import FloatArray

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
    (−f_c(v_ref)/b_c, the force tracking the reference takes against the disturbance)."""
    trace = chain.capacity_trace
    if trace is None:
        raise BridgeError("the chain was built without record_capacity=True")
    ts = result.series
    n = min(ts.rows, len(trace))
    nominal: NominalModel = assembly.make_controller_params(result.scenario).model
    model = {  # input gain, linear and quadratic damping (SPEC §1), velocity columns
        "u": (nominal.a3, nominal.a1, nominal.a2, "u", "u_ref"),
        "w": (nominal.c3, nominal.c1, nominal.c2, "w", "w_ref"),
        "r": (nominal.b3, nominal.b1, nominal.b2, "r", "r_ref"),
    }
    names = {"u": "tau_u", "w": "tau_w", "r": "tau_r"}
    out: dict[str, FloatArray] = {"t_s": ts.col("t_s")[:n].copy()}
    for c in CHANNELS:
        name = names[c]
        out[f"tau_{c}"] = np.array([getattr(s.bounded, name) for s in trace[:n]])
        out[f"tau_{c}_alloc"] = np.array([getattr(s.achieved, name) for s in trace[:n]])
        out[f"cap_{c}"] = np.array([getattr(s.capacity, name) for s in trace[:n]])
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
