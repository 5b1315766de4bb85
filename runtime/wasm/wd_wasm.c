/* The WebAssembly build's few additions to libwinded (not algorithms): memory for the
 * JavaScript side (malloc/free of wasi-libc) and the byte layout of the structs it reads and
 * writes, so winded-runtime.mjs never hard-codes an offset the compiler chose. */
#include <stddef.h>
#include <stdlib.h>

#include "winded.h"

#define WDW_EXPORT(name) __attribute__((export_name(#name)))

WDW_EXPORT(wdw_malloc) void *wdw_malloc(size_t n) { return malloc(n); }
WDW_EXPORT(wdw_free) void wdw_free(void *p) { free(p); }

/* sizes and offsets, in the order winded-runtime.mjs reads them (LAYOUT_FIELDS there) */
static const int LAYOUT[] = {
    (int)sizeof(winded_options),
    (int)offsetof(winded_options, age_years), (int)offsetof(winded_options, sex),
    (int)offsetof(winded_options, height_m), (int)offsetof(winded_options, height_given),
    (int)offsetof(winded_options, mass_kg), (int)offsetof(winded_options, training_level),
    (int)offsetof(winded_options, hr_rest_bpm), (int)offsetof(winded_options, hr_max_bpm),
    (int)offsetof(winded_options, vo2max_ml_kg_min), (int)offsetof(winded_options, expressiveness),
    (int)offsetof(winded_options, load_left_kg), (int)offsetof(winded_options, load_right_kg),
    (int)offsetof(winded_options, load_back_kg), (int)offsetof(winded_options, heart_model),
    (int)offsetof(winded_options, seed), (int)offsetof(winded_options, gap_s),
    (int)sizeof(winded_frame),
    (int)offsetof(winded_frame, t_s), (int)offsetof(winded_frame, components), (int)offsetof(winded_frame, arkit),
    (int)offsetof(winded_frame, breath_puff), (int)offsetof(winded_frame, gulp),
    (int)offsetof(winded_frame, breath_cycle), (int)offsetof(winded_frame, nhr), (int)offsetof(winded_frame, hr_bpm),
    (int)offsetof(winded_frame, vo2_ml_kg_min), (int)offsetof(winded_frame, respiration_rate_bpm),
    (int)offsetof(winded_frame, fatigue), (int)offsetof(winded_frame, epoc_ml_kg),
    (int)offsetof(winded_frame, energy_kcal), (int)offsetof(winded_frame, power_w_per_kg),
    (int)offsetof(winded_frame, power_w), (int)offsetof(winded_frame, work_j), (int)offsetof(winded_frame, at_rest),
    (int)offsetof(winded_frame, fired),
    (int)sizeof(winded_info),
    (int)offsetof(winded_info, n_bones), (int)offsetof(winded_info, n_segments),
    (int)offsetof(winded_info, stature_estimate_m), (int)offsetof(winded_info, scale),
    (int)offsetof(winded_info, body_mass_kg), (int)offsetof(winded_info, displaced_mass_kg),
    (int)offsetof(winded_info, frames), (int)offsetof(winded_info, gaps), (int)offsetof(winded_info, rejected_frames),
    (int)offsetof(winded_info, in_gap), (int)offsetof(winded_info, t_last_s), (int)offsetof(winded_info, bytes),
};

WDW_EXPORT(wdw_layout) const int *wdw_layout(void) { return LAYOUT; }
WDW_EXPORT(wdw_layout_count) int wdw_layout_count(void) { return (int)(sizeof LAYOUT / sizeof LAYOUT[0]); }

/* 1 in the SIMD128 module (-msimd128), 0 in the other: the module says which one was loaded */
WDW_EXPORT(wdw_simd) int wdw_simd(void)
{
#if defined(__wasm_simd128__)
    return 1;
#else
    return 0;
#endif
}
