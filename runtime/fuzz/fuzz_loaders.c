/* libFuzzer harness of libwinded's loaders and configuration entry points: the face-model
 * loader (flat binary), the mapping table, character creation from fuzzed options and rest
 * poses, and a few frames with fuzzed poses and times.  Build: cmake -DWINDED_FUZZ=ON with
 * clang; run: fuzz_loaders -max_total_time=600 (tests/test_runtime_safety.py runs it briefly). */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "winded.h"

static double take(const uint8_t **p, size_t *n)
{
    double d = 0;
    if (*n >= 8) { memcpy(&d, *p, 8); *p += 8; *n -= 8; }
    return d;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char err[WINDED_ERROR_LEN];
    winded_face_model *m = NULL;
    if (size && data[0] < 128) { /* half the inputs: the model loader on the raw bytes */
        if (winded_face_model_load(data + 1, size - 1, &m, err, sizeof err) == WINDED_OK) {
            double f[4] = {1, 2, 0.5, 3}, out[4];
            winded_face_model_predict(m, f, out);
            winded_face_model_destroy(m);
        }
        return 0;
    }
    const uint8_t *p = data + (size ? 1 : 0);
    size_t n = size ? size - 1 : 0;
    /* mapping table from the bytes */
    int src[8], tgt[8];
    double w[8];
    int ne = n ? 1 + p[0] % 8 : 1;
    for (int i = 0; i < ne; i++) { src[i] = n > 1 ? (int8_t)p[1] : 0; tgt[i] = n > 2 ? (int8_t)p[2] : 0; w[i] = take(&p, &n); }
    winded_mapping *map = NULL;
    if (winded_mapping_create(ne, src, tgt, w, 4, take(&p, &n), &map, err, sizeof err) == WINDED_OK) winded_mapping_destroy(map);
    /* a character from fuzzed options and a fuzzed rest pose of the 15 body bones */
    static const int ids[15] = {0, 1, 2, 3, 4, 5, 6, 8, 9, 10, 15, 16, 17, 21, 22};
    static const int ids2[17] = {0, 1, 2, 3, 4, 5, 6, 8, 9, 10, 15, 16, 17, 21, 22, 23, 24};
    winded_options o;
    winded_options_init(&o);
    double *fields[] = {&o.age_years, &o.height_m, &o.mass_kg, &o.training_level, &o.hr_rest_bpm, &o.hr_max_bpm,
                        &o.vo2max_ml_kg_min, &o.load_left_kg, &o.load_back_kg, &o.gap_s};
    for (size_t i = 0; i < sizeof fields / sizeof *fields && n >= 9; i++) {
        uint8_t use = *p++;
        n--;
        double v = take(&p, &n);
        if (use & 1) *fields[i] = v;
    }
    if (n) { o.sex = (int8_t)p[0]; o.heart_model = n > 1 ? (int8_t)p[1] % 3 : 0; o.height_given = n > 2 ? p[2] & 1 : 0; }
    double rest[17 * 3];
    for (int i = 0; i < 17 * 3; i++) rest[i] = (i % 3 == 1 ? 1.0 - 0.05 * i / 3 : 0.1 * (i % 5)) + (n >= 8 ? take(&p, &n) * 1e-3 : 0);
    winded_character *ch = NULL;
    int mode = n ? p[0] & 1 : 1;
    if (winded_character_create(&o, n && (p[0] & 2) ? 15 : 17, n && (p[0] & 2) ? ids : ids2, rest, mode, NULL, &ch,
                                err, sizeof err) == WINDED_OK) {
        winded_frame fr;
        double pos[17 * 3], rot[17 * 4];
        double t = 0;
        for (int k = 0; k < 8; k++) {
            for (int i = 0; i < 17 * 3; i++) pos[i] = rest[i] + (n >= 8 ? take(&p, &n) : 0.01 * k);
            for (int i = 0; i < 17 * 4; i++) rot[i] = i % 4 == 3 ? 1.0 : (n >= 8 ? take(&p, &n) : 0.0);
            t += n >= 8 ? take(&p, &n) : 1.0 / 60;
            if (mode) winded_character_push_world(ch, pos, k & 1 ? rot : NULL, t, -1, &fr);
            else winded_character_push_local(ch, pos, rot, NULL, NULL, t, -1, &fr);
            if (k == 5) winded_character_idle(ch, t + 1.0, &fr);
        }
        winded_character_destroy(ch);
    }
    return 0;
}
