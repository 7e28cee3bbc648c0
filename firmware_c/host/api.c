/* Entry points of the native shared library beyond the firmware's own functions: the
 * inline primitives as real symbols (for the bit-exactness tests) and the sizes of the
 * structs the binding mirrors (checked when the library is loaded). */
#include <stddef.h>

#include "tasr/chain.h"
#include "tasr/edge.h"
#include "tasr/qmath.h"

#define API __attribute__((visibility("default")))

API int32_t tasr_api_ssat(int64_t x, int bits) { return q_ssat(x, bits); }
API int32_t tasr_api_sat32(int64_t x) { return q_sat32(x); }
API int32_t tasr_api_wrap32(int64_t x) { return q_wrap32(x); }
API int64_t tasr_api_rshift_round(int64_t x, int n) { return q_rshift_round(x, n); }
API int32_t tasr_api_q_mul(int32_t a, int32_t b, int s) { return q_mul(a, b, s); }
API int32_t tasr_api_q_dot2(int32_t a, int32_t b, int32_t c, int32_t d, int s)
{
    return q_dot2(a, b, c, d, s);
}
API int64_t tasr_api_q_mac(int64_t acc, int32_t a, int32_t b) { return q_mac(acc, a, b); }
API int32_t tasr_api_q_acc_round(int64_t acc, int s) { return q_acc_round(acc, s); }
API int32_t tasr_api_q_add(int32_t a, int32_t b) { return q_add(a, b); }
API int32_t tasr_api_q_sub(int32_t a, int32_t b) { return q_sub(a, b); }
API int32_t tasr_api_q_neg(int32_t a) { return q_neg(a); }
API int32_t tasr_api_q_abs(int32_t a) { return q_abs(a); }
API int32_t tasr_api_q_rescale(int32_t x, int from_bits, int to_bits)
{
    return q_rescale(x, from_bits, to_bits);
}
API int32_t tasr_api_sat_clamp(int64_t x, int32_t lo, int32_t hi, uint32_t *counter)
{
    return q_sat_clamp(x, lo, hi, counter);
}
API int32_t tasr_api_arm_mult_q31(int32_t a, int32_t b)
{
    q31_t out;
    arm_mult_q31(&a, &b, &out, 1);
    return out;
}

API size_t tasr_sizeof_law_params(void) { return sizeof(tasr_law_params_t); }
API size_t tasr_sizeof_control_state(void) { return sizeof(tasr_control_state_t); }
API size_t tasr_sizeof_control_out(void) { return sizeof(tasr_control_out_t); }
API size_t tasr_sizeof_meas(void) { return sizeof(tasr_meas_q_t); }
API size_t tasr_sizeof_ref(void) { return sizeof(tasr_ref_q_t); }
API size_t tasr_sizeof_alloc_params(void) { return sizeof(tasr_alloc_params_t); }
API size_t tasr_sizeof_allocation(void) { return sizeof(tasr_allocation_t); }
API size_t tasr_sizeof_branch_state(void) { return sizeof(tasr_branch_state_t); }
API size_t tasr_sizeof_pwm_params(void) { return sizeof(tasr_pwm_params_t); }
API size_t tasr_sizeof_chain_params(void) { return sizeof(tasr_chain_params_t); }
API size_t tasr_sizeof_chain_state(void) { return sizeof(tasr_chain_state_t); }
API int tasr_n_sat(void) { return TASR_N_SAT; }
