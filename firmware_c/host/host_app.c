/* The native library's entry points of the firmware app (firmware_py/stm32/c_app.py binds
 * them): struct sizes, the app's counters and last report, and the receivers' listeners
 * (python-can's Listener idea: called with every accepted frame, for the recording). */
#include <stddef.h>
#include <string.h>

#include "tasr/app.h"

#define API __attribute__((visibility("default")))

API size_t tasr_sizeof_app(void) { return sizeof(tasr_app_t); }
API size_t tasr_sizeof_app_config(void) { return sizeof(tasr_app_config_t); }
API size_t tasr_sizeof_app_report(void) { return sizeof(tasr_app_report_t); }
API size_t tasr_sizeof_app_counters(void) { return sizeof(tasr_app_counters_t); }
API size_t tasr_sizeof_hal(void) { return sizeof(tasr_hal_t); }
API size_t tasr_sizeof_can_frame(void) { return sizeof(tasr_can_frame_t); }
API size_t tasr_sizeof_health_params(void) { return sizeof(tasr_health_params_t); }

/* the names of the checks and subjects, in enum order (the binding compares them with
 * health.CHECKS and health.SUBJECTS) */
API const char *tasr_check_name(int i) { return i >= 0 && i < TASR_N_CHECKS ? tasr_check_names[i] : 0; }
API const char *tasr_subject_name(int i)
{
    return i >= 0 && i < TASR_N_SUBJECTS ? tasr_subject_names[i] : 0;
}
API int tasr_n_checks(void) { return TASR_N_CHECKS; }
API int tasr_n_subjects(void) { return TASR_N_SUBJECTS; }

API int tasr_host_app_init(tasr_app_t *app, const tasr_app_config_t *cfg, const tasr_hal_t *hal)
{
    return tasr_app_init(app, cfg, hal);
}

API void tasr_host_app_tick(tasr_app_t *app, const tasr_hal_t *hal) { tasr_app_tick(app, hal); }

API int tasr_host_app_detect(tasr_app_t *app, const tasr_hal_t *hal, int check, int subject)
{
    return tasr_app_detect(app, hal, check, subject);
}

API void tasr_host_app_store_signing_time(tasr_app_t *app, const tasr_hal_t *hal)
{
    tasr_app_store_signing_time(app, hal);
}

API void tasr_host_app_start_rtc(tasr_app_t *app, int64_t rtc_at_zero, int64_t boot_us)
{
    tasr_app_start_rtc(app, rtc_at_zero, boot_us);
}

API const tasr_app_report_t *tasr_host_app_report(const tasr_app_t *app) { return &app->report; }

API void tasr_host_app_counters(const tasr_app_t *app, tasr_app_counters_t *out)
{
    *out = app->counters;
}

API int tasr_host_app_state(const tasr_app_t *app) { return app->state; }

API void tasr_host_app_mav_counters(const tasr_app_t *app, uint32_t out[TASR_MAV_N_COUNTERS])
{
    memcpy(out, app->rx.counters, sizeof app->rx.counters);
}

/* the CAN receiver's counters of accepted id index, and the unknown / filtered ones */
API void tasr_host_app_can_counters(const tasr_app_t *app, int index,
                                    uint32_t out[TASR_CAN_N_COUNTERS])
{
    memcpy(out, app->can_rx.ids[index].counters, sizeof app->can_rx.ids[index].counters);
}

API void tasr_host_app_can_other(const tasr_app_t *app, uint32_t out[2])
{
    out[0] = app->can_rx.unknown_id;
    out[1] = app->can_rx.filtered;
}

/* the encoder's saturation counts per message and the order each first saturated */
API int tasr_host_app_tx_saturated(const tasr_app_t *app, uint32_t counts[TASR_MAV_N_TX],
                                   int32_t order[TASR_MAV_N_TX])
{
    memcpy(counts, app->tx.saturated, sizeof app->tx.saturated);
    memcpy(order, app->tx.saturated_order, sizeof app->tx.saturated_order);
    return app->tx.n_saturated_kinds;
}

/* the law's state (the chain's: law, hold, counters) */
API const tasr_chain_state_t *tasr_host_app_law(const tasr_app_t *app) { return &app->law; }
API int tasr_host_app_law_running(const tasr_app_t *app) { return app->control; }

/* the detection recorded last (by a tasr_host_app_detect that returned 1) */
API void tasr_host_app_last_detection(const tasr_app_t *app, tasr_detection_t *out)
{
    if (app->n_tick_detections > 0) {
        *out = app->tick_detections[app->n_tick_detections - 1];
    }
}

API void tasr_host_app_listen(tasr_app_t *app, tasr_mav_frame_fn on_mavlink,
                              tasr_can_frame_fn on_can, void *ctx)
{
    app->rx.on_frame = on_mavlink;
    app->can_rx.on_frame = on_can;
    /* the listeners' context: the drop listeners keep the app as theirs */
    (void)ctx;
}
