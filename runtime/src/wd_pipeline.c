/* The character and crowd handles: winded.live.engine.StreamingPipeline, frame by frame
 * (forward kinematics, stature and scale, gaps and rest, the held power of the physiology
 * step, the face computed at most once per mechanics tick). */
#include <stdlib.h>
#include <string.h>
#if defined(__linux__) && defined(__GNUC__)
#include <sys/mman.h> /* madvise: a crowd's huge pages (MADV_HUGEPAGE needs _DEFAULT_SOURCE: CMakeLists.txt) */
#endif

#include "wd_internal.h"

#define MAX_BRIDGE_S 10.0
#define DEFAULT_EXTENT 0.893 /* engine._DEFAULT_EXTENT: joint extent of the default humanoid / stature */

const char *const wd_bone_names[WINDED_N_BONES] = {
    "Hips", "Spine", "LeftUpperLeg", "RightUpperLeg", "Chest", "LeftLowerLeg", "RightLowerLeg", "UpperChest",
    "LeftFoot", "RightFoot", "Neck", "LeftToes", "LeftShoulder", "RightToes", "RightShoulder", "Head", "LeftUpperArm",
    "RightUpperArm", "LeftEye", "RightEye", "Jaw", "LeftLowerArm", "RightLowerArm", "LeftHand", "RightHand",
    "LeftThumbProximal", "LeftIndexProximal", "LeftMiddleProximal", "LeftRingProximal", "LeftLittleProximal",
    "RightThumbProximal", "RightIndexProximal", "RightMiddleProximal", "RightRingProximal", "RightLittleProximal",
    "LeftThumbIntermediate", "LeftIndexIntermediate", "LeftMiddleIntermediate", "LeftRingIntermediate",
    "LeftLittleIntermediate", "RightThumbIntermediate", "RightIndexIntermediate", "RightMiddleIntermediate",
    "RightRingIntermediate", "RightLittleIntermediate", "LeftThumbDistal", "LeftIndexDistal", "LeftMiddleDistal",
    "LeftRingDistal", "LeftLittleDistal", "RightThumbDistal", "RightIndexDistal", "RightMiddleDistal",
    "RightRingDistal", "RightLittleDistal"};
const int wd_bone_parent[WINDED_N_BONES] = {-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 7, 9, 7, 10, 12, 14, 15, 15,
                                            15, 16, 17, 21, 22, 23, 23, 23, 23, 23, 24, 24, 24, 24, 24, 25, 26,
                                            27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44};
static const char *const ARKIT[WINDED_N_ARKIT] = {
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft", "eyeSquintLeft",
    "eyeWideLeft", "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight", "eyeLookOutRight", "eyeLookUpRight",
    "eyeSquintRight", "eyeWideRight", "jawForward", "jawLeft", "jawRight", "jawOpen", "mouthClose", "mouthFunnel",
    "mouthPucker", "mouthLeft", "mouthRight", "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft",
    "mouthFrownRight", "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthPressLeft", "mouthPressRight",
    "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft", "mouthUpperUpRight", "browDownLeft",
    "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight", "cheekPuff", "cheekSquintLeft",
    "cheekSquintRight", "noseSneerLeft", "noseSneerRight", "tongueOut"};

const char *winded_version(void) { return "1.2"; }
int winded_real_bytes(void) { return (int)sizeof(wd_real); }
const char *winded_bone_name(int id) { return id >= 0 && id < WINDED_N_BONES ? wd_bone_names[id] : NULL; }
int winded_bone_parent(int id) { return id >= 0 && id < WINDED_N_BONES ? wd_bone_parent[id] : -2; }
const char *winded_arkit_name(int i) { return i >= 0 && i < WINDED_N_ARKIT ? ARKIT[i] : NULL; }

static int lower(int c) { return c >= 'A' && c <= 'Z' ? c + 32 : c; }
int winded_bone_id(const char *name)
{
    if (!name) return -1;
    for (int i = 0; i < WINDED_N_BONES; i++) {
        const char *a = wd_bone_names[i], *b = name;
        while (*a && *b && lower(*a) == lower(*b)) { a++; b++; }
        if (!*a && !*b) return i;
    }
    return -1;
}

void winded_options_init(winded_options *o)
{
    if (!o) return;
    memset(o, 0, sizeof *o);
    o->age_years = 30.0;
    o->sex = WINDED_SEX_UNSPECIFIED;
    o->height_m = 1.75;
    o->mass_kg = 70.0;
    o->training_level = 5.0;
    o->hr_rest_bpm = o->hr_max_bpm = o->vo2max_ml_kg_min = NAN;
    for (int i = 0; i < 4; i++) o->expressiveness[i] = 1.0;
    o->heart_model = WINDED_HEART_IMPROVED;
    o->gap_s = 0.5;
}

/* Hot first: the fields a frame reads or writes come first and together (a crowd member's
 * record is ~18 KB, of which a frame touches ~2.5 KB: in a crowd larger than the caches every
 * line of it comes from memory), then the block's layout (read from its first member only), then
 * what only creation, set_loads, local poses and errors use. */
struct winded_character {
    int n, mode, lane;
    int have_expr, have_t, in_gap, have_face_tick, have_t_face;
    double scale, t_last, held_power, face_tick, t_face;
    long gaps, frames;
    double measured_hr, target_nhr, target_tau;
    wd_lanes *lanes;        /* the member's block (its own for a character alone) */
    const winded_face_model *model;
    winded_options opts;    /* gap_s per frame; the rest at the first face frame and set_* */
    wd_mech_member mm;
    wd_phys_lanes *phys;    /* the physiology of the member's block (its own for a character alone), lane `lane` */
    wd_rules_lanes *rules;  /* the same for the face's rules */
    wd_expression expr;
    winded_frame last_out;
    double last_pos[WINDED_N_BONES * 3]; /* n x 3 written per frame */
    wd_mech_params mp;
    wd_body body;
    int all_loads;          /* crowd members: the load segments are always there (one layout) */
    int bones[WINDED_N_BONES], parents[WINDED_N_BONES], child[WINDED_N_BONES], dir_ok[WINDED_N_BONES];
    double rest_dirs[WINDED_N_BONES * 3], rest_local[WINDED_N_BONES * 3], last_rot[WINDED_N_BONES * 4];
    double stature;
    double pos0[WINDED_N_BONES * 3]; /* rest pose in the world, rescaled: the body is built on it */
    char err[WINDED_ERROR_LEN];
    /* a character alone: its one lane (crowd members are allocated without it) */
    wd_lanes own;
    double own_buf[WD_LANES_BUF(1)];
    wd_phys_lanes own_phys;
    wd_rules_lanes own_rules;
};
#define MEMBER_BYTES ((offsetof(winded_character, own) + 63) / 64 * 64)
#define LINE_BYTES 64
#define ROUND_UP(x, a) (((x) + (a) - 1) / (a) * (a))
/* a block's region: its lane arrays (the state the mechanics step reads and writes last in
 * them), then its physiology and rules, which the same frame reads next */
static size_t lane_bytes(int L) { return ROUND_UP(WD_LANES_BUF(L) * sizeof(double), LINE_BYTES); }
static size_t crowd_block_bytes(int L) { return lane_bytes(L) + ROUND_UP(sizeof(wd_phys_lanes) + sizeof(wd_rules_lanes), LINE_BYTES); }

static int fail(winded_character *ch, int code, const char *fmt, const char *what, double v)
{
    if (what) wd_set_error(ch->err, sizeof ch->err, fmt, what, v);
    else wd_set_error(ch->err, sizeof ch->err, "%s", fmt);
    return code;
}

/* n: the bones (ch->n, passed so that the compiler sees that lp's n rows are the ones read:
 * writes into *ch between the caller's filling of lp and this call do not change it) */
static void fk(const winded_character *ch, int n, const double *lp, const double *lq, const double *root_p,
               const double *root_q, double *P, double *Q)
{
    static const double zero[3] = {0, 0, 0}, ident[4] = {0, 0, 0, 1};
    if (!root_p) root_p = zero;
    if (!root_q) root_q = ident;
    for (int j = 0; j < n; j++) {
        int p = ch->parents[j];
        double tx = lp[3 * j], ty = lp[3 * j + 1], tz = lp[3 * j + 2];
        const double *b = lq + 4 * j, *a = p < 0 ? root_q : Q + 4 * p, *pp = p < 0 ? root_p : P + 3 * p;
        double ax = a[0], ay = a[1], az = a[2], aw = a[3];
        double cx = 2.0 * (ay * tz - az * ty), cy = 2.0 * (az * tx - ax * tz), cz = 2.0 * (ax * ty - ay * tx);
        P[3 * j] = pp[0] + tx + aw * cx + (ay * cz - az * cy);
        P[3 * j + 1] = pp[1] + ty + aw * cy + (az * cx - ax * cz);
        P[3 * j + 2] = pp[2] + tz + aw * cz + (ax * cy - ay * cx);
        wd_quat_mul(a, b, Q + 4 * j);
    }
}

static int check_options(const winded_options *o, char *err, size_t n)
{
    for (int i = 0; i < 4; i++)
        if (!(o->expressiveness[i] >= 0 && o->expressiveness[i] <= 5))
            return wd_set_error(err, n, "expressiveness[%d] must be 0-5, got %g", i, o->expressiveness[i]), WINDED_ERR_ARGUMENT;
    const double loads[3] = {o->load_left_kg, o->load_right_kg, o->load_back_kg};
    static const char *names[3] = {"load_left_kg", "load_right_kg", "load_back_kg"};
    for (int i = 0; i < 3; i++)
        if (!(loads[i] >= 0 && loads[i] <= 200))
            return wd_set_error(err, n, "%s must be 0-200 kg, got %g", names[i], loads[i]), WINDED_ERR_ARGUMENT;
    if (!(o->gap_s > 0 && o->gap_s <= 3600)) return wd_set_error(err, n, "gap_s must be in (0, 3600] s, got %g", o->gap_s), WINDED_ERR_ARGUMENT;
    return WINDED_OK;
}

/* lanes NULL: a character alone (its own lane); else a crowd member in lane `lane` of `lanes`
 * and `phys`, `rules` (ch is then MEMBER_BYTES long) */
static int init_character(winded_character *ch, const winded_options *opts, int n_bones, const int *bones,
                          const double *rest_m, int mode, const winded_face_model *model, wd_lanes *lanes,
                          wd_phys_lanes *phys, wd_rules_lanes *rules, int lane, char *err, size_t errn)
{
    memset(ch, 0, lanes ? MEMBER_BYTES : sizeof *ch);
    if (!opts || !bones || !rest_m) return wd_set_error(err, errn, "options, bones and rest_m must not be NULL"), WINDED_ERR_ARGUMENT;
    if (n_bones < 1 || n_bones > WINDED_N_BONES) return wd_set_error(err, errn, "n_bones must be 1-%d, got %d", WINDED_N_BONES, n_bones), WINDED_ERR_ARGUMENT;
    if (mode != WINDED_POSE_LOCAL && mode != WINDED_POSE_WORLD) return wd_set_error(err, errn, "mode must be 0 (local) or 1 (world), got %d", mode), WINDED_ERR_ARGUMENT;
    if (bones[0] != 0) return wd_set_error(err, errn, "bones[0] must be Hips (id 0), got %d", bones[0]), WINDED_ERR_ARGUMENT;
    for (int i = 1; i < n_bones; i++)
        if (bones[i] <= bones[i - 1] || bones[i] >= WINDED_N_BONES)
            return wd_set_error(err, errn, "bones[%d] = %d: ids must be strictly increasing and below %d (winded_bone_id order)", i, bones[i], WINDED_N_BONES), WINDED_ERR_ARGUMENT;
    for (int i = 0; i < 3 * n_bones; i++)
        if (!isfinite(rest_m[i])) return wd_set_error(err, errn, "rest_m[%d] (bone %s) is not finite", i, wd_bone_names[bones[i / 3]]), WINDED_ERR_ARGUMENT;
    wd_heart_params hp; /* into the block's phys lanes (wd_phys_lane_init): a frame reads them there */
    int rc = wd_heart_params_init(&hp, opts, err, errn);
    if (rc) return rc;
    if ((rc = check_options(opts, err, errn))) return rc;
    ch->opts = *opts;
    ch->n = n_bones;
    ch->mode = mode;
    ch->model = model;
    memcpy(ch->bones, bones, (size_t)n_bones * sizeof(int));
    for (int i = 0; i < n_bones; i++) { /* nearest present ancestor (vmc.present_parents) */
        int p = wd_bone_parent[bones[i]], pi = -1;
        while (p >= 0 && pi < 0) {
            for (int k = 0; k < i; k++) if (bones[k] == p) pi = k;
            if (pi < 0) p = wd_bone_parent[p];
        }
        ch->parents[i] = pi;
    }
    double pos0[WINDED_N_BONES * 3], rot0[WINDED_N_BONES * 4];
    for (int i = 0; i < n_bones; i++) { rot0[4 * i] = rot0[4 * i + 1] = rot0[4 * i + 2] = 0; rot0[4 * i + 3] = 1; }
    if (mode == WINDED_POSE_LOCAL) {
        memcpy(ch->rest_local, rest_m, (size_t)n_bones * 3 * sizeof(double));
        fk(ch, n_bones, ch->rest_local, rot0, NULL, NULL, pos0, ch->last_rot);
        memcpy(ch->last_rot, rot0, (size_t)n_bones * 4 * sizeof(double));
    } else {
        memcpy(pos0, rest_m, (size_t)n_bones * 3 * sizeof(double));
        for (int j = 0; j < n_bones; j++) ch->child[j] = -1;
        for (int j = n_bones - 1; j >= 0; j--) if (ch->parents[j] >= 0) ch->child[ch->parents[j]] = j;
        for (int j = 0; j < n_bones; j++) {
            double *d = ch->rest_dirs + 3 * j;
            d[0] = d[1] = d[2] = 0;
            ch->dir_ok[j] = 0;
            if (ch->child[j] < 0) continue;
            for (int c = 0; c < 3; c++) d[c] = pos0[3 * ch->child[j] + c] - pos0[3 * j + c];
            double nn = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            ch->dir_ok[j] = nn > 1e-6;
            if (ch->dir_ok[j]) for (int c = 0; c < 3; c++) d[c] /= nn;
        }
    }
    double ymin = INFINITY, ymax = -INFINITY;
    for (int i = 0; i < n_bones; i++) { ymin = wd_fmin(ymin, pos0[3 * i + 1]); ymax = wd_fmax(ymax, pos0[3 * i + 1]); }
    ch->stature = (ymax - ymin) / DEFAULT_EXTENT;
    ch->scale = 1.0;
    if (opts->height_given && ch->stature > 0.3) ch->scale = opts->height_m / ch->stature;
    for (int i = 0; i < 3 * n_bones; i++) pos0[i] *= ch->scale;
    memcpy(ch->pos0, pos0, sizeof ch->pos0);
    double loads[3] = {opts->load_left_kg, opts->load_right_kg, opts->load_back_kg};
    ch->all_loads = lanes != NULL;
    rc = wd_body_build(&ch->body, n_bones, bones, ch->parents, pos0, opts->sex, opts->mass_kg, loads, ch->all_loads,
                       err, errn);
    if (rc) return rc;
    if (!lanes) {
        wd_lanes_init(&ch->own, 1, ch->own_buf);
        lanes = &ch->own;
        phys = &ch->own_phys;
        rules = &ch->own_rules;
        lane = 0;
    }
    ch->phys = phys;
    ch->rules = rules;
    ch->lanes = lanes;
    ch->lane = lane;
    wd_mech_params_init(&ch->mp, &ch->body, 6.0, 1.0, 120.0, MAX_BRIDGE_S);
    wd_mech_member_init(&ch->mm, ch->lanes, ch->lane, &ch->body);
    wd_phys_lane_init(ch->phys, lane, &hp);
    ch->measured_hr = ch->target_nhr = ch->target_tau = NAN;
    return WINDED_OK;
}

int winded_character_create(const winded_options *opts, int n_bones, const int *bones, const double *rest_m,
                            int mode, const winded_face_model *model, winded_character **out, char *err,
                            size_t err_len)
{
    if (!out) return wd_set_error(err, err_len, "out must not be NULL"), WINDED_ERR_ARGUMENT;
    *out = NULL;
    winded_character *ch = malloc(sizeof *ch);
    if (!ch) return wd_set_error(err, err_len, "out of memory"), WINDED_ERR_ARGUMENT;
    int rc = init_character(ch, opts, n_bones, bones, rest_m, mode, model, NULL, NULL, NULL, 0, err, err_len);
    if (rc) { free(ch); return rc; }
    *out = ch;
    return WINDED_OK;
}

void winded_character_destroy(winded_character *ch) { free(ch); }
const char *winded_character_error(const winded_character *ch) { return ch ? ch->err : "NULL handle"; }

int winded_character_info(const winded_character *ch, winded_info *info)
{
    if (!ch || !info) return WINDED_ERR_ARGUMENT;
    info->n_bones = ch->n;
    info->n_segments = ch->mm.n_seg_used;
    info->stature_estimate_m = ch->stature;
    info->scale = ch->scale;
    info->body_mass_kg = ch->body.body_mass;
    info->displaced_mass_kg = ch->body.total_mass;
    info->frames = ch->frames;
    info->gaps = ch->gaps;
    info->rejected_frames = ch->mm.rejected;
    info->in_gap = ch->in_gap;
    info->t_last_s = ch->have_t ? ch->t_last : NAN;
    /* a crowd member: its block without the lane of a character alone, and its lane in the crowd's block */
    info->bytes = ch->lanes == &ch->own ? sizeof *ch : MEMBER_BYTES + crowd_block_bytes(WD_LANES) / WD_LANES;
    return WINDED_OK;
}

/* the frame's physiology and mechanics fields (the face's are set by the caller) */
static void frame_body(double t, int fired, const wd_mech_frame *mech, const wd_phys_frames *pf, int l, int at_rest,
                       winded_frame *o)
{
    o->t_s = t;
    o->fired = fired;
    o->at_rest = at_rest;
    o->nhr = pf->nhr[l];
    o->hr_bpm = pf->hr_bpm[l];
    o->vo2_ml_kg_min = pf->vo2[l];
    o->respiration_rate_bpm = pf->resp_bpm[l];
    o->fatigue = pf->fatigue[l];
    o->epoc_ml_kg = pf->epoc[l];
    o->energy_kcal = pf->energy[l];
    o->power_w_per_kg = mech->power_w_per_kg;
    o->power_w = mech->power_w;
    o->work_j = mech->work_j;
}

static void frame_face(const double *comps, double puff, double gulp, double breath, winded_frame *o)
{
    memcpy(o->components, comps, 4 * sizeof(double));
    o->breath_puff = puff;
    o->gulp = gulp;
    o->breath_cycle = breath;
}

/* n members' frames to the host: their last_out without the ARKit weights, which are a function
 * of the face fields, computed here over the lanes (last_out's arkit is never written: a member
 * keeps no copy of them) */
WD_INLINE void frame_out(const winded_frame *f, winded_frame *o)
{
    memcpy(o, f, offsetof(winded_frame, arkit));
    memcpy(&o->breath_puff, &f->breath_puff, sizeof(winded_frame) - offsetof(winded_frame, breath_puff));
}
WD_INLINE void frames_out(int n, const winded_frame *const *f, winded_frame *const *o)
{
    if (n == 1) { /* one character: no lanes to gather */
        if (o[0]) {
            frame_out(f[0], o[0]);
            wd_to_arkit(f[0]->components, f[0]->breath_puff, f[0]->gulp, f[0]->breath_cycle, o[0]->arkit);
        }
        return;
    }
    double c[4][WD_LANES], puff[WD_LANES], gulp[WD_LANES], breath[WD_LANES], *arkit[WD_LANES];
    int k = 0;
    for (int l = 0; l < n; l++) {
        if (!o[l]) continue;
        frame_out(f[l], o[l]);
        for (int i = 0; i < 4; i++) c[i][k] = f[l]->components[i];
        puff[k] = f[l]->breath_puff;
        gulp[k] = f[l]->gulp;
        breath[k] = f[l]->breath_cycle;
        arkit[k++] = o[l]->arkit;
    }
    if (k) wd_arkit_lanes(k, (const double (*)[WD_LANES])c, puff, gulp, breath, arkit);
}

/* One frame's physiology and face for n members in consecutive lanes of one block (a block's,
 * or one character), all at time t (a crowd's frame has one time), each with its mechanics frame
 * mech[k]: the heart step and the physiology frame run in place on the block's lanes, the face
 * as lane kernels over the members that take it; the per-member decisions (a first frame, the
 * face held while the mechanics tick has not moved) stay per member.  The frame goes to each
 * member's last_out. */
WD_INLINE void advance_lanes(int n, winded_character *const *chs, double t, const wd_mech_frame *const *mech,
                             int at_rest)
{
    if (n < 1) return;
    wd_phys_lanes *ph = chs[0]->phys;
    const int l0 = chs[0]->lane, l1 = l0 + n;
    /* the inputs at [l] for l0 <= l < l1 only (the kernels read no other lane); a member that does
     * not step computes on zeros and drops the result */
    double on[WD_LANES], power[WD_LANES], dts[WD_LANES], obs[WD_LANES], gain[WD_LANES];
    int n_step = 0;
    for (int k = 0; k < n; k++) {
        winded_character *ch = chs[k];
        const int l = l0 + k;
        on[l] = power[l] = dts[l] = obs[l] = gain[l] = 0.0;
        if (!ch->have_t) continue;
        double dt = t - ch->t_last, o = NAN, g = NAN;
        if (!isnan(ch->measured_hr)) o = (ch->measured_hr - ph->hr_rest[l]) / (ph->hr_max[l] - ph->hr_rest[l]);
        else if (!isnan(ch->target_nhr)) { o = ch->target_nhr; g = -expm1(-dt / ch->target_tau); }
        on[l] = 1.0;
        power[l] = ch->held_power;
        dts[l] = dt;
        obs[l] = o;
        gain[l] = g;
        n_step++;
    }
    if (n_step) wd_heart_step_lanes(ph, l0, l1, on, power, dts, obs, gain);
    wd_phys_frames pf;
    wd_phys_frame_lanes(ph, l0, l1, &pf);
    for (int k = 0; k < n; k++) chs[k]->held_power = mech[k]->power_w_per_kg;
    /* the face: the members whose mechanics tick moved (or that rest); inputs at their lanes */
    static const double zeros[4] = {0, 0, 0, 0};
    wd_expression *xs[WD_LANES];
    double pw[WD_LANES], reg[WD_LANES][4], work[WD_LANES], dtf[WD_LANES];
    wd_expr_frame ef[WD_LANES], *efp[WD_LANES];
    int n_face = 0;
    for (int k = 0; k < n; k++) {
        winded_character *ch = chs[k];
        const wd_mech_frame *m = mech[k];
        const int l = l0 + k;
        xs[l] = NULL;
        pw[l] = work[l] = dtf[l] = reg[l][0] = reg[l][1] = reg[l][2] = reg[l][3] = 0.0;
        efp[l] = NULL;
        if (!ch->have_expr) {
            if (!ch->have_t) {
                ch->t_last = t;
                ch->have_t = 1;
                frame_body(t, 0, m, &pf, l, at_rest, &ch->last_out);
                frame_face(zeros, 0, 0, 0, &ch->last_out);
                continue;
            }
            double dtn = wd_clip(wd_fmax(t - ch->t_last, ch->mp.dt), 1.0 / 240, 1.0 / 15);
            wd_expression_init(&ch->expr, &ch->opts, ch->body.body_mass, ch->body.total_mass, dtn, ch->model, ch->rules,
                               ch->lane);
            ch->have_expr = 1;
        }
        if (!at_rest && ch->have_face_tick && m->t_s == ch->face_tick) { /* the face of the last frame */
            ch->t_last = t;
            frame_body(t, 0, m, &pf, l, 0, &ch->last_out);
            continue;
        }
        xs[l] = &ch->expr;
        pw[l] = m->power_w;
        memcpy(reg[l], m->regions, sizeof reg[l]);
        work[l] = m->work_j;
        dtf[l] = t - (ch->have_t_face ? ch->t_face : ch->t_last);
        efp[l] = &ef[l];
        n_face++;
    }
    if (!n_face) return;
    wd_expression_push_lanes(l0, l1, xs, pw, (const double (*)[4])reg, work, pf.nhr, pf.resp_bpm, pf.epoc, dtf, efp);
    for (int k = 0; k < n; k++) {
        const int l = l0 + k;
        if (!xs[l]) continue;
        winded_character *ch = chs[k];
        ch->face_tick = mech[k]->t_s;
        ch->have_face_tick = 1;
        ch->t_face = t;
        ch->have_t_face = 1;
        ch->t_last = t;
        frame_body(t, ef[l].fired, mech[k], &pf, l, at_rest, &ch->last_out);
        frame_face(ef[l].comps, ef[l].puff, ef[l].gulp, ef[l].breath, &ch->last_out);
    }
}

static void advance(winded_character *ch, double t, const wd_mech_frame *mech, int at_rest)
{
    advance_lanes(1, &ch, t, &mech, at_rest);
}

static void rest_until(winded_character *ch, double t)
{
    if (!ch->in_gap) { ch->gaps++; ch->in_gap = 1; }
    ch->held_power = 0.0;
    while (ch->have_t && t - ch->t_last > 1e-4) {
        double remaining = t - ch->t_last, step_s;
        if (remaining > 10.0) step_s = wd_fmin(wd_fmax(remaining - 10.0, 1.0 / 30), 59.0);
        else step_s = wd_fmin(remaining, 1.0 / 30);
        if (remaining - step_s < 1e-4) step_s = remaining;
        double tt = ch->t_last + step_s;
        wd_mech_frame rest = {0.0, 0.0, 0.0, {0, 0, 0, 0}, tt};
        advance(ch, tt, &rest, 1);
    }
}

static int check_time(winded_character *ch, double t)
{
    if (!isfinite(t)) return fail(ch, WINDED_ERR_INPUT, "frame time %s is not finite", "t_s", t);
    if (ch->have_t && t - ch->t_last < 1e-4) {
        wd_set_error(ch->err, sizeof ch->err, "frame time %.6f s does not follow %.6f s by 0.1 ms or more", t, ch->t_last);
        return WINDED_ERR_INPUT;
    }
    return WINDED_OK;
}

/* a pushed frame before the mechanics: a gap rests the body and restarts the mechanics */
static void before_mech(winded_character *ch, const double *pos, double t, int gap)
{
    if (ch->have_t) {
        double dt = t - ch->t_last;
        int g = gap < 0 ? dt > ch->opts.gap_s : gap;
        if (ch->in_gap || g || dt > MAX_BRIDGE_S) {
            rest_until(ch, t - 1.0 / 60);
            ch->held_power = 0.0;
            wd_mech_member_reset(&ch->mm);
            ch->in_gap = 0;
        }
    }
    if (pos) memcpy(ch->last_pos, pos, (size_t)ch->n * 3 * sizeof(double));
}

/* after the mechanics of a block (or of one character): the n members' physiology and faces */
WD_INLINE void after_mech_lanes(int n, winded_character *const *chs, double t, const wd_mech_frame *const *mech,
                                winded_frame *const *out)
{
    advance_lanes(n, chs, t, mech, 0);
    const winded_frame *last[WD_LANES];
    for (int l = 0; l < n; l++) {
        chs[l]->frames++;
        last[l] = &chs[l]->last_out;
    }
    frames_out(n, last, out);
}

static void after_mech(winded_character *ch, double t, const wd_mech_frame *mech, winded_frame *out)
{
    after_mech_lanes(1, &ch, t, &mech, &out);
}


static const wd_mech_params *mech_params(winded_character *ch);

static int push_world_scaled(winded_character *ch, const double *pos, const double *rot, double t, int gap,
                             winded_frame *out)
{
    wd_mech_member *mem[WD_LANES] = {NULL};
    const double *P[WD_LANES] = {NULL}, *Q[WD_LANES] = {NULL};
    wd_mech_frame mech[WD_LANES];
    before_mech(ch, pos, t, gap);
    mem[ch->lane] = &ch->mm;
    P[ch->lane] = pos;
    Q[ch->lane] = rot;
    wd_mech_push(mech_params(ch), ch->lanes, mem, P, Q, t, mech);
    after_mech(ch, t, &mech[ch->lane], out);
    return WINDED_OK;
}

/* no NaN or infinity among n values.  First their plain sum in 16 partial sums (4 AVX2
 * registers, one addition per 4 values, in any order; the last 16 values as one more block that
 * overlaps the one before: adding a value twice changes nothing here): a NaN or an infinity
 * among them makes the sum NaN or infinite, so a finite sum proves them all finite.  A sum that
 * is not (that, or finite values overflowing), and fewer than 16 values, are settled exactly:
 * v * 0 is 0 for a finite v and NaN otherwise (AVX2 where the CPU has it).  The sums start at
 * 0 (started from the last block's values, gcc copied them through the stack: ~40 instructions
 * a call) */
WD_INLINE void sum16(const double *v, size_t n, double acc[16]) /* n >= 16 */
{
    size_t i = 0;
    for (; i + 16 <= n; i += 16)
        for (int k = 0; k < 16; k++) acc[k] += v[i + k];
    if (i < n)
        for (int k = 0; k < 16; k++) acc[k] += v[n - 16 + k];
}
WD_INLINE int sum16_finite(double acc[16])
{
    for (int k = 0; k < 8; k++) acc[k] += acc[k + 8];
    for (int k = 0; k < 4; k++) acc[k] += acc[k + 4];
    double z = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    return z - z == 0.0;
}
WD_CLONES static int all_finite(const double *v, size_t n)
{
    if (n >= 16) {
        double acc[16] = {0};
        sum16(v, n, acc);
        if (sum16_finite(acc)) return 1;
    }
    double z = 0.0;
    WD_SIMD_REDUCE(+ : z)
    for (size_t i = 0; i < n; i++) z += v[i] * 0.0;
    return z == 0.0;
}
/* all_finite of both a (na values) and b (nb) in one pass and one reduction (a frame's positions
 * and rotations); 0 when the sums say nothing (then all_finite of each tells) */
WD_CLONES static int all_finite_pair(const double *a, size_t na, const double *b, size_t nb)
{
    if (na < 16 || nb < 16) return 0;
    double acc[16] = {0};
    sum16(a, na, acc);
    sum16(b, nb, acc);
    return sum16_finite(acc);
}

static int finite_rows(const double *v, int n, int w, int allow_nan_rows, int *bad)
{
    for (int i = 0; i < n; i++) {
        int nan_row = isnan(v[w * i]);
        for (int c = 0; c < w; c++) {
            double x = v[w * i + c];
            if (nan_row && allow_nan_rows) { if (!isnan(x)) { *bad = i; return 0; } continue; }
            if (!isfinite(x)) { *bad = i; return 0; }
        }
    }
    return 1;
}

/* checks a world frame and makes its complete rotations and rescaled positions: *Pu and *Qu
 * point to them (the host's arrays when they need no change, else P and Q); no state changes.
 * pos_finite, rot_finite: the caller found every position, every rotation value finite (a crowd
 * block's, at once; apart, so that rotations left out (NaN rows) do not make every member check
 * its positions again).  Inline: a crowd member's call, with the block's poses checked, is a few
 * tests (-26 a member) */
WD_INLINE int prepare_world(winded_character *ch, const double *pos, const double *rot, double t_s, int pos_finite,
                            int rot_finite, double *P, double *Q, const double **Pu, const double **Qu)
{
    if (!pos) return fail(ch, WINDED_ERR_ARGUMENT, "positions must not be NULL", NULL, 0);
    if (ch->mode != WINDED_POSE_WORLD) return fail(ch, WINDED_ERR_STATE, "push_world on a character created for local poses (mode 0)", NULL, 0);
    int rc = check_time(ch, t_s), bad = -1;
    if (rc) return rc;
    if (rot && !pos_finite && !rot_finite && all_finite_pair(pos, 3 * (size_t)ch->n, rot, 4 * (size_t)ch->n))
        pos_finite = rot_finite = 1;
    int n = ch->n, rot_full = rot && (rot_finite || all_finite(rot, 4 * (size_t)n));
    if (!pos_finite && !all_finite(pos, 3 * (size_t)n) && !finite_rows(pos, ch->n, 3, 0, &bad)) { wd_set_error(ch->err, sizeof ch->err, "position of bone %s is not finite", wd_bone_names[ch->bones[bad]]); return WINDED_ERR_INPUT; }
    if (rot && !rot_full && !finite_rows(rot, ch->n, 4, 1, &bad)) { wd_set_error(ch->err, sizeof ch->err, "rotation of bone %s is not finite (a row of NaN means: not given)", wd_bone_names[ch->bones[bad]]); return WINDED_ERR_INPUT; }
    *Qu = rot_full ? rot : Q;
    *Pu = ch->scale == 1.0 ? pos : P;
    for (int j = 0; j < n && !rot_full; j++) {
        const double *r = rot ? rot + 4 * j : NULL;
        if (r && !isnan(r[0])) { memcpy(Q + 4 * j, r, 4 * sizeof(double)); continue; }
        double *q = Q + 4 * j;
        q[0] = q[1] = q[2] = 0;
        q[3] = 1;
        if (!ch->dir_ok[j]) continue;
        const double *p0 = pos + 3 * j, *p1 = pos + 3 * ch->child[j];
        double b[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
        double nb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
        if (!(nb > 1e-6)) continue;
        for (int c = 0; c < 3; c++) b[c] /= nb;
        const double *a = ch->rest_dirs + 3 * j;
        double v[4] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0],
                       1.0 + (a[0] * b[0] + a[1] * b[1] + a[2] * b[2])};
        double nq = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3]);
        if (nq < 1e-9) { /* opposite: any perpendicular axis, 180 degrees */
            double x[3] = {1, 0, 0}, y[3] = {0, 1, 0}, pp[3];
            pp[0] = a[1] * x[2] - a[2] * x[1]; pp[1] = a[2] * x[0] - a[0] * x[2]; pp[2] = a[0] * x[1] - a[1] * x[0];
            if (sqrt(pp[0] * pp[0] + pp[1] * pp[1] + pp[2] * pp[2]) < 1e-6) {
                pp[0] = a[1] * y[2] - a[2] * y[1]; pp[1] = a[2] * y[0] - a[0] * y[2]; pp[2] = a[0] * y[1] - a[1] * y[0];
            }
            double np_ = sqrt(pp[0] * pp[0] + pp[1] * pp[1] + pp[2] * pp[2]);
            v[0] = pp[0] / np_; v[1] = pp[1] / np_; v[2] = pp[2] / np_; v[3] = 0.0;
            nq = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3]);
        }
        for (int c = 0; c < 4; c++) q[c] = v[c] / nq;
    }
    if (ch->scale != 1.0)
        for (int i = 0; i < 3 * n; i++) P[i] = pos[i] * ch->scale;
    return WINDED_OK;
}

int winded_character_push_world(winded_character *ch, const double *pos, const double *rot, double t_s, int gap,
                                winded_frame *out)
{
    if (!ch) return WINDED_ERR_ARGUMENT;
    double P[WINDED_N_BONES * 3], Q[WINDED_N_BONES * 4];
    const double *Pu, *Qu;
    int rc = prepare_world(ch, pos, rot, t_s, 0, 0, P, Q, &Pu, &Qu);
    return rc ? rc : push_world_scaled(ch, Pu, Qu, t_s, gap, out);
}

int winded_character_push_local(winded_character *ch, const double *local_pos, const double *local_rot,
                                const double *root_pos, const double *root_rot, double t_s, int gap,
                                winded_frame *out)
{
    if (!ch) return WINDED_ERR_ARGUMENT;
    if (!local_rot) return fail(ch, WINDED_ERR_ARGUMENT, "local rotations must not be NULL", NULL, 0);
    if (ch->mode != WINDED_POSE_LOCAL) return fail(ch, WINDED_ERR_STATE, "push_local on a character created for world poses (mode 1)", NULL, 0);
    int rc = check_time(ch, t_s), bad = -1;
    if (rc) return rc;
    if (!finite_rows(local_rot, ch->n, 4, 1, &bad)) { wd_set_error(ch->err, sizeof ch->err, "local rotation of bone %s is not finite (a row of NaN means: hold the last one)", wd_bone_names[ch->bones[bad]]); return WINDED_ERR_INPUT; }
    if (local_pos && !finite_rows(local_pos, ch->n, 3, 1, &bad)) { wd_set_error(ch->err, sizeof ch->err, "local position of bone %s is not finite (a row of NaN means: the rest offset)", wd_bone_names[ch->bones[bad]]); return WINDED_ERR_INPUT; }
    if (root_pos && !(isfinite(root_pos[0]) && isfinite(root_pos[1]) && isfinite(root_pos[2]))) return fail(ch, WINDED_ERR_INPUT, "root position is not finite", NULL, 0);
    if (root_rot && !(isfinite(root_rot[0]) && isfinite(root_rot[1]) && isfinite(root_rot[2]) && isfinite(root_rot[3]))) return fail(ch, WINDED_ERR_INPUT, "root rotation is not finite", NULL, 0);
    int n = ch->n;
    double lp[WINDED_N_BONES * 3], P[WINDED_N_BONES * 3], Q[WINDED_N_BONES * 4];
    int j = 0;
    do { /* n >= 1 (create checks it): written so, gcc -O3 sees that lp is set before fk reads it */
        const double *src = local_pos && !isnan(local_pos[3 * j]) ? local_pos + 3 * j : ch->rest_local + 3 * j;
        memcpy(lp + 3 * j, src, 3 * sizeof(double));
        if (!isnan(local_rot[4 * j])) memcpy(ch->last_rot + 4 * j, local_rot + 4 * j, 4 * sizeof(double));
    } while (++j < n);
    fk(ch, n, lp, ch->last_rot, root_pos, root_rot, P, Q);
    for (int i = 0; i < 3 * n; i++) {
        if (ch->scale != 1.0) P[i] *= ch->scale;
        if (!isfinite(P[i])) return fail(ch, WINDED_ERR_INPUT, "non-finite pose after forward kinematics", NULL, 0);
    }
    return push_world_scaled(ch, P, Q, t_s, gap, out);
}

int winded_character_idle(winded_character *ch, double t_s, winded_frame *out)
{
    if (!ch) return WINDED_ERR_ARGUMENT;
    if (!ch->have_t) return fail(ch, WINDED_ERR_STATE, "idle() before any frame", NULL, 0);
    if (!isfinite(t_s)) return fail(ch, WINDED_ERR_INPUT, "idle time %s is not finite", "t_s", t_s);
    if (!ch->in_gap) { ch->in_gap = 1; ch->gaps++; }
    rest_until(ch, t_s);
    const winded_frame *last = &ch->last_out;
    frames_out(1, &last, &out);
    return WINDED_OK;
}

int winded_character_joints(const winded_character *ch, double *out, int n_out)
{
    if (!ch || !out || n_out < 3 * ch->n) return WINDED_ERR_ARGUMENT;
    memcpy(out, ch->last_pos, (size_t)ch->n * 3 * sizeof(double));
    return WINDED_OK;
}

int winded_character_set_expressiveness(winded_character *ch, const double e[4])
{
    if (!ch) return WINDED_ERR_ARGUMENT;
    if (!e) return fail(ch, WINDED_ERR_ARGUMENT, "expressiveness must not be NULL", NULL, 0);
    for (int i = 0; i < 4; i++)
        if (!(e[i] >= 0 && e[i] <= 5)) {
            wd_set_error(ch->err, sizeof ch->err, "expressiveness[%d] must be 0-5, got %g", i, e[i]);
            return WINDED_ERR_ARGUMENT;
        }
    memcpy(ch->opts.expressiveness, e, 4 * sizeof(double));
    memcpy(ch->expr.expr, e, 4 * sizeof(double));
    return WINDED_OK;
}

static void own_geometry(winded_character *ch);
static void loads_changed(winded_character *ch);

int winded_character_set_loads(winded_character *ch, double left_kg, double right_kg, double back_kg)
{
    if (!ch) return WINDED_ERR_ARGUMENT;
    double loads[3] = {left_kg, right_kg, back_kg};
    static const char *names[3] = {"left-hand load", "right-hand load", "back load"};
    for (int i = 0; i < 3; i++)
        if (!(loads[i] >= 0 && loads[i] <= 200)) {
            wd_set_error(ch->err, sizeof ch->err, "%s must be 0-200 kg, got %g", names[i], loads[i]);
            return WINDED_ERR_ARGUMENT;
        }
    wd_body body;
    char err[WINDED_ERROR_LEN];
    int rc = wd_body_build(&body, ch->n, ch->bones, ch->parents, ch->pos0, ch->opts.sex, ch->opts.mass_kg, loads,
                           ch->all_loads, err, sizeof err);
    if (rc) { wd_set_error(ch->err, sizeof ch->err, "%s", err); return rc; }
    /* the segments change: the mechanics restart at the next frame (as after a gap, without the
     * rest), the physiology and the face carry on with the new displaced mass */
    long rejected = ch->mm.rejected;
    ch->body = body;
    wd_mech_params_init(&ch->mp, &ch->body, 6.0, 1.0, 120.0, MAX_BRIDGE_S);
    own_geometry(ch);
    wd_mech_member_init(&ch->mm, ch->lanes, ch->lane, &ch->body); /* crowd members: the same layout (all_loads) */
    ch->mm.rejected = rejected;
    loads_changed(ch);
    ch->opts.load_left_kg = left_kg;
    ch->opts.load_right_kg = right_kg;
    ch->opts.load_back_kg = back_kg;
    if (ch->have_expr) ch->rules->displaced_mass[ch->lane] = wd_fmax(ch->body.total_mass, ch->body.body_mass);
    return WINDED_OK;
}

int winded_character_set_measured_hr(winded_character *ch, double hr_bpm)
{
    if (!ch) return WINDED_ERR_ARGUMENT;
    if (!isnan(hr_bpm) && !(hr_bpm >= 20 && hr_bpm <= 260)) { wd_set_error(ch->err, sizeof ch->err, "measured HR must be 20-260 bpm or NaN, got %g", hr_bpm); return WINDED_ERR_ARGUMENT; }
    ch->measured_hr = hr_bpm;
    return WINDED_OK;
}

int winded_character_set_nhr_target(winded_character *ch, double nhr, double tau_s)
{
    if (!ch) return WINDED_ERR_ARGUMENT;
    if (!isnan(nhr) && !(nhr >= 0 && nhr <= 1)) { wd_set_error(ch->err, sizeof ch->err, "NHR target must be 0-1 or NaN, got %g", nhr); return WINDED_ERR_ARGUMENT; }
    if (!isnan(nhr) && !(tau_s > 0 && tau_s <= 1e4)) { wd_set_error(ch->err, sizeof ch->err, "tau_s must be in (0, 10000] s, got %g", tau_s); return WINDED_ERR_ARGUMENT; }
    ch->target_nhr = nhr;
    ch->target_tau = tau_s;
    return WINDED_OK;
}

/* ================================================================ crowd
 * Members live in blocks of WD_LANES lanes; members of a block share one segment layout (the
 * body's joints and weights structure; masses, inertias and geometry are per lane), so one
 * call steps a block's mechanics with the lanes in SIMD registers.  Members with another
 * layout (a different skeleton scale can change which joint ends a hand) open their own block.
 *
 * Placement.  A crowd larger than the caches streams every line a frame touches from memory
 * (N = 10,000: ~40 % of the frame's time; 11.6 KB per member-frame before what follows, 7.3 KB
 * with it: docs/runtime.md, "Thread-safety and memory"), so:
 * - the members' records and the blocks are one allocation, aligned to cache lines (to 2 MB,
 *   with transparent huge pages asked for, on Linux when it is that large: the frame's lines are
 *   spread over more pages than the TLB holds), the blocks in the order they are stepped, each
 *   one region: its lane arrays (the per-frame state together, wd_lanes_init), then its
 *   physiology's and rules' lanes (crowd_block_bytes);
 * - the blocks share one x (the segment state of the frame being stepped: scratch, rewritten by
 *   every block's push before it is read);
 * - a run of blocks whose geometry (masses, inertias, CoM weights, offsets, frames) is the same,
 *   bit for bit (members of one body: the same sex, mass, stature and loads), reads one copy of
 *   it, which stays in the caches; set_loads gives a block its own arrays back before it writes;
 * - a block steps its segments up to the last with mass in one of its lanes (seg_count);
 * - from 4 MB on, the mechanics kernel prefetches the lines the block's face reads next
 *   (crowd_prefetch).
 * Only where bytes are read changes, never a value: members still equal characters alone. */
typedef struct {
    double *cw, *offset, *frame_q, *mass_w; /* S*WD_MAX_K, S*3, S*4, S values per lane */
    wd_real *mass, *inertia;                /* S, S*3 */
} lane_geom;
#define GEOM_DOUBLES(L) ((size_t)(L) * WD_MAX_SEG * (WD_MAX_K + 3 + 4 + 1))
#define GEOM_REALS(L) ((size_t)(L) * WD_MAX_SEG * (1 + 3))
#define GEOM_BYTES(L) (GEOM_DOUBLES(L) * sizeof(double) + GEOM_REALS(L) * sizeof(wd_real))

#define PF_MEMBER_LINES 40 /* at most 36 (21 Hampel rows) */

typedef struct {
    int n, member[WD_LANES];
    wd_lanes lanes;
    double *buf;        /* its lane arrays, then phys and rules: in the crowd's allocation, or (buf_own) their own */
    int buf_own, shares_prev;
    lane_geom home;     /* its geometry arrays in buf (lanes' point to a shared copy while shared) */
    wd_mech_params mp;  /* its first member's, with S the block's segments (seg_count) */
    const struct winded_crowd *crowd;
    wd_phys_lanes *phys; /* the members' physiology and rules, lane l: member[l] (after its lane arrays) */
    wd_rules_lanes *rules;
} crowd_block;

struct winded_crowd {
    int n, n_bones, n_blocks;
    unsigned char *members; /* n x MEMBER_BYTES */
    crowd_block *blocks;
    double *scratch;        /* WD_LANES x n_bones x 7: one block's prepared poses */
    wd_real *x;             /* every block's x */
    void *mem;              /* the one allocation: members, x, blocks' lane arrays */
    unsigned char *pool, *pool_end; /* its part not yet given to a block */
    void *geom;             /* the shared geometry copies */
    /* prefetch (crowd_prefetch): on for a crowd larger than the caches; the lines of a member's
     * record read after the mechanics (offsets in lines from its start, for pf_rows Hampel rows) */
    int pf_on, pf_rows, n_pf_off;
    unsigned short pf_off[PF_MEMBER_LINES];
    wd_prefetch pf;
    char err[WINDED_ERROR_LEN];
};

static lane_geom geom_of(const wd_lanes *ln)
{
    lane_geom g = {ln->cw, ln->offset, ln->frame_q, ln->mass_w, ln->mass, ln->inertia};
    return g;
}

static void geom_point(wd_lanes *ln, const lane_geom *g)
{
    ln->cw = g->cw, ln->offset = g->offset, ln->frame_q = g->frame_q, ln->mass_w = g->mass_w;
    ln->mass = g->mass, ln->inertia = g->inertia;
}

static int geom_equal(const lane_geom *a, const lane_geom *b, int L)
{
    const size_t G = (size_t)L * WD_MAX_SEG;
    return !memcmp(a->cw, b->cw, G * WD_MAX_K * sizeof(double)) && !memcmp(a->offset, b->offset, G * 3 * sizeof(double)) &&
           !memcmp(a->frame_q, b->frame_q, G * 4 * sizeof(double)) && !memcmp(a->mass_w, b->mass_w, G * sizeof(double)) &&
           !memcmp(a->mass, b->mass, G * sizeof(wd_real)) && !memcmp(a->inertia, b->inertia, G * 3 * sizeof(wd_real));
}

/* a copy of src's arrays in buf (GEOM_BYTES(L) bytes, 8-byte aligned) */
static lane_geom geom_copy(void *buf, const lane_geom *src, int L)
{
    const size_t G = (size_t)L * WD_MAX_SEG;
    double *d = buf;
    lane_geom g;
    g.cw = d, d += G * WD_MAX_K;
    g.offset = d, d += G * 3;
    g.frame_q = d, d += G * 4;
    g.mass_w = d, d += G;
    g.mass = (wd_real *)(void *)d;
    g.inertia = g.mass + G;
    memcpy(g.cw, src->cw, G * WD_MAX_K * sizeof(double));
    memcpy(g.offset, src->offset, G * 3 * sizeof(double));
    memcpy(g.frame_q, src->frame_q, G * 4 * sizeof(double));
    memcpy(g.mass_w, src->mass_w, G * sizeof(double));
    memcpy(g.mass, src->mass, G * sizeof(wd_real));
    memcpy(g.inertia, src->inertia, G * 3 * sizeof(wd_real));
    return g;
}

static crowd_block *block_of(winded_character *ch)
{
    return ch->lanes == &ch->own ? NULL : (crowd_block *)(void *)((char *)ch->lanes - offsetof(crowd_block, lanes));
}

/* the mechanics' parameters a member is stepped with: its block's (a crowd member's segments are the block's) */
static const wd_mech_params *mech_params(winded_character *ch)
{
    crowd_block *blk = block_of(ch);
    return blk ? &blk->mp : &ch->mp;
}

/* before a crowd member's geometry is written (set_loads): its block reads its own arrays again
 * (they hold what it shared: nothing wrote them since) */
static void own_geometry(winded_character *ch)
{
    crowd_block *blk = block_of(ch);
    if (blk) geom_point(&blk->lanes, &blk->home);
}


static winded_character *member_at(const winded_crowd *c, int i)
{
    return (winded_character *)(void *)(c->members + (size_t)i * MEMBER_BYTES); /* MEMBER_BYTES: a multiple of 64 */
}

/* The segments a block of WD_LANES lanes steps: up to the last one with mass in one of its
 * lanes.  Members of a crowd all have the three load segments (one layout), mostly with no
 * load: a segment of mass 0 adds exactly 0 to every sum (its energies are 0, the glitch test
 * skips it, the cut test weighs it 0), so leaving the last ones out changes no value and saves
 * 3 of 17 segments' ticks and state where no member carries anything.  A lane alone keeps them
 * all (its layout is the segment count's). */
static int seg_count(const crowd_block *blk, const winded_crowd *c)
{
    if (blk->lanes.L == 1) return blk->mp.S; /* a lane alone leaves its 0-kg loads out itself (wd_body.c) */
    int S = 1;
    for (int l = 0; l < blk->n; l++) {
        const wd_body *b = &member_at(c, blk->member[l])->body;
        for (int s = b->n_seg; s > S; s--)
            if (b->mass[s - 1] > 0) { S = s; break; }
    }
    return S;
}

/* a block's segments grow from S0 to S1 (a load picked up): the rows of its state that follow
 * the segment count move, the kernel's layout (wd_body.c: row 3 s + c of segment s's CoM, 3 S
 * + 4 s + c of its quaternion, L lanes a row); the new segments' rows start at 0, which their
 * mass of 0 makes harmless, and the member with the load restarts its filter anyway */
static void grow_segments(crowd_block *blk, int S1)
{
    const int S0 = blk->mp.S, L = blk->lanes.L;
    wd_real *rows[3] = {blk->lanes.last_x, blk->lanes.zi0, blk->lanes.zi1};
    for (int a = 0; a < 3; a++) {
        wd_real *r = rows[a];
        memmove(r + (size_t)3 * S1 * L, r + (size_t)3 * S0 * L, (size_t)4 * S0 * L * sizeof(wd_real));
        memset(r + (size_t)3 * S0 * L, 0, (size_t)3 * (S1 - S0) * L * sizeof(wd_real));
        memset(r + (size_t)(3 * S1 + 4 * S0) * L, 0, (size_t)4 * (S1 - S0) * L * sizeof(wd_real));
    }
    blk->mp.S = S1;
    blk->mp.nx = 7 * S1;
}

/* a crowd block's members after its mechanics: their frames into out (the crowd's, by member index) */
static void after_mech_block(winded_crowd *c, const crowd_block *blk, double t, const wd_mech_frame *mech,
                             winded_frame *out)
{
    winded_character *chs[WD_LANES] = {NULL};
    const wd_mech_frame *mf[WD_LANES] = {NULL};
    winded_frame *o[WD_LANES];
    for (int l = 0; l < blk->n; l++) {
        int i = blk->member[l];
        chs[l] = member_at(c, i);
        mf[l] = &mech[chs[l]->lane];
        o[l] = out + i;
    }
    if (blk->n == 1) after_mech(chs[0], t, mf[0], o[0]); /* a lane alone: the copy compiled for one */
    else if (blk->n) after_mech_lanes(blk->n, chs, t, mf, o);
}

static int same_layout(const wd_body *a, const wd_body *b)
{
    if (a->n_seg != b->n_seg || a->n_joints != b->n_joints) return 0;
    for (int s = 0; s < a->n_seg; s++) {
        if (a->nk[s] != b->nk[s] || a->attach[s] != b->attach[s] || a->region[s] != b->region[s]) return 0;
        for (int k = 0; k < a->nk[s]; k++) if (a->cidx[s][k] != b->cidx[s][k]) return 0;
    }
    return 1;
}

void winded_crowd_destroy(winded_crowd *c)
{
    if (!c) return;
    for (int b = 0; b < c->n_blocks; b++) if (c->blocks[b].buf_own) free(c->blocks[b].buf);
    free(c->blocks);
    free(c->mem);
    free(c->geom);
    free(c->scratch);
    free(c);
}


/* a crowd from this size on prefetches (crowd_prefetch): below it, its state stays in the caches */
#define PF_FROM_BYTES ((size_t)4 << 20)

/* n members' records, the blocks' x and the lane arrays of the blocks that n members of one layout
 * take (n / WD_LANES blocks of WD_LANES lanes, then one lane each), in one allocation */
static int crowd_alloc(winded_crowd *c, int n)
{
    size_t members = ROUND_UP((size_t)n * MEMBER_BYTES, LINE_BYTES), x = ROUND_UP(WD_LANES * WD_X_MAX * sizeof(wd_real), LINE_BYTES);
    size_t bytes = members + x + (size_t)(n / WD_LANES) * crowd_block_bytes(WD_LANES) + (size_t)(n % WD_LANES) * crowd_block_bytes(1);
    size_t align = LINE_BYTES;
#if defined(__linux__) && defined(__GNUC__) && defined(MADV_HUGEPAGE)
    const size_t huge = (size_t)2 << 20;
    if (bytes >= 2 * huge) align = huge;
#endif
    c->mem = malloc(bytes + align);
    if (!c->mem) return 0;
    unsigned char *base = (unsigned char *)c->mem + (align - (uintptr_t)c->mem % align) % align;
#if defined(__linux__) && defined(__GNUC__) && defined(MADV_HUGEPAGE)
    /* before the pages are first touched (create writes every byte), so they are faulted in as
     * 2 MB pages where the kernel has them (/sys/kernel/mm/transparent_hugepage: madvise or
     * always); refused or not, the crowd works the same */
    if (align == huge) (void)madvise(base, bytes, MADV_HUGEPAGE);
#endif
    c->members = base;
    c->pf_on = bytes >= PF_FROM_BYTES;
    c->x = (wd_real *)(void *)(base + members);
    c->pool = base + members + x;
    c->pool_end = base + bytes;
    return 1;
}

/* a new block of L lanes: its arrays from the crowd's allocation (or one of their own when
 * layouts differ, which opens more blocks than it has room for); x is the crowd's */
static crowd_block *open_block(winded_crowd *c, int L)
{
    crowd_block *blk = &c->blocks[c->n_blocks];
    size_t bytes = crowd_block_bytes(L);
    if ((size_t)(c->pool_end - c->pool) >= bytes) {
        blk->buf = (double *)(void *)c->pool;
        c->pool += bytes;
    } else if (!(blk->buf = malloc(bytes)))
        return NULL;
    else
        blk->buf_own = 1;
    wd_lanes_init(&blk->lanes, L, blk->buf);
    blk->lanes.x = c->x;
    blk->phys = (wd_phys_lanes *)(void *)((unsigned char *)blk->buf + lane_bytes(L));
    blk->rules = (wd_rules_lanes *)(void *)(blk->phys + 1);
    blk->home = geom_of(&blk->lanes);
    c->n_blocks++;
    return blk;
}

/* runs of consecutive full blocks with the same geometry read one copy of it (not shared when
 * the copies' memory is not there: the same results) */
static void share_geometry(winded_crowd *c)
{
    int runs = 0;
    for (int b = 1; b < c->n_blocks; b++) {
        crowd_block *p = &c->blocks[b - 1], *q = &c->blocks[b];
        q->shares_prev = p->lanes.L == WD_LANES && q->lanes.L == WD_LANES && p->n == WD_LANES && q->n == WD_LANES &&
                         geom_equal(&p->home, &q->home, WD_LANES);
        runs += q->shares_prev && !p->shares_prev;
    }
    if (!runs || !(c->geom = malloc((size_t)runs * GEOM_BYTES(WD_LANES)))) return;
    unsigned char *next = c->geom;
    lane_geom g = {0};
    for (int b = 1; b < c->n_blocks; b++) {
        crowd_block *p = &c->blocks[b - 1], *q = &c->blocks[b];
        if (!q->shares_prev) continue;
        if (!p->shares_prev) { /* a run starts at p */
            g = geom_copy(next, &p->home, WD_LANES);
            next += GEOM_BYTES(WD_LANES);
            geom_point(&p->lanes, &g);
        }
        geom_point(&q->lanes, &g);
    }
}

/* Prefetch.  In a crowd larger than the caches, the lines of a member's record that a frame
 * reads after the mechanics (its expression's and Hampel filter's state, the events' state, its
 * last frame) are scattered over the record (~15-20 of its ~7 KB of per-frame fields), so the
 * hardware prefetcher does not fetch them, and each is a miss of its own when the face reads it;
 * so are the lines of the frames it writes to the host.  The block's mechanics kernel issues them
 * a few at a time between its segments (wd_prefetch_step), which overlaps their misses with its
 * arithmetic (docs/runtime.md, "Thread-safety and memory").  A hint: no value changes. */
static void pf_lines(winded_crowd *c, size_t from, size_t len)
{
    for (size_t k = from / LINE_BYTES; k <= (from + len - 1) / LINE_BYTES && c->n_pf_off < PF_MEMBER_LINES; k++)
        if (!c->n_pf_off || c->pf_off[c->n_pf_off - 1] < k) c->pf_off[c->n_pf_off++] = (unsigned short)k;
}

/* the member lines for a Hampel window of `rows` frames, in the record's order */
static void pf_table(winded_crowd *c, int rows)
{
    const size_t ex = offsetof(winded_character, expr), hp = ex + offsetof(wd_expression, hampel),
                 ev = ex + offsetof(wd_expression, events), lo = offsetof(winded_character, last_out);
    c->n_pf_off = 0;
    c->pf_rows = rows;
    /* the block's lanes (pointers), the expression's and the Hampel filter's scalars */
    pf_lines(c, offsetof(winded_character, phys), hp + offsetof(wd_hampel, buf) - offsetof(winded_character, phys));
    if (rows) {
        pf_lines(c, hp + offsetof(wd_hampel, buf), (size_t)rows * sizeof(double[4]));
        pf_lines(c, hp + offsetof(wd_hampel, dev), (size_t)rows * sizeof(double[4]));
    }
    pf_lines(c, hp + offsetof(wd_hampel, head), ev + offsetof(wd_events, te) - hp - offsetof(wd_hampel, head));
    pf_lines(c, ev + offsetof(wd_events, n_active), ex + sizeof(wd_expression) - ev - offsetof(wd_events, n_active));
    pf_lines(c, lo, offsetof(winded_frame, arkit)); /* last_out without the ARKit weights (never written) */
    pf_lines(c, lo + offsetof(winded_frame, breath_puff), sizeof(winded_frame) - offsetof(winded_frame, breath_puff));
}

/* the lines block blk's members read after its mechanics, and their frames in out: the runs its
 * kernel prefetches (NULL: none; a lane alone's kernel has no hook) */
static const wd_prefetch *crowd_prefetch(winded_crowd *c, const crowd_block *blk, winded_frame *out)
{
    if (!c->pf_on || blk->lanes.L == 1) return NULL;
    /* the crowd's frames have one clock, so its members' Hampel windows one length: member 0's
     * (a line every block reads, so it stays cached) */
    int rows = member_at(c, 0)->expr.hampel.size;
    rows = rows < 0 ? 0 : rows > WD_MAX_HAMPEL ? WD_MAX_HAMPEL : rows;
    if (rows != c->pf_rows || !c->n_pf_off) pf_table(c, rows);
    wd_prefetch *q = &c->pf;
    int n = 0;
    for (int l = 0; l < blk->n; l++, n++) { /* the members' records, then their frames */
        q->run[n] = (const char *)member_at(c, blk->member[l]);
        q->ix[n] = c->pf_off;
        q->len[n] = c->n_pf_off;
    }
    for (int l = 0; l < blk->n; l++, n++) {
        const uintptr_t o = (uintptr_t)(out + blk->member[l]), a = o / LINE_BYTES * LINE_BYTES;
        q->run[n] = (const char *)a;
        q->ix[n] = NULL;
        q->len[n] = (int)((o + sizeof *out - a + LINE_BYTES - 1) / LINE_BYTES);
    }
    q->n_run = n;
    return q;
}

/* after set_loads on a crowd member: its block steps the segments its members' loads need */
static void loads_changed(winded_character *ch)
{
    crowd_block *blk = block_of(ch);
    if (!blk || blk->lanes.L == 1) return;
    const int S = seg_count(blk, blk->crowd);
    if (S > blk->mp.S) grow_segments(blk, S);
}

int winded_crowd_create(int n, const winded_options *opts, int n_bones, const int *bones, const double *rest_m,
                        int mode, winded_crowd **out, char *err, size_t err_len)
{
    if (!out) return wd_set_error(err, err_len, "out must not be NULL"), WINDED_ERR_ARGUMENT;
    *out = NULL;
    if (n < 1 || n > 10000000) return wd_set_error(err, err_len, "n must be 1-10000000, got %d", n), WINDED_ERR_ARGUMENT;
    if (!opts) return wd_set_error(err, err_len, "opts must not be NULL"), WINDED_ERR_ARGUMENT;
    if (n_bones < 1 || n_bones > WINDED_N_BONES) return wd_set_error(err, err_len, "n_bones must be 1-%d, got %d", WINDED_N_BONES, n_bones), WINDED_ERR_ARGUMENT;
    winded_crowd *c = calloc(1, sizeof *c);
    if (!c) return wd_set_error(err, err_len, "out of memory"), WINDED_ERR_ARGUMENT;
    c->blocks = calloc((size_t)n, sizeof *c->blocks); /* at most one block per member */
    c->scratch = malloc(sizeof(double) * WD_LANES * 7 * (size_t)n_bones);
    if (!crowd_alloc(c, n) || !c->blocks || !c->scratch) {
        winded_crowd_destroy(c);
        return wd_set_error(err, err_len, "out of memory for %d characters", n), WINDED_ERR_ARGUMENT;
    }
    char sub[WINDED_ERROR_LEN];
    crowd_block *open = NULL; /* the block that takes the next member */
    for (int i = 0; i < n; i++) {
        winded_character *ch = member_at(c, i);
        crowd_block *blk = open;
        int rc = WINDED_OK;
        for (int attempt = 0; attempt < 2; attempt++) {
            if (attempt || !blk || blk->n == blk->lanes.L) {
                /* a new block: WD_LANES lanes, or one lane each for the last few members (a lane
                 * costs the same whether a member is in it or not) */
                if (!(blk = open_block(c, n - i >= WD_LANES ? WD_LANES : 1))) {
                    winded_crowd_destroy(c);
                    return wd_set_error(err, err_len, "out of memory for %d characters", n), WINDED_ERR_ARGUMENT;
                }
            }
            rc = init_character(ch, &opts[i], n_bones, bones, rest_m, mode, NULL, &blk->lanes, blk->phys, blk->rules,
                                blk->n, sub, sizeof sub);
            /* the layout is known once the body is built: another one (a different scale can change
             * which joint ends a hand) goes to a block of its own */
            if (rc || blk->n == 0 || same_layout(&ch->body, &member_at(c, blk->member[0])->body)) break;
        }
        if (rc) {
            wd_set_error(err, err_len, "member %d: %s", i, sub);
            winded_crowd_destroy(c);
            return rc;
        }
        blk->member[blk->n++] = i;
        open = blk;
    }
    for (int b = 0; b < c->n_blocks; b++) {
        crowd_block *blk = &c->blocks[b];
        blk->crowd = c;
        blk->mp = member_at(c, blk->member[0])->mp;
        blk->mp.S = seg_count(blk, c);
        blk->mp.nx = 7 * blk->mp.S;
    }
    share_geometry(c);
    c->n = n;
    c->n_bones = n_bones;
    *out = c;
    return WINDED_OK;
}

const char *winded_crowd_error(const winded_crowd *c) { return c ? c->err : "NULL handle"; }

winded_character *winded_crowd_member(winded_crowd *c, int i) { return c && i >= 0 && i < c->n ? member_at(c, i) : NULL; }

/* Per block: every member's frame is checked and prepared (no state changes), then the block is
 * stepped.  On a bad member the call returns its error; the blocks before its own were stepped. */
int winded_crowd_push_world(winded_crowd *c, const double *pos, const double *rot, double t_s, winded_frame *out)
{
    if (!c) return WINDED_ERR_ARGUMENT;
    if (!pos || !out) { wd_set_error(c->err, sizeof c->err, "positions and out must not be NULL"); return WINDED_ERR_ARGUMENT; }
    size_t B = (size_t)c->n_bones;
    for (int b = 0; b < c->n_blocks; b++) {
        crowd_block *blk = &c->blocks[b];
        wd_mech_member *mem[WD_LANES] = {NULL};
        const double *P[WD_LANES] = {NULL}, *Q[WD_LANES] = {NULL};
        wd_mech_frame mech[WD_LANES];
        /* consecutive members (a crowd's blocks, but for members of another layout): their poses
         * are one range of the host's arrays, checked at once (a bad value: each member's own
         * check below names it) */
        const size_t i0 = (size_t)blk->member[0], nb = (size_t)blk->n;
        const int consecutive = blk->member[nb - 1] == (int)(i0 + nb - 1);
        const int pair = consecutive && rot && all_finite_pair(pos + 3 * B * i0, 3 * B * nb, rot + 4 * B * i0, 4 * B * nb);
        const int pos_finite = pair || (consecutive && all_finite(pos + 3 * B * i0, 3 * B * nb));
        const int rot_finite = pair || (consecutive && rot && all_finite(rot + 4 * B * i0, 4 * B * nb));
        for (int l = 0; l < blk->n; l++) {
            int i = blk->member[l];
            winded_character *ch = member_at(c, i);
            double *p = c->scratch + 7 * B * l, *q = p + 3 * B;
            const double *pu, *qu;
            int rc = prepare_world(ch, pos + 3 * B * i, rot ? rot + 4 * B * i : NULL, t_s, pos_finite, rot_finite, p,
                                   q, &pu, &qu);
            if (rc) {
                wd_set_error(c->err, sizeof c->err, "member %d: %s", i, ch->err);
                return rc;
            }
            mem[ch->lane] = &ch->mm;
            P[ch->lane] = pu;
            Q[ch->lane] = qu;
        }
        for (int l = 0; l < blk->n; l++) {
            winded_character *ch = member_at(c, blk->member[l]);
            before_mech(ch, P[ch->lane], t_s, -1);
        }
        blk->lanes.pf = crowd_prefetch(c, blk, out);
        wd_mech_push(&blk->mp, &blk->lanes, mem, P, Q, t_s, mech);
        blk->lanes.pf = NULL;
        after_mech_block(c, blk, t_s, mech, out);
    }
    return WINDED_OK;
}

/* The frame with the poses transposed (winded.h): every value is checked first, then the blocks
 * are stepped; a block of 8 consecutive members reads the host's arrays in place (the lanes are
 * its members), other blocks are gathered into the scratch. */
int winded_crowd_push_world_soa(winded_crowd *c, const double *pos, const double *rot, double t_s, winded_frame *out)
{
    if (!c) return WINDED_ERR_ARGUMENT;
    if (!pos || !rot || !out) {
        wd_set_error(c->err, sizeof c->err, "positions, rotations and out must not be NULL (the transposed layout takes complete rotations)");
        return WINDED_ERR_ARGUMENT;
    }
    const size_t B = (size_t)c->n_bones, N = (size_t)c->n;
    if (member_at(c, 0)->mode != WINDED_POSE_WORLD) {
        wd_set_error(c->err, sizeof c->err, "push_world_soa on a crowd created for local poses (mode 0)");
        return WINDED_ERR_STATE;
    }
    for (int w = 0; w < 2; w++) { /* positions, rotations: vectorized, then the first bad value named */
        const double *v = w ? rot : pos;
        const size_t rows = (w ? 4 : 3) * B;
        if (all_finite(v, rows * N) || rows * N > (size_t)INT32_MAX) continue;
        for (size_t r = 0; r < rows; r++)
            for (size_t i = 0; i < N; i++)
                if (!isfinite(v[r * N + i])) {
                    wd_set_error(c->err, sizeof c->err, "member %d: %s of bone %s is not finite%s", (int)i,
                                 w ? "rotation" : "position", wd_bone_names[member_at(c, (int)i)->bones[r / (w ? 4 : 3)]],
                                 w ? " (the transposed layout takes complete rotations)" : "");
                    return WINDED_ERR_INPUT;
                }
    }
    if (B * N * 4 > (size_t)INT32_MAX) { wd_set_error(c->err, sizeof c->err, "crowd frame too large"); return WINDED_ERR_ARGUMENT; }
    for (int i = 0; i < c->n; i++) {
        winded_character *ch = member_at(c, i);
        if (check_time(ch, t_s)) { wd_set_error(c->err, sizeof c->err, "member %d: %s", i, ch->err); return WINDED_ERR_INPUT; }
    }
    for (int b = 0; b < c->n_blocks; b++) {
        crowd_block *blk = &c->blocks[b];
        wd_mech_member *mem[WD_LANES] = {NULL};
        wd_mech_frame mech[WD_LANES];
        double sc[WD_LANES];
        int L = blk->lanes.L, consecutive = blk->n == L;
        for (int l = 0; l < blk->n; l++) {
            int i = blk->member[l];
            winded_character *ch = member_at(c, i);
            consecutive = consecutive && i == blk->member[0] + l;
            sc[l] = ch->scale;
            before_mech(ch, NULL, t_s, -1);
            for (size_t r = 0; r < 3 * B; r++) ch->last_pos[r] = pos[r * N + (size_t)i] * ch->scale;
            mem[ch->lane] = &ch->mm;
        }
        winded_character *first = member_at(c, blk->member[0]);
        if (L == 1) { /* a member alone in its block: its pose in the host's order */
            double *p = c->scratch, *q = p + 3 * B;
            const double *P[WD_LANES] = {p}, *Q[WD_LANES] = {q};
            for (size_t r = 0; r < 4 * B; r++) q[r] = rot[r * N + (size_t)blk->member[0]];
            memcpy(p, first->last_pos, 3 * B * sizeof(double));
            wd_mech_push(&blk->mp, &blk->lanes, mem, P, Q, t_s, mech);
        } else if (consecutive) {
            blk->lanes.pf = crowd_prefetch(c, blk, out);
            wd_mech_push_soa(&blk->mp, &blk->lanes, mem, pos + blk->member[0], rot + blk->member[0], N, sc, t_s, mech);
            blk->lanes.pf = NULL;
        }
        else { /* the block's members gathered, lanes without a member on the first one's pose */
            double *gp = c->scratch, *gr = gp + 3 * B * WD_LANES;
            for (int l = 0; l < L; l++) {
                size_t i = (size_t)blk->member[l < blk->n ? l : 0];
                if (l >= blk->n) sc[l] = sc[0];
                for (size_t r = 0; r < 3 * B; r++) gp[r * WD_LANES + l] = pos[r * N + i];
                for (size_t r = 0; r < 4 * B; r++) gr[r * WD_LANES + l] = rot[r * N + i];
            }
            wd_mech_push_soa(&blk->mp, &blk->lanes, mem, gp, gr, WD_LANES, sc, t_s, mech);
        }
        after_mech_block(c, blk, t_s, mech, out);
    }
    return WINDED_OK;
}

/* ================================================================ the stages alone */
struct winded_face {
    wd_expression expr;
    wd_rules_lanes rules; /* lane 0 */
    char err[WINDED_ERROR_LEN];
};

int winded_face_create(const winded_options *opts, double body_mass_kg, double displaced_mass_kg,
                       double dt_nominal_s, const winded_face_model *model, winded_face **out, char *err,
                       size_t err_len)
{
    if (!out) return wd_set_error(err, err_len, "out must not be NULL"), WINDED_ERR_ARGUMENT;
    *out = NULL;
    if (!opts) return wd_set_error(err, err_len, "opts must not be NULL"), WINDED_ERR_ARGUMENT;
    int rc = check_options(opts, err, err_len);
    if (rc) return rc;
    if (!(opts->training_level >= 0 && opts->training_level <= 10)) return wd_set_error(err, err_len, "training level must be 0-10, got %g", opts->training_level), WINDED_ERR_ARGUMENT;
    if (!(body_mass_kg >= 1 && body_mass_kg <= 1000)) return wd_set_error(err, err_len, "body mass must be 1-1000 kg, got %g", body_mass_kg), WINDED_ERR_ARGUMENT;
    if (!(displaced_mass_kg >= 1 && displaced_mass_kg <= 2000)) return wd_set_error(err, err_len, "displaced mass must be 1-2000 kg, got %g", displaced_mass_kg), WINDED_ERR_ARGUMENT;
    if (displaced_mass_kg < body_mass_kg * (1 - 1e-6)) return wd_set_error(err, err_len, "displaced mass (%g kg) must be at least the body mass (%g kg): it is the body plus its loads", displaced_mass_kg, body_mass_kg), WINDED_ERR_ARGUMENT;
    if (!(dt_nominal_s >= 1e-4 && dt_nominal_s <= 10)) return wd_set_error(err, err_len, "dt_nominal_s must be 0.0001-10 s, got %g", dt_nominal_s), WINDED_ERR_ARGUMENT;
    winded_face *f = calloc(1, sizeof *f);
    if (!f) return wd_set_error(err, err_len, "out of memory"), WINDED_ERR_ARGUMENT;
    wd_expression_init(&f->expr, opts, body_mass_kg, displaced_mass_kg, dt_nominal_s, model, &f->rules, 0);
    *out = f;
    return WINDED_OK;
}

void winded_face_destroy(winded_face *f) { free(f); }
const char *winded_face_error(const winded_face *f) { return f ? f->err : "NULL handle"; }

int winded_face_push(winded_face *f, double power_w, const double regions[4], double work_j, double nhr, double rr,
                     double epoc, double dt_s, winded_frame *out)
{
    if (!f) return WINDED_ERR_ARGUMENT;
    if (!regions || !out) { wd_set_error(f->err, sizeof f->err, "power_w_by_region and out must not be NULL"); return WINDED_ERR_ARGUMENT; }
    double v[9] = {power_w, regions[0], regions[1], regions[2], regions[3], work_j, nhr, rr, epoc};
    static const char *names[9] = {"power_w", "power_w_by_region[0]", "power_w_by_region[1]", "power_w_by_region[2]",
                                   "power_w_by_region[3]", "work_j", "nhr", "respiration_rate_bpm", "epoc_ml_kg"};
    for (int i = 0; i < 9; i++)
        if (!isfinite(v[i])) { wd_set_error(f->err, sizeof f->err, "live frame %s is not finite (%g); expected a finite number", names[i], v[i]); return WINDED_ERR_INPUT; }
    if (!(dt_s >= 0 && dt_s <= 60)) { wd_set_error(f->err, sizeof f->err, "dt_s must be 0-60 s, got %g", dt_s); return WINDED_ERR_INPUT; }
    wd_expr_frame ef;
    wd_expression_push(&f->expr, power_w, regions, work_j, nhr, rr, epoc, dt_s, &ef);
    out->t_s = f->expr.time_s;
    memcpy(out->components, ef.comps, sizeof ef.comps);
    out->breath_puff = ef.puff;
    out->gulp = ef.gulp;
    out->breath_cycle = ef.breath;
    out->fired = ef.fired;
    wd_to_arkit(ef.comps, ef.puff, ef.gulp, ef.breath, out->arkit);
    return WINDED_OK;
}

struct winded_heart {
    wd_heart_params p;
    wd_phys_lanes s; /* lane 0 */
    char err[WINDED_ERROR_LEN];
};

int winded_heart_create(const winded_options *opts, winded_heart **out, char *err, size_t err_len)
{
    if (!out) return wd_set_error(err, err_len, "out must not be NULL"), WINDED_ERR_ARGUMENT;
    *out = NULL;
    if (!opts) return wd_set_error(err, err_len, "opts must not be NULL"), WINDED_ERR_ARGUMENT;
    winded_heart *h = calloc(1, sizeof *h);
    if (!h) return wd_set_error(err, err_len, "out of memory"), WINDED_ERR_ARGUMENT;
    int rc = wd_heart_params_init(&h->p, opts, err, err_len);
    if (rc) { free(h); return rc; }
    wd_phys_lane_init(&h->s, 0, &h->p);
    *out = h;
    return WINDED_OK;
}

void winded_heart_destroy(winded_heart *h) { free(h); }
const char *winded_heart_error(const winded_heart *h) { return h ? h->err : "NULL handle"; }

int winded_heart_step(winded_heart *h, double power, double dt_s, double observed, double gain, winded_frame *out)
{
    if (!h) return WINDED_ERR_ARGUMENT;
    if (!out) { wd_set_error(h->err, sizeof h->err, "out must not be NULL"); return WINDED_ERR_ARGUMENT; }
    if (!(dt_s > 0 && dt_s <= 1e6)) { wd_set_error(h->err, sizeof h->err, "dt_s must be > 0 s (and at most 1e6), got %g", dt_s); return WINDED_ERR_INPUT; }
    if (!(power >= 0 && isfinite(power))) { wd_set_error(h->err, sizeof h->err, "power_w_per_kg must be finite and >= 0, got %g", power); return WINDED_ERR_INPUT; }
    if (isinf(observed) || (!isnan(gain) && !(gain >= 0 && gain <= 1))) { wd_set_error(h->err, sizeof h->err, "nhr_observed must be finite or NaN and steer_gain 0..1 or NaN"); return WINDED_ERR_INPUT; }
    const double on = 1.0;
    wd_heart_step_lanes(&h->s, 0, 1, &on, &power, &dt_s, &observed, &gain);
    wd_phys_frames pf;
    wd_phys_frame_lanes(&h->s, 0, 1, &pf);
    out->t_s = h->s.time_s[0];
    out->nhr = pf.nhr[0];
    out->hr_bpm = pf.hr_bpm[0];
    out->vo2_ml_kg_min = pf.vo2[0];
    out->respiration_rate_bpm = pf.resp_bpm[0];
    out->fatigue = pf.fatigue[0];
    out->epoc_ml_kg = pf.epoc[0];
    out->energy_kcal = pf.energy[0];
    out->power_w_per_kg = power;
    return WINDED_OK;
}
