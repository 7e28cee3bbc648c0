"""The full fixed-point STM32 control chain: control law → thrust allocation → PWM.

Per tick, all in integers: the control law of :mod:`firmware_py.stm32.control_q` gives the
saturated τ; :func:`~firmware_py.stm32.allocation.allocate_q` turns it into four jet thrusts
and four ankle angles (priority yaw, then heave, then surge when τ cannot be achieved) and
returns the ACHIEVED τ = B(γ)F, which is what the LESO is updated with (SPEC §7: the τ
actually applied); :func:`~firmware_py.stm32.pwm.pwm_frame` maps F and γ to the 18 timer
compare values. Only the inputs (sensor values, the reference) and the recorded outputs are
converted at the edge, as in :class:`~firmware_py.stm32.binding.FixedControlLaw`.
"""

from __future__ import annotations

from firmware_py.reference.params import ControllerParams
from firmware_py.stm32.allocation import (
    N_SAT_COUNTERS,
    AllocParams,
    allocate_q,
    quantize_params,
)
from firmware_py.stm32.binding import FixedControlLaw
from firmware_py.stm32.control_q import ControlOutputQ
from firmware_py.stm32.pwm import N_PWM_COUNTERS, PwmMode, PwmParams, failsafe_frame, pwm_frame

ALLOC_COUNTERS = 0  # index of the allocation counters (surge, heave, yaw) in ``counters``
PWM_COUNTERS = N_SAT_COUNTERS  # index of the PWM counters (ESC, ankle, servo)


class FixedControlChain(FixedControlLaw):
    """Control law, allocation and PWM of the STM32, with the achieved τ fed to the LESO."""

    def __init__(
        self,
        params: ControllerParams | None = None,
        alloc: AllocParams | None = None,
        pwm: PwmParams | None = None,
        *,
        trace: bool = False,
    ) -> None:
        super().__init__(params, trace=trace)
        self.alloc_q = quantize_params(alloc)
        self.pwm_params = pwm if pwm is not None else PwmParams()
        # sticky counters: allocation (surge, heave, yaw reduced), PWM (ESC, ankle, servo)
        self.counters = [0] * (N_SAT_COUNTERS + N_PWM_COUNTERS)
        self.allocation_saturated_ticks = 0

    def actuate(self, out: ControlOutputQ) -> tuple[tuple[int, int, int], tuple[int, ...] | None]:
        """Allocate the saturated τ to jets and ankles; the achieved τ and the 18 pulses."""
        before = sum(self.counters[:N_SAT_COUNTERS])
        alloc = allocate_q(
            self.alloc_q, out.tau_u, out.tau_w, out.tau_r,
            counters=self.counters, index=ALLOC_COUNTERS,
        )  # fmt: skip
        if sum(self.counters[:N_SAT_COUNTERS]) != before:
            self.allocation_saturated_ticks += 1
        pulses = pwm_frame(
            alloc.F_q, alloc.gamma_q, PwmMode.RUN, self.pwm_params,
            counters=self.counters, index=PWM_COUNTERS,
        )  # fmt: skip
        return (alloc.tau_u_q, alloc.tau_w_q, alloc.tau_r_q), tuple(pulses)

    def allocation_report(self, ticks: int) -> dict[str, object]:
        """How often the allocation could not achieve the command (for summary.json)."""
        c = self.counters
        return {
            "ticks_reduced": self.allocation_saturated_ticks,
            "fraction_reduced": self.allocation_saturated_ticks / ticks if ticks else 0.0,
            "surge_reduced": c[ALLOC_COUNTERS],
            "heave_reduced": c[ALLOC_COUNTERS + 1],
            "yaw_reduced": c[ALLOC_COUNTERS + 2],
            "pwm_esc_clamped": c[PWM_COUNTERS],
            "pwm_ankle_clamped": c[PWM_COUNTERS + 1],
            "pwm_servo_clamped": c[PWM_COUNTERS + 2],
        }

    def failsafe_pulses(self) -> tuple[int, ...]:
        """The outputs when the control law is not running."""
        return failsafe_frame(self.pwm_params)
