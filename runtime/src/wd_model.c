/* Loaders of the learned face model (flat binary, written by winded.native.write_face_model)
 * and of custom mapping tables.  Both validate every size before reading (fuzzed:
 * runtime/fuzz/fuzz_loaders.c). */
#include <stdlib.h>
#include <string.h>

#include "wd_internal.h"

#define MODEL_MAGIC "WDFACE\0\0"
#define MODEL_VERSION 1u
#define MODEL_HEADER 88u   /* magic 8, version, n_features, n_components, reserved (4 x u32), mean 4, scale 4 */
#define COMP_HEADER 24u    /* n_sv u32, reserved u32, gamma, intercept */
#define MAX_SV 10000000u

static uint32_t rd_u32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static double rd_f64(const unsigned char *p)
{
    uint64_t u = 0;
    for (int i = 7; i >= 0; i--) u = u << 8 | p[i];
    double d;
    memcpy(&d, &u, sizeof d);
    return d;
}

int winded_face_model_load(const void *data, size_t size, winded_face_model **out, char *err, size_t err_len)
{
    if (!out) return wd_set_error(err, err_len, "out must not be NULL"), WINDED_ERR_ARGUMENT;
    *out = NULL;
    if (!data) return wd_set_error(err, err_len, "data must not be NULL"), WINDED_ERR_ARGUMENT;
    const unsigned char *p = data;
    if (size < MODEL_HEADER) return wd_set_error(err, err_len, "face model: %zu bytes, shorter than the %u-byte header", size, MODEL_HEADER), WINDED_ERR_FORMAT;
    if (memcmp(p, MODEL_MAGIC, 8) != 0) return wd_set_error(err, err_len, "face model: bad magic (expected \"WDFACE\": a file written by winded.native.write_face_model)"), WINDED_ERR_FORMAT;
    uint32_t version = rd_u32(p + 8), nf = rd_u32(p + 12), nc = rd_u32(p + 16);
    if (version != MODEL_VERSION) return wd_set_error(err, err_len, "face model: format version %u, expected %u", version, MODEL_VERSION), WINDED_ERR_FORMAT;
    if (nf != 4 || nc != 4) return wd_set_error(err, err_len, "face model: %u features and %u components, expected 4 and 4", nf, nc), WINDED_ERR_FORMAT;
    double mean[4], scale[4];
    for (int d = 0; d < 4; d++) {
        mean[d] = rd_f64(p + 24 + 8 * d);
        scale[d] = rd_f64(p + 56 + 8 * d);
        if (!isfinite(mean[d]) || !(scale[d] > 0) || !isfinite(scale[d]))
            return wd_set_error(err, err_len, "face model: feature %d scaling must be finite with scale > 0", d), WINDED_ERR_FORMAT;
    }
    size_t off = MODEL_HEADER, total_sv = 0;
    uint32_t nsv[4];
    for (int c = 0; c < 4; c++) { /* sizes first, so nothing is read out of bounds */
        if (size - off < COMP_HEADER) return wd_set_error(err, err_len, "face model: component %d header past the end (offset %zu of %zu)", c, off, size), WINDED_ERR_FORMAT;
        nsv[c] = rd_u32(p + off);
        if (nsv[c] > MAX_SV || (size - off - COMP_HEADER) / 40u < nsv[c])
            return wd_set_error(err, err_len, "face model: component %d claims %u support vectors, more than the %zu bytes left hold", c, nsv[c], size - off - COMP_HEADER), WINDED_ERR_FORMAT;
        off += COMP_HEADER + 40u * (size_t)nsv[c];
        total_sv += nsv[c];
    }
    if (off != size) return wd_set_error(err, err_len, "face model: %zu bytes after the last component, expected none", size - off), WINDED_ERR_FORMAT;
    size_t bytes = sizeof(winded_face_model) + total_sv * 5 * sizeof(double);
    winded_face_model *m = malloc(bytes);
    if (!m) return wd_set_error(err, err_len, "face model: out of memory (%zu bytes)", bytes), WINDED_ERR_ARGUMENT;
    memcpy(m->mean, mean, sizeof mean);
    memcpy(m->scale, scale, sizeof scale);
    m->bytes = bytes;
    double *store = (double *)(m + 1);
    off = MODEL_HEADER;
    for (int c = 0; c < 4; c++) {
        m->n_sv[c] = (int)nsv[c];
        m->gamma[c] = rd_f64(p + off + 8);
        m->intercept[c] = rd_f64(p + off + 16);
        if (!(m->gamma[c] > 0) || !isfinite(m->gamma[c]) || !isfinite(m->intercept[c])) {
            free(m);
            return wd_set_error(err, err_len, "face model: component %d needs gamma > 0 and a finite intercept", c), WINDED_ERR_FORMAT;
        }
        off += COMP_HEADER;
        m->sv[c] = store;
        for (size_t i = 0; i < 4u * nsv[c]; i++, off += 8) store[i] = rd_f64(p + off);
        store += 4u * nsv[c];
        m->dual[c] = store;
        for (size_t i = 0; i < nsv[c]; i++, off += 8) store[i] = rd_f64(p + off);
        store += nsv[c];
        for (size_t i = 0; i < 5u * nsv[c]; i++)
            if (!isfinite(m->sv[c][i])) {
                free(m);
                return wd_set_error(err, err_len, "face model: component %d has a non-finite support vector or coefficient", c), WINDED_ERR_FORMAT;
            }
    }
    *out = m;
    return WINDED_OK;
}

void winded_face_model_destroy(winded_face_model *m) { free(m); }

/* ---------------------------------------------------------------- custom mapping */
struct winded_mapping {
    int n, n_targets;
    double scale;
    int *source, *target;
    double *weight;
};

int winded_mapping_create(int n_entries, const int *source, const int *target, const double *weight, int n_targets,
                          double scale, winded_mapping **out, char *err, size_t err_len)
{
    if (!out) return wd_set_error(err, err_len, "out must not be NULL"), WINDED_ERR_ARGUMENT;
    *out = NULL;
    if (n_entries < 1 || n_entries > 100000) return wd_set_error(err, err_len, "mapping: n_entries must be 1-100000, got %d", n_entries), WINDED_ERR_ARGUMENT;
    if (n_targets < 1 || n_targets > 100000) return wd_set_error(err, err_len, "mapping: n_targets must be 1-100000, got %d", n_targets), WINDED_ERR_ARGUMENT;
    if (!source || !target || !weight) return wd_set_error(err, err_len, "mapping: source, target and weight must not be NULL"), WINDED_ERR_ARGUMENT;
    if (!(scale > 0 && scale <= 1e4)) return wd_set_error(err, err_len, "mapping: scale must be in (0, 10000], got %g", scale), WINDED_ERR_ARGUMENT;
    for (int i = 0; i < n_entries; i++) {
        if (source[i] < 0 || source[i] > 8) return wd_set_error(err, err_len, "mapping entry %d: source %d, expected 0-8", i, source[i]), WINDED_ERR_ARGUMENT;
        if (target[i] < 0 || target[i] >= n_targets) return wd_set_error(err, err_len, "mapping entry %d: target %d, expected 0-%d", i, target[i], n_targets - 1), WINDED_ERR_ARGUMENT;
        if (!(fabs(weight[i]) <= 10)) return wd_set_error(err, err_len, "mapping entry %d: weight must be a number in [-10, 10], got %g", i, weight[i]), WINDED_ERR_ARGUMENT;
    }
    size_t n = (size_t)n_entries;
    winded_mapping *m = malloc(sizeof *m + n * (2 * sizeof(int) + sizeof(double)));
    if (!m) return wd_set_error(err, err_len, "mapping: out of memory"), WINDED_ERR_ARGUMENT;
    m->weight = (double *)(m + 1);
    m->source = (int *)(m->weight + n);
    m->target = m->source + n;
    memcpy(m->weight, weight, n * sizeof(double));
    memcpy(m->source, source, n * sizeof(int));
    memcpy(m->target, target, n * sizeof(int));
    m->n = n_entries;
    m->n_targets = n_targets;
    m->scale = scale;
    *out = m;
    return WINDED_OK;
}

void winded_mapping_destroy(winded_mapping *m) { free(m); }

int winded_mapping_apply(const winded_mapping *m, const winded_frame *f, double *out, int n_out)
{
    if (!m || !f || !out || n_out < m->n_targets) return WINDED_ERR_ARGUMENT;
    const double *c = f->components;
    double src[9] = {c[0], c[1], c[2], c[3], fmax(c[3], 0.0), fmax(-c[3], 0.0), f->breath_puff, f->gulp, f->breath_cycle};
    for (int t = 0; t < m->n_targets; t++) out[t] = 0.0;
    for (int i = 0; i < m->n; i++) out[m->target[i]] += src[m->source[i]] * m->weight[i];
    for (int t = 0; t < m->n_targets; t++) out[t] = wd_clip(out[t], 0.0, 1.0) * m->scale;
    return WINDED_OK;
}
