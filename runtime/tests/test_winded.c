/* ctest: the C API's own checks (argument checking, error messages, no crash on bad input,
 * run-time changes).  Numerical conformance with the Python reference is
 * tests/test_runtime_conformance.py. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "winded.h"
#include "../src/wd_math.h" /* the lane kernels' exp and cos: checked against libm below */

#define M_PI 3.141592653589793

static int failures = 0;
#define CHECK(cond, ...) do { if (!(cond)) { failures++; fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__); fprintf(stderr, __VA_ARGS__); fputc('\n', stderr); } } while (0)

/* a T-pose of the 15 body bones winded needs plus neck, toes: (bone, world position) */
static const char *BONES[] = {"Hips", "Spine", "LeftUpperLeg", "RightUpperLeg", "Chest", "LeftLowerLeg",
                              "RightLowerLeg", "LeftFoot", "RightFoot", "Neck", "LeftToes", "RightToes", "Head",
                              "LeftUpperArm", "RightUpperArm", "LeftLowerArm", "RightLowerArm", "LeftHand",
                              "RightHand"};
#define NB ((int)(sizeof BONES / sizeof *BONES))
static const double WORLD[NB][3] = {
    {0, 0.93, 0}, {0, 1.05, 0}, {0.09, 0.90, 0}, {-0.09, 0.90, 0}, {0, 1.2, 0}, {0.09, 0.5, 0}, {-0.09, 0.5, 0},
    {0.09, 0.07, 0}, {-0.09, 0.07, 0}, {0, 1.45, 0}, {0.09, 0.02, 0.13}, {-0.09, 0.02, 0.13}, {0, 1.58, 0},
    {0.2, 1.42, 0}, {-0.2, 1.42, 0}, {0.48, 1.42, 0}, {-0.48, 1.42, 0}, {0.74, 1.42, 0}, {-0.74, 1.42, 0}};

static int ids[NB];
static double rest[NB * 3];

static void pose(double t, double *pos)
{
    /* walking in place: legs and arms swing, the body bobs */
    for (int i = 0; i < NB; i++) {
        pos[3 * i] = WORLD[i][0];
        pos[3 * i + 1] = WORLD[i][1] + 0.03 * sin(4 * M_PI * t);
        pos[3 * i + 2] = WORLD[i][2] + (WORLD[i][1] < 0.8 ? 0.25 * sin(2 * M_PI * t) * (i % 2 ? 1 : -1) * (0.9 - WORLD[i][1]) : 0);
    }
}

/* distance in ulps of two doubles of the same sign (subnormals count in their own ulps) */
static int64_t ulps(double a, double b)
{
    int64_t x = (int64_t)wd_bits(a), y = (int64_t)wd_bits(b);
    if ((x < 0) != (y < 0)) return a == b ? 0 : INT64_MAX;
    return x > y ? x - y : y - x;
}
static uint64_t xs_state = 88172645463325252ull;
static double uniform01(void) /* xorshift64 (Marsaglia 2003): reproducible samples */
{
    xs_state ^= xs_state << 13;
    xs_state ^= xs_state >> 7;
    xs_state ^= xs_state << 17;
    return (double)(xs_state >> 11) * (1.0 / 9007199254740992.0);
}

/* wd_math.h's stated bounds (docs/runtime.md) against glibc's libm, over the ranges the kernels
 * use and beyond: random arguments plus the ends of the ranges */
static void test_math(long n)
{
    int64_t e_exp = 0, e_g = 0, e_near = 0, e_g4 = 0;
    long mid_differs = 0;
    double e_cos = 0.0;
    for (long i = 0; i < n; i++) {
        double x = i % 2 ? -745.0 + uniform01() * (709.7 + 745.0) : -50.0 + 100.0 * uniform01();
        int64_t d = ulps(wd_exp(x), exp(x));
        e_exp = d > e_exp ? d : e_exp;
        /* the short exps of degrees 4..10 on their whole ranges, and nearer 0 (the decays'
         * arguments at high frame rates) */
        const int deg = 4 + (int)(i % 7);
        x = (2.0 * uniform01() - 1.0) * wd_exp_near_max(deg) * (i % 4 ? 1.0 : 1e-3);
        d = ulps(wd_exp_near(x, deg), exp(x));
        e_near = d > e_near ? d : e_near;
        d = ulps(wd_exp_near_any(x * 1e3, deg), exp(x * 1e3)); /* both sides of its range */
        e_exp = d > e_exp ? d : e_exp;
        x = uniform01() * wd_exp_near_max(4) * (i % 4 ? 1.0 : 1e-3);
        if (x > 0) {
            d = ulps(wd_one_minus_exp_neg_over_series(x, 4), -expm1(-x) / x);
            e_g4 = d > e_g4 ? d : e_g4;
        }
        x = i % 3 ? (2.0 * uniform01() - 1.0) * WD_EXP_MID_MAX : (2.0 * uniform01() - 1.0) * 8.0;
        mid_differs += wd_bits(wd_exp_mid(x)) != wd_bits(wd_exp(x));
        x = i % 2 ? 400.0 * uniform01() : -1000.0 + 2000.0 * uniform01();
        double dc = fabs(wd_cos(x) - cos(x));
        e_cos = dc > e_cos ? dc : e_cos;
        x = i % 3 == 0 ? 1500.0 * uniform01() : (i % 3 == 1 ? 0.5 * uniform01() : exp(-30.0 * uniform01()));
        if (x > 0) {
            d = ulps(wd_one_minus_exp_neg_over(x), -expm1(-x) / x);
            e_g = d > e_g ? d : e_g;
        }
    }
    static const double ends[] = {-746.0, -745.2, -745.1, -708.4, -1e-300, 0.0, 1e-300, 1e-9, 0.5, 709.7, 709.78, 709.8, 710.0};
    for (size_t i = 0; i < sizeof ends / sizeof *ends; i++) {
        int64_t d = ulps(wd_exp(ends[i]), exp(ends[i]));
        e_exp = d > e_exp ? d : e_exp;
    }
    static const double near_ends[] = {-1.0, -0.9999999999, -1e-300, -0.0, 0.0, 1e-300, 0.9999999999, 1.0};
    for (int deg = 4; deg <= 10; deg++)
        for (size_t i = 0; i < sizeof near_ends / sizeof *near_ends; i++) {
            const double x = near_ends[i] * wd_exp_near_max(deg);
            int64_t d = ulps(wd_exp_near(x, deg), exp(x));
            e_near = d > e_near ? d : e_near;
        }
    CHECK(wd_exp(0.0) == 1.0 && wd_cos(0.0) == 1.0 && wd_one_minus_exp_neg_over(0.0) == 1.0, "exact points");
    CHECK(e_exp <= 1, "wd_exp within 1 ulp of libm, got %lld", (long long)e_exp);
    CHECK(e_near <= 1, "wd_exp_near(x, d) within 1 ulp of libm on |x| <= wd_exp_near_max(d), got %lld", (long long)e_near);
    CHECK(e_g4 <= 1, "(1 - exp(-x)) / x's degree-4 series within 1 ulp of -expm1(-x) / x on x <= 2^-11, got %lld", (long long)e_g4);
    CHECK(wd_exp_near(0.0, 10) == 1.0 && wd_exp_near_any(0.0, 4) == 1.0, "exact points of the short exp");
    for (int e = -700; e <= 700; e += 50) mid_differs += wd_bits(wd_exp_mid(e)) != wd_bits(wd_exp(e));
    CHECK(mid_differs == 0, "wd_exp_mid equals wd_exp bit for bit on |x| <= 700, %ld arguments differ", mid_differs);
    CHECK(e_cos <= 2.3e-16, "wd_cos within 2.3e-16 of libm, got %g", e_cos);
    CHECK(e_g <= 4, "(1 - exp(-x)) / x within 4 ulp of -expm1(-x) / x, got %lld", (long long)e_g);
    printf("wd_math against libm (%ld arguments each): exp %lld ulp, near-0 exp %lld ulp, cos %.2g absolute, (1 - exp(-x)) / x %lld ulp\n",
           n, (long long)e_exp, (long long)e_near, e_cos, (long long)e_g);
}

int main(int argc, char **argv)
{
    /* "short": fewer frames, for valgrind (which runs them ~50x slower) */
    int short_run = argc > 1 && strcmp(argv[1], "short") == 0;
    test_math(short_run ? 20000 : 2000000);
    char err[WINDED_ERROR_LEN];
    winded_options o;
    winded_options_init(&o);
    /* sort bones into id order */
    int order[NB];
    for (int i = 0; i < NB; i++) order[i] = i;
    for (int i = 0; i < NB; i++)
        for (int j = i + 1; j < NB; j++)
            if (winded_bone_id(BONES[order[j]]) < winded_bone_id(BONES[order[i]])) { int t = order[i]; order[i] = order[j]; order[j] = t; }
    for (int i = 0; i < NB; i++) {
        ids[i] = winded_bone_id(BONES[order[i]]);
        for (int c = 0; c < 3; c++) rest[3 * i + c] = WORLD[order[i]][c];
    }
    CHECK(winded_bone_id("leftUpperArm") == winded_bone_id("LeftUpperArm"), "case-insensitive bone names");
    CHECK(winded_bone_id("Tail") == -1, "unknown bone");
    CHECK(strcmp(winded_arkit_name(17), "jawOpen") == 0, "ARKit order");

    winded_character *ch = NULL;
    /* argument checking: each bad option is refused with a message naming it */
    o.age_years = 5;
    CHECK(winded_character_create(&o, NB, ids, rest, WINDED_POSE_WORLD, NULL, &ch, err, sizeof err) == WINDED_ERR_ARGUMENT && strstr(err, "age"), "age: %s", err);
    CHECK(ch == NULL, "no handle on failure");
    winded_options_init(&o);
    o.mass_kg = NAN;
    CHECK(winded_character_create(&o, NB, ids, rest, WINDED_POSE_WORLD, NULL, &ch, err, sizeof err) == WINDED_ERR_ARGUMENT && strstr(err, "mass"), "mass NaN: %s", err);
    winded_options_init(&o);
    o.expressiveness[2] = 9;
    CHECK(winded_character_create(&o, NB, ids, rest, WINDED_POSE_WORLD, NULL, &ch, err, sizeof err) == WINDED_ERR_ARGUMENT && strstr(err, "expressiveness[2]"), "expressiveness: %s", err);
    winded_options_init(&o);
    CHECK(winded_character_create(&o, 0, ids, rest, WINDED_POSE_WORLD, NULL, &ch, err, sizeof err) == WINDED_ERR_ARGUMENT && strstr(err, "n_bones"), "n_bones: %s", err);
    CHECK(winded_character_create(&o, 99, ids, rest, WINDED_POSE_WORLD, NULL, &ch, err, sizeof err) == WINDED_ERR_ARGUMENT, "n_bones 99");
    CHECK(winded_character_create(&o, 5, ids, rest, WINDED_POSE_WORLD, NULL, &ch, err, sizeof err) == WINDED_ERR_ARGUMENT && strstr(err, "needs the bones"), "missing bones: %s", err);
    CHECK(winded_character_create(NULL, NB, ids, rest, WINDED_POSE_WORLD, NULL, &ch, err, sizeof err) == WINDED_ERR_ARGUMENT, "NULL options");
    CHECK(winded_character_create(&o, NB, ids, rest, 7, NULL, &ch, err, sizeof err) == WINDED_ERR_ARGUMENT && strstr(err, "mode"), "mode: %s", err);
    int bad_ids[NB];
    memcpy(bad_ids, ids, sizeof ids);
    bad_ids[3] = bad_ids[2];
    CHECK(winded_character_create(&o, NB, bad_ids, rest, WINDED_POSE_WORLD, NULL, &ch, err, sizeof err) == WINDED_ERR_ARGUMENT && strstr(err, "increasing"), "ids: %s", err);

    int rc = winded_character_create(&o, NB, ids, rest, WINDED_POSE_WORLD, NULL, &ch, err, sizeof err);
    CHECK(rc == WINDED_OK && ch, "create: %s", err);
    if (!ch) return 1;
    winded_frame f;
    double pos[NB * 3];
    CHECK(winded_character_idle(ch, 0.0, &f) == WINDED_ERR_STATE && strstr(winded_character_error(ch), "idle"), "idle first");
    double peak = 0, peak_hr = 0;
    int fired = 0;
    for (int k = 0; k < (short_run ? 60 * 20 : 60 * 120); k++) { /* two minutes at 60 fps */
        double t = k / 60.0;
        pose(t, pos);
        rc = winded_character_push_world(ch, pos, NULL, t, -1, &f);
        if (rc) { CHECK(0, "push %d: %s", k, winded_character_error(ch)); break; }
        peak = fmax(peak, f.power_w_per_kg);
        peak_hr = fmax(peak_hr, f.hr_bpm);
        fired |= f.fired;
        for (int i = 0; i < WINDED_N_ARKIT; i++) CHECK(f.arkit[i] >= 0 && f.arkit[i] <= 1, "arkit range");
    }
    CHECK(peak > 1.0, "walking in place has mechanical power, got %g W/kg", peak);
    CHECK(short_run || peak_hr > 75, "the heart rate rises, got %g", peak_hr);
    /* loads picked up between frames: more displaced mass, more power for the same motion */
    double before = 0, after = 0;
    for (int k = 0; k < 120; k++) { pose(f.t_s + 1 / 60.0, pos); winded_character_push_world(ch, pos, NULL, f.t_s + 1 / 60.0, -1, &f); before += f.power_w; }
    CHECK(winded_character_set_loads(ch, 0, -1, 0) == WINDED_ERR_ARGUMENT && strstr(winded_character_error(ch), "right-hand load"), "bad load");
    CHECK(winded_character_set_loads(ch, 5, 5, 20) == WINDED_OK, "set loads: %s", winded_character_error(ch));
    winded_info li;
    winded_character_info(ch, &li);
    CHECK(li.n_segments == 17 && fabs(li.displaced_mass_kg - (o.mass_kg + 30)) < 1e-12, "loads in the body: %d segments", li.n_segments);
    for (int k = 0; k < 120; k++) { pose(f.t_s + 1 / 60.0, pos); winded_character_push_world(ch, pos, NULL, f.t_s + 1 / 60.0, -1, &f); after += f.power_w; }
    CHECK(after > before * 1.1, "carried loads raise the power: %g -> %g", before, after);
    CHECK(winded_character_set_loads(ch, 0, 0, 0) == WINDED_OK, "drop loads");
    /* bad frames: refused, state unchanged */
    double t_last = f.t_s;
    CHECK(winded_character_push_world(ch, pos, NULL, t_last, -1, &f) == WINDED_ERR_INPUT && strstr(winded_character_error(ch), "does not follow"), "repeated time");
    pos[5] = NAN;
    CHECK(winded_character_push_world(ch, pos, NULL, t_last + 0.1, -1, &f) == WINDED_ERR_INPUT && strstr(winded_character_error(ch), "not finite"), "NaN pose: %s", winded_character_error(ch));
    pos[5] = INFINITY;
    CHECK(winded_character_push_world(ch, pos, NULL, t_last + 0.1, -1, &f) == WINDED_ERR_INPUT, "inf pose");
    CHECK(winded_character_push_world(ch, pos, NULL, NAN, -1, &f) == WINDED_ERR_INPUT, "NaN time");
    CHECK(winded_character_push_local(ch, pos, pos, NULL, NULL, t_last + 0.1, -1, &f) == WINDED_ERR_STATE, "wrong mode");
    CHECK(winded_character_push_world(ch, NULL, NULL, t_last + 0.1, -1, &f) == WINDED_ERR_ARGUMENT, "NULL positions");
    double e_bad[4] = {1, 1, -1, 1}, e_ok[4] = {2, 2, 2, 2};
    CHECK(winded_character_set_expressiveness(ch, e_bad) == WINDED_ERR_ARGUMENT && strstr(winded_character_error(ch), "expressiveness[2]"), "set expressiveness");
    CHECK(winded_character_set_expressiveness(ch, e_ok) == WINDED_OK, "set expressiveness ok");
    CHECK(winded_character_set_measured_hr(ch, 1e9) == WINDED_ERR_ARGUMENT, "measured HR range");
    CHECK(winded_character_set_nhr_target(ch, 0.5, -1) == WINDED_ERR_ARGUMENT, "tau range");
    /* a measured HR drives the physiology */
    CHECK(winded_character_set_measured_hr(ch, 170) == WINDED_OK, "measured HR");
    CHECK(winded_character_idle(ch, t_last + 30, &f) == WINDED_OK && f.at_rest, "idle");
    CHECK(fabs(f.hr_bpm - 170) < 1e-9, "measured HR replaces the model: %g", f.hr_bpm);
    winded_info info;
    CHECK(winded_character_info(ch, &info) == WINDED_OK && info.gaps == 1 && info.n_segments == 14, "info");
    winded_character_destroy(ch);

    /* face model loader: truncated / corrupt buffers are refused */
    unsigned char buf[200] = "WDFACE";
    winded_face_model *m = NULL;
    CHECK(winded_face_model_load(buf, 10, &m, err, sizeof err) == WINDED_ERR_FORMAT && strstr(err, "header"), "short model: %s", err);
    CHECK(winded_face_model_load(buf, sizeof buf, &m, err, sizeof err) == WINDED_ERR_FORMAT, "bad model");
    CHECK(m == NULL, "no model");
    /* mapping */
    int src[2] = {0, 4}, tgt[2] = {0, 1};
    double w[2] = {1.0, 0.5};
    winded_mapping *map = NULL;
    CHECK(winded_mapping_create(2, src, tgt, w, 1, 1.0, &map, err, sizeof err) == WINDED_ERR_ARGUMENT && strstr(err, "target"), "mapping target");
    CHECK(winded_mapping_create(2, src, tgt, w, 2, 100.0, &map, err, sizeof err) == WINDED_OK, "mapping");
    double mo[2];
    f.components[0] = 0.5;
    f.components[3] = 0.4;
    winded_mapping_apply(map, &f, mo, 2);
    CHECK(fabs(mo[0] - 50) < 1e-12 && fabs(mo[1] - 20) < 1e-12, "mapping values %g %g", mo[0], mo[1]);
    winded_mapping_destroy(map);

    /* crowd: members with different seeds fire events at different times */
    winded_options os[2];
    winded_options_init(&os[0]);
    winded_options_init(&os[1]);
    os[1].seed = 5;
    winded_crowd *crowd = NULL;
    os[1].age_years = 500;
    CHECK(winded_crowd_create(2, os, NB, ids, rest, WINDED_POSE_WORLD, &crowd, err, sizeof err) == WINDED_ERR_ARGUMENT && strstr(err, "member 1"), "crowd member error: %s", err);
    os[1].age_years = 30;
    CHECK(winded_crowd_create(2, os, NB, ids, rest, WINDED_POSE_WORLD, &crowd, err, sizeof err) == WINDED_OK, "crowd: %s", err);
    double cp[2 * NB * 3];
    winded_frame cf[2];
    for (int k = 0; k < 120; k++) {
        pose(k / 60.0, cp);
        pose(k / 60.0, cp + NB * 3);
        CHECK(winded_crowd_push_world(crowd, cp, NULL, k / 60.0, cf) == WINDED_OK, "crowd push");
    }
    CHECK(cf[0].power_w > 0 && fabs(cf[0].power_w - cf[1].power_w) < 1e-12 && fabs(cf[0].nhr - cf[1].nhr) < 1e-15, "crowd members move alike");
    winded_crowd_destroy(crowd);

    /* stress: random poses with NaN, infinities, huge values and random times never crash and
     * always return a code (run under ASan/UBSan and valgrind by tests/test_runtime_safety.py) */
    uint64_t s = 12345;
#define RND() (s = s * 6364136223846793005ULL + 1442695040888963407ULL, (double)(s >> 11) / 9007199254740992.0)
    winded_options_init(&o);
    CHECK(winded_character_create(&o, NB, ids, rest, WINDED_POSE_LOCAL, NULL, &ch, err, sizeof err) == WINDED_OK, "local: %s", err);
    double lr[NB * 4], t = 0;
    int ok = 0;
    for (int k = 0; k < (short_run ? 600 : 3000); k++) {
        for (int i = 0; i < NB * 3; i++) pos[i] = rest[i] + (RND() - 0.5) * (k % 50 == 0 ? 1e6 : 0.1);
        for (int i = 0; i < NB * 4; i++) lr[i] = RND() - 0.5;
        if (k % 97 == 0) lr[4 * (k % NB)] = NAN;         /* a bone not sent: hold */
        if (k % 89 == 0) pos[3 * (k % NB) + 1] = INFINITY;
        t += RND() < 0.05 ? -0.01 : (RND() < 0.02 ? 5.0 : RND() / 30);
        rc = winded_character_push_local(ch, k % 3 ? pos : NULL, lr, NULL, NULL, t, k % 7 == 0 ? 1 : -1, &f);
        CHECK(rc == WINDED_OK || rc == WINDED_ERR_INPUT, "stress rc %d", rc);
        if (rc == WINDED_OK) {
            ok++;
            for (int i = 0; i < 4; i++) CHECK(isfinite(f.components[i]), "finite output");
        }
        if (k % 500 == 0) winded_character_idle(ch, t + 0.5, &f);
    }
    CHECK(ok > (short_run ? 200 : 1000), "most stress frames are usable: %d", ok);
    winded_character_destroy(ch);
    if (failures) fprintf(stderr, "%d failure(s)\n", failures);
    else printf("libwinded API tests passed\n");
    return failures != 0;
}
