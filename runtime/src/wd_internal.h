/* Internal types of libwinded.  Every array has a fixed size: a handle is one block. */
#ifndef WD_INTERNAL_H
#define WD_INTERNAL_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "winded.h"

/* MSVC's C knows the C99 keyword restrict only in its C11/C17 modes (/std:c11, which CMake
 * >= 3.21 passes for C_STANDARD 11); __restrict in every mode */
#if defined(_MSC_VER) && !defined(__clang__) && !defined(__STDC_VERSION__)
#define restrict __restrict
#endif

#define WD_PI 3.141592653589793
#define WD_MAX_SEG 17       /* 14 de Leva segments (whole trunk) + 3 loads */
#define WD_MAX_K 4          /* joints in one CoM formula */
#define WD_MAX_HAMPEL 21    /* window frames: 2 h + 1, h <= 10 (dt_nominal >= 1/240 s) */
#define WD_WORK_CAP 128     /* ticks in the 1 s work window at 120 Hz: 121 at most */
#define WD_MAX_PULSES 64    /* visible pulses per event train */
/* Members stepped together by one crowd call: the per-channel state of WD_LANES members is
 * interleaved (value i of lane l at [i * L + l]), so the tick loops run over the lanes, which
 * the compiler vectorizes.  A character alone is one lane (L = 1). */
#define WD_LANES 8

/* ---------------------------------------------------------------- physiology */
typedef struct {
    int paper;
    double hr_rest, hr_max, vo2max, mass, tl, efficiency, t_root, c_inc, c_dec, tau_on, tau_off, drift_gain,
        epoc_ref;
    /* VO2 kinetics and breathing (winded.physiology.metabolic) */
    double tau_vo2_on, tau_vo2_off, tau_vo2_slow;
    double q_rest, q1, q2, q_max, ve_rest, ve1, ve2, ve_max, vt_rest, vt_plateau, ve_plateau;
} wd_heart_params;

/* The physiology of a block's lanes, lane fastest (lane l: the member in lane l of a crowd block;
 * lane 0: a character alone, a heart alone): the heart state and the parameters the lane
 * kernels use, read and written there in place (no gathering into lane arrays and back) */
#define WD_HEART_STATE(X) X(time_s) X(nhr) X(mets_filtered) X(drift) X(epoc) X(energy) X(strain) X(vo2r) \
    X(vo2_fast) X(vo2_slow) X(nhr_lp) X(demand)
#define WD_HEART_LANE_PARAMS(X) X(paper) X(hr_rest) X(hr_max) X(vo2max) X(mass) X(efficiency) X(t_root) X(c_inc) \
    X(c_dec) X(tau_on) X(tau_off) X(drift_gain) X(epoc_ref) X(tau_vo2_on) X(tau_vo2_off) X(tau_vo2_slow) X(q_rest) \
    X(q1) X(q2) X(q_max) X(ve_rest) X(ve1) X(ve2) X(ve_max) X(vt_rest) X(vt_plateau) X(ve_plateau)
#define WD_LANE_ARRAY(f) double f[WD_LANES];
typedef struct {
    WD_HEART_STATE(WD_LANE_ARRAY) WD_HEART_LANE_PARAMS(WD_LANE_ARRAY)
} wd_phys_lanes;

/* a block's physiology frame, lane fastest */
typedef struct {
    double nhr[WD_LANES], hr_bpm[WD_LANES], vo2[WD_LANES], resp_bpm[WD_LANES], ve[WD_LANES], fatigue[WD_LANES],
        epoc[WD_LANES], energy[WD_LANES];
} wd_phys_frames;

int wd_heart_params_init(wd_heart_params *p, const winded_options *o, char *err, size_t n);
/* lane l takes the parameters p and the initial state */
void wd_phys_lane_init(wd_phys_lanes *v, int l, const wd_heart_params *p);
/* The heart step of lanes l0..l1-1 (those with on[l] != 0; the others keep their state): the
 * inputs at [l]; observed: NaN = none; gain: NaN = replace (recording), else steering gain */
void wd_heart_step_lanes(wd_phys_lanes *v, int l0, int l1, const double *on, const double *power_w_per_kg,
                         const double *dt, const double *observed, const double *gain);
/* the physiology frame of lanes l0..l1-1 into f's [l] */
void wd_phys_frame_lanes(const wd_phys_lanes *v, int l0, int l1, wd_phys_frames *f);

/* ---------------------------------------------------------------- events */
typedef struct { uint64_t state; } wd_rng;
void wd_rng_init(wd_rng *r, const int64_t *key, int n);
double wd_rng_uniform(wd_rng *r, double lo, double hi);
double wd_rng_exponential(wd_rng *r);

typedef struct {
    wd_rng rng[2];
    double threshold[2], since[2], t_since[2];
    double te[2][WD_MAX_PULSES], u[2][WD_MAX_PULSES];
    int n_active[2];
    double phase;
    double length[2];
} wd_events;

void wd_events_init(wd_events *e, uint64_t seed);

/* ---------------------------------------------------------------- expression */
/* the rules engine's state and parameters of a block's lanes (lane fastest, as wd_phys_lanes),
 * read and written in place by its lane kernel */
typedef struct {
    double power_lp[WD_LANES], region_lp[4][WD_LANES], strain[WD_LANES]; /* started: wd_expression's */
    double body_mass[WD_LANES], displaced_mass[WD_LANES], tl[WD_LANES];
} wd_rules_lanes;

typedef struct {
    int h, size, n;
    double buf[WD_MAX_HAMPEL][4], dev[WD_MAX_HAMPEL][4];
    int head; /* index of the oldest sample */
    double prev_out[4];
    int have_prev;
} wd_hampel;

typedef struct {
    wd_rules_lanes *rules; /* its rules' state: lane `lane` */
    int lane;
    double expr[4];
    wd_hampel hampel;
    double last_out[4];
    int have_last;
    wd_events events;
    double time_s;
    int started;
    const winded_face_model *model;
} wd_expression;

typedef struct {
    double comps[4], puff, gulp, breath;
    int fired;
} wd_expr_frame;

/* the rules' state in lane `lane` of rules */
void wd_expression_init(wd_expression *x, const winded_options *o, double body_mass, double displaced_mass,
                        double dt_nominal, const winded_face_model *model, wd_rules_lanes *rules, int lane);
void wd_expression_push(wd_expression *x, double power_w, const double regions[4], double work_j, double nhr,
                        double rr, double epoc, double dt, wd_expr_frame *out);
/* The expressions x[l] of lanes l0..l1-1 of one rules block (x[l] NULL: that lane does not step),
 * each input and output at [l]: the rules over the lanes (the same bits as one at a time) */
void wd_expression_push_lanes(int l0, int l1, wd_expression *const *x, const double *power_w,
                              const double (*regions)[4], const double *work_j, const double *nhr, const double *rr,
                              const double *epoc, const double *dt, wd_expr_frame *const *out);
void wd_to_arkit(const double comps[4], double puff, double gulp, double breath, double out[52]);
/* the same for n <= WD_LANES frames: comps c[k][l], puff[l]... of frame l into out[l] */
void wd_arkit_lanes(int n, const double (*c)[WD_LANES], const double *puff, const double *gulp, const double *breath,
                    double *const *out);

/* ---------------------------------------------------------------- body and mechanics */
typedef struct {
    int n_seg, n_joints;
    double mass[WD_MAX_SEG], inertia[WD_MAX_SEG][3];
    int region[WD_MAX_SEG]; /* 0 head, 1 trunk, 2 arms, 3 legs */
    int nk[WD_MAX_SEG], cidx[WD_MAX_SEG][WD_MAX_K];
    double cw[WD_MAX_SEG][WD_MAX_K];
    int attach[WD_MAX_SEG];
    double offset[WD_MAX_SEG][3], frame_q[WD_MAX_SEG][4];
    double body_mass, total_mass;
} wd_body;

/* pos0: rest world positions (n x 3, rotations identity) of the present bones `bones`. */
/* all_loads: the three load segments are there even when a load is 0 (mass 0: no energy, no
 * power, not in the glitch test), so every load is one layout (crowd members share it). */
int wd_body_build(wd_body *b, int n, const int *bones, const int *parents, const double *pos0, int sex,
                  double mass_kg, const double loads[3], int all_loads, char *err, size_t errn);

#define WD_X_MAX (WD_MAX_SEG * 7)
typedef struct {
    double power_w, power_w_per_kg, work_j, regions[4], t_s;
} wd_mech_frame;

/* The mechanics' real type: double (the reference's), float with -DWINDED_FLOAT32=ON (twice
 * the members per SIMD register; docs/runtime.md states its bound against the reference).
 * Only the per-tick state and arithmetic (resampling, Butterworth, differences, energies,
 * power) use it; segment geometry, the work window, physiology and the face stay double. */
#ifdef WINDED_FLOAT32
typedef float wd_real;
#define WD_SQRT sqrtf
#define WD_FABS fabsf
#else
typedef double wd_real;
#define WD_SQRT sqrt
#define WD_FABS fabs
#endif


/* Filter and clock of the mechanics, shared by every member with the same segment layout. */
typedef struct {
    const wd_body *body; /* the layout (n_seg, nk, cidx, attach, region); masses and geometry are per lane */
    double dt, max_gap_s, window_s;
    double b0, b1, b2, a1, a2, zi0[2];
    /* the preroll (a line through the first two frames, PREROLL_S back) in closed form: the
     * filter is linear, so its final state and last three outputs are c[0] x0 + c[1] slope */
    double pre_z[2][2], pre_y[3][2];
    int S, nx;
    /* the pose values a crowd block reads (the CoM terms' positions, the attached joints'
     * rotations) as runs of pairs of a member's positions (tp[0]) and rotations (tp[1]): run r
     * the pairs q = tp[w][2 r] .. + tp[w][2 r + 1] - 1, values 2 q and 2 q + 1; tp_last: position
     * value 3 n_joints - 1 alone (an odd count's last pair would read past the pose), or -1 */
    unsigned char tp[2][4 * WINDED_N_BONES / 2];
    int n_tp[2], tp_last;
} wd_mech_params;

/* Lines a later stage of the same frame reads (a crowd larger than the caches: its members'
 * records and frames, wd_pipeline.c), prefetched by the mechanics kernel between its segments,
 * so that their misses overlap its arithmetic instead of stalling the stage that reads them
 * (issued in one burst, they stall the stage that issues them instead: docs/runtime.md,
 * "Thread-safety and memory").  Runs of lines: run r's line j at run[r] + 64 ix[r][j], j < len[r]
 * (ix[r] NULL: line j); segment s of S issues the runs r = s, s + S, ... */
#define WD_PF_RUNS (2 * WD_LANES)
typedef struct {
    const char *run[WD_PF_RUNS];
    const unsigned short *ix[WD_PF_RUNS];
    int len[WD_PF_RUNS], n_run;
} wd_prefetch;

/* segment s's runs of q; a hint, with no effect on any value.  It only reads q (no store the
 * compiler would have to order against the kernel's) */
static inline void wd_prefetch_step(const wd_prefetch *q, const int s, const int S)
{
#if defined(__GNUC__)
    for (int r = s; r < q->n_run; r += S) {
        const char *b = q->run[r];
        const unsigned short *ix = q->ix[r];
        const int n = q->len[r];
        int j = 0; /* for writing: most of the lines are; four at a time (fewer instructions) */
        if (ix) {
            for (; j + 4 <= n; j += 4) {
                __builtin_prefetch(b + 64 * (int)ix[j], 1, 3), __builtin_prefetch(b + 64 * (int)ix[j + 1], 1, 3);
                __builtin_prefetch(b + 64 * (int)ix[j + 2], 1, 3), __builtin_prefetch(b + 64 * (int)ix[j + 3], 1, 3);
            }
            for (; j < n; j++) __builtin_prefetch(b + 64 * (int)ix[j], 1, 3);
        } else
            for (; j < n; j++) __builtin_prefetch(b + 64 * j, 1, 3);
    }
#else
    (void)q, (void)s, (void)S; /* MSVC: no prefetch (the same results) */
#endif
}

/* Per-lane arrays of L lanes (lane fastest).  Geometry in double (used per frame), tick state in wd_real. */
typedef struct {
    int L;
    const wd_prefetch *pf;                     /* lines to prefetch during the step, or NULL */
    double *cw, *offset, *frame_q;            /* S*WD_MAX_K, S*3, S*4 values per lane */
    double *mass_w, *last_v;                  /* S, S*3: the glitch and pose-cut tests */
    wd_real *mass, *inertia;                   /* S, S*3 (a block's inertias and the three below value first: wd_body.c SEG_RS) */
    wd_real *last_x, *zi0, *zi1, *x;           /* nx each */
    wd_real *own_x;                            /* a lane alone's x in its own buffer (a crowd's x is its blocks'
                                                * shared one): it and last_x swap after each frame */
    wd_real *prev_c, *prev_q, *e_prev;         /* S*3, S*4, S*3: the last filtered sample and its energies */
} wd_lanes;

/* values per lane in a crowd block of L > 1 lanes (doubles; wd_real arrays are rounded up to
 * doubles); it has no x of its own (the crowd's scratch: wd_lanes_init) */
#define WD_LANE_DOUBLES (WD_MAX_SEG * (WD_MAX_K + 3 + 4 + 1 + 3))
#define WD_LANE_REALS (WD_MAX_SEG * (1 + 3) + 3 * WD_X_MAX + WD_MAX_SEG * (3 + 4 + 3))
/* A lane alone (L = 1: a character alone, a crowd's last few members) has its segments as the
 * fastest index, padded to whole 32-byte vectors (WD_SOLO_V reals): value r of segment s at
 * [r WD_SOLO_SEG + s]; with the joints' indices of its CoM terms and rotations (wd_body.c). */
#define WD_SOLO_V (32 / (int)sizeof(wd_real))
#define WD_SOLO_SEG ((WD_MAX_SEG + WD_SOLO_V - 1) / WD_SOLO_V * WD_SOLO_V)
#define WD_SOLO_DOUBLES                                                                                          \
    (WD_SOLO_SEG * (WD_MAX_K + 3 + 4 + 1 + 3) + WD_SOLO_SEG * (WD_MAX_K + 3) + 4 +                                \
     (WD_SOLO_SEG * (1 + 3 + 4 * 7 + 3 + 4 + 3) * sizeof(wd_real) + sizeof(double) - 1) / sizeof(double))
/* doubles of the buffer of a block of L lanes (wd_lanes_init) */
#define WD_LANES_BUF(L) ((L) == 1 ? WD_SOLO_DOUBLES : (size_t)(L) * (WD_LANE_DOUBLES + WD_LANE_REALS))

/* The mechanics state of one member that scalar code handles (clock, gaps, glitches, the work window).
 * The scalars first and together, the work window's ring last: a tick's time and power side by
 * side (a frame touches the lines of its two ends: two, where two arrays were four). */
typedef struct { double t, v; } wd_work_slot;
typedef struct {
    int have_last, have_zi, have_prev, n_hist, glitches, have_last_v, have_dev_mean, n_seg_used;
    long rejected;
    double last_t, tick, dev_mean, body_mass;
    int work_head, work_n;
    double work_sum;
    wd_mech_frame frame;
    wd_work_slot work[WD_WORK_CAP];
} wd_mech_member;

void wd_mech_params_init(wd_mech_params *p, const wd_body *body, double cutoff_hz, double window_s, double rate_hz,
                         double max_gap_s);
/* lay out a block of L lanes in buf (WD_LANES_BUF(L) doubles) */
void wd_lanes_init(wd_lanes *ln, int L, double *buf);
/* lane l takes member m with this body (same layout as the params' body) */
void wd_mech_member_init(wd_mech_member *m, const wd_lanes *ln, int l, const wd_body *body);
void wd_mech_member_reset(wd_mech_member *m);
/* One frame for the lanes of a block: pos[l], rot[l] (n_joints x 3 / x 4, the rotations complete)
 * of member mem[l] (NULL: no member in that lane) at time t; out[l] its mechanics frame. */
void wd_mech_push(const wd_mech_params *p, wd_lanes *ln, wd_mech_member *const *mem, const double *const *pos,
                  const double *const *rot, double t, wd_mech_frame *out);
/* The same for a block of WD_LANES lanes with the poses transposed: value c of joint j of lane l
 * at gp[(3 j + c) gs + l], gr[(4 j + c) gs + l] (finite in every lane, rotations complete),
 * world positions gp sc[l]. */
void wd_mech_push_soa(const wd_mech_params *p, wd_lanes *ln, wd_mech_member *const *mem, const double *gp,
                      const double *gr, size_t gs, const double *sc, double t, wd_mech_frame *out);

/* ---------------------------------------------------------------- helpers */
/* a loop the compiler is told to vectorize (OpenMP's simd directive; -fopenmp-simd needs no
 * OpenMP runtime); a reduction clause only where the order cannot change the result (counts,
 * bitwise OR).  Without the flag the loops are plain loops. */
#if defined(_MSC_VER) && !defined(__clang__)
#define WD_PRAGMA(x) __pragma(x) /* MSVC's C has _Pragma only in /std:c11 with /Zc:preprocessor */
#else
#define WD_PRAGMA(x) _Pragma(#x)
#endif
/* simd came with OpenMP 4.0 (201307); MSVC's /openmp is 2.0 (200203): plain loops there */
#if (defined(_OPENMP) && _OPENMP >= 201307) || defined(WD_OPENMP_SIMD)
#define WD_SIMD WD_PRAGMA(omp simd)
#define WD_SIMD_REDUCE(r) WD_PRAGMA(omp simd reduction(r))
#else
#define WD_SIMD
#define WD_SIMD_REDUCE(r)
#endif
#if defined(__GNUC__)
#define WD_INLINE static inline __attribute__((always_inline))
#else
#define WD_INLINE static inline
#endif
/* the lane kernels (mechanics, physiology, face) in an AVX2 version too (picked at load time by the CPU); SSE2 otherwise */
#if defined(__GNUC__) && defined(__x86_64__) && !defined(WD_NO_CLONES) && defined(__has_attribute)
#if __has_attribute(target_clones) && !defined(__SANITIZE_ADDRESS__)
#define WD_CLONES __attribute__((target_clones("avx2", "default")))
#define WD_HAVE_CLONES 1
#endif
#endif
#ifndef WD_CLONES
#define WD_CLONES
#endif

/* mingw-w64 with its own C99 printf (CMakeLists.txt sets __USE_MINGW_ANSI_STDIO); without it
 * gcc checks against msvcrt.dll's printf, which has no %zu, and says so */
#if defined(__GNUC__) && defined(__MINGW32__) && defined(__USE_MINGW_ANSI_STDIO) && __USE_MINGW_ANSI_STDIO
#define WD_PRINTF(f, a) __attribute__((format(gnu_printf, f, a)))
#elif defined(__GNUC__)
#define WD_PRINTF(f, a) __attribute__((format(printf, f, a)))
#else
#define WD_PRINTF(f, a)
#endif
void wd_set_error(char *buf, size_t n, const char *fmt, ...) WD_PRINTF(3, 4);
/* x < lo ? lo : (x > hi ? hi : x) for lo <= hi (every caller's), NaN x kept, in two steps so that
 * the compiler makes them one max and one min instruction (maxsd / minsd return their second
 * operand when unordered), not branches */
static inline double wd_clip(double x, double lo, double hi)
{
    double y = lo > x ? lo : x;
    return hi < y ? hi : y;
}
/* fmax and fmin inline (libm's are calls): the same results, a NaN argument gives the other one
 * (only the sign of a zero result may differ, which no output shows) */
static inline double wd_fmax(double a, double b) { return a > b || b != b ? a : b; }
static inline double wd_fmin(double a, double b) { return a < b || b != b ? a : b; }
static inline double wd_clip01(double x) { return wd_fmin(wd_fmax(x, 0.0), 1.0); }
static inline void wd_quat_mul(const double *a, const double *b, double *o)
{
    double ax = a[0], ay = a[1], az = a[2], aw = a[3], bx = b[0], by = b[1], bz = b[2], bw = b[3];
    o[0] = aw * bx + ax * bw + ay * bz - az * by;
    o[1] = aw * by - ax * bz + ay * bw + az * bx;
    o[2] = aw * bz + ax * by - ay * bx + az * bw;
    o[3] = aw * bw - ax * bx - ay * by - az * bz;
}

extern const char *const wd_bone_names[WINDED_N_BONES];
extern const int wd_bone_parent[WINDED_N_BONES];

struct winded_face_model {
    double mean[4], scale[4];
    int n_sv[4];
    double gamma[4], intercept[4];
    double *sv[4], *dual[4];
    size_t bytes;
};

#endif
