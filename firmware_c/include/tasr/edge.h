/* The HAL edge: IEEE float32 values from the decoders -> the law's Q formats.
 *
 * The C twin of binding.edge_q / measurement_q / reference_q. MAVLink carries float32
 * fields and the CAN decoders scale to float32; each value becomes lroundf(v 2^f) (round
 * half away from zero), clamped to int32. A value outside the format, +-inf or NaN (which
 * becomes 0) counts at sat[TASR_SAT_INPUT]. Computed on the float's bit pattern with
 * integer operations only, so the edge needs no FPU either.
 */
#ifndef TASR_EDGE_H
#define TASR_EDGE_H

#include <stdint.h>

#include "tasr/control.h"

/* lroundf(value 2^f) clamped to int32, 0 <= f <= 31; *counter counts a clamp or a NaN. */
int32_t tasr_edge_q(float value, int f, uint32_t *counter);

/* Measurement in SI units (x, y, z [m], yaw [rad], u, r, w true velocities) -> Q. */
void tasr_edge_measurement(int64_t t_us, const float v[7], tasr_meas_q_t *m, uint32_t *sat);

/* Reference in SI units (x, y, z, theta, u, r, w, u_dot, r_dot, w_dot) -> Q. */
void tasr_edge_reference(int64_t t_us, const float v[10], tasr_ref_q_t *r, uint32_t *sat);

#endif /* TASR_EDGE_H */
