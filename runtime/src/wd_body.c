/* Body (winded.body.build_body for a streamed humanoid: rest pose with identity rotations, no
 * End Sites) and causal mechanics (winded.mechanics.StreamingMechanics, method "segments"). */
#include <string.h>

#include "wd_internal.h"

#define G_M_S2 9.80665 /* standard gravity (CGPM 1901) */

/* de Leva 1996 Table 4: mass fraction, CoM fraction from the first end point, radii of
 * gyration (sagittal, transverse, longitudinal); female then male (winded.body.DE_LEVA). */
enum { K_HEAD, K_TRUNK, K_UPPER_ARM, K_FOREARM, K_HAND, K_THIGH, K_SHANK, K_FOOT };
static const double DE_LEVA[2][8][5] = {
    {{0.0668, 0.4841, 0.271, 0.295, 0.261}, {0.4257, 0.4964, 0.307, 0.292, 0.147},
     {0.0255, 0.5754, 0.278, 0.260, 0.148}, {0.0138, 0.4559, 0.261, 0.257, 0.094},
     {0.0056, 0.7474, 0.531, 0.454, 0.335}, {0.1478, 0.3612, 0.369, 0.364, 0.162},
     {0.0481, 0.4352, 0.267, 0.263, 0.092}, {0.0129, 0.4014, 0.299, 0.279, 0.139}},
    {{0.0694, 0.5002, 0.303, 0.315, 0.261}, {0.4346, 0.5138, 0.328, 0.306, 0.169},
     {0.0271, 0.5772, 0.285, 0.269, 0.158}, {0.0162, 0.4574, 0.276, 0.265, 0.121},
     {0.0061, 0.7900, 0.628, 0.513, 0.401}, {0.1416, 0.4095, 0.329, 0.329, 0.149},
     {0.0433, 0.4395, 0.251, 0.246, 0.102}, {0.0137, 0.4415, 0.257, 0.245, 0.124}}};
/* de Leva Table 1 mean lengths, mm: head, trunk, forearm, hand, shank, foot (female, male) */
enum { L_HEAD, L_TRUNK, L_FOREARM, L_HAND, L_SHANK, L_FOOT };
static const double DE_LEVA_MM[2][6] = {{243.7, 529.3, 264.3, 78.0, 432.3, 228.3},
                                        {242.9, 603.3, 268.9, 86.2, 434.0, 258.1}};

static void seg_params(int sex, int kind, double *mfrac, double *cfrac, double rg[3])
{
    if (sex == WINDED_SEX_UNSPECIFIED) {
        const double *f = DE_LEVA[0][kind], *m = DE_LEVA[1][kind];
        *mfrac = 0.5 * (f[0] + m[0]);
        *cfrac = 0.5 * (f[1] + m[1]);
        for (int i = 0; i < 3; i++) rg[i] = 0.5 * (f[2 + i] + m[2 + i]);
    } else {
        const double *p = DE_LEVA[sex == WINDED_SEX_MALE][kind];
        *mfrac = p[0];
        *cfrac = p[1];
        for (int i = 0; i < 3; i++) rg[i] = p[2 + i];
    }
}

static double len_mm(int sex, int kind)
{
    if (sex == WINDED_SEX_UNSPECIFIED) return 0.5 * (DE_LEVA_MM[0][kind] + DE_LEVA_MM[1][kind]);
    return DE_LEVA_MM[sex == WINDED_SEX_MALE][kind];
}

/* a point: sum of weighted joints plus a vector attached to one joint (rest rotations are the
 * identity, so the attached vector is a world vector) */
typedef struct { int n, j[WD_MAX_K]; double w[WD_MAX_K]; int attach; double v[3]; } point;

static point pt_joint(int j) { point p = {1, {j}, {1.0}, -1, {0, 0, 0}}; return p; }

static void pt_pos(const point *p, const double *pos0, double out[3])
{
    for (int c = 0; c < 3; c++) {
        double s = 0.0;
        for (int k = 0; k < p->n; k++) s += p->w[k] * pos0[3 * p->j[k] + c];
        out[c] = p->attach >= 0 ? s + p->v[c] : s;
    }
}

static point pt_lerp(const point *a, const point *b, double t)
{
    point o = {0, {0}, {0}, -1, {0, 0, 0}};
    for (int k = 0; k < a->n; k++) { o.j[o.n] = a->j[k]; o.w[o.n++] = 0.0 + (1 - t) * a->w[k]; }
    for (int k = 0; k < b->n; k++) {
        int f = -1;
        for (int q = 0; q < o.n; q++) if (o.j[q] == b->j[k]) f = q;
        if (f >= 0) o.w[f] = o.w[f] + t * b->w[k];
        else { o.j[o.n] = b->j[k]; o.w[o.n++] = 0.0 + t * b->w[k]; }
    }
    o.attach = a->attach >= 0 ? a->attach : b->attach;
    for (int c = 0; c < 3; c++) o.v[c] = (1 - t) * (a->attach >= 0 ? a->v[c] : 0.0) + t * (b->attach >= 0 ? b->v[c] : 0.0);
    return o;
}

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static double norm3(const double *a) { return sqrt(dot3(a, a)); }
static void cross3(const double *a, const double *b, double *o)
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}
static double dist(const double *pos0, int a, int b)
{
    double d[3] = {pos0[3 * a] - pos0[3 * b], pos0[3 * a + 1] - pos0[3 * b + 1], pos0[3 * a + 2] - pos0[3 * b + 2]};
    return norm3(d);
}

/* scipy.spatial.transform.Rotation.from_matrix(m).as_quat() */
static void matrix_to_quat(double m[3][3], double q[4])
{
    double dec[4] = {m[0][0], m[1][1], m[2][2], m[0][0] + m[1][1] + m[2][2]};
    int choice = 0;
    for (int i = 1; i < 4; i++) if (dec[i] > dec[choice]) choice = i;
    if (choice != 3) {
        int i = choice, j = (i + 1) % 3, k = (j + 1) % 3;
        q[i] = 1 - dec[3] + 2 * m[i][i];
        q[j] = m[j][i] + m[i][j];
        q[k] = m[k][i] + m[i][k];
        q[3] = m[k][j] - m[j][k];
    } else {
        q[0] = m[2][1] - m[1][2];
        q[1] = m[0][2] - m[2][0];
        q[2] = m[1][0] - m[0][1];
        q[3] = 1 + dec[3];
    }
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int c = 0; c < 4; c++) q[c] /= n;
}

/* descendants of j in breadth-first levels, indices increasing within a level (body._descendants) */
static int descendants(const int *parents, int n, int j, int *out)
{
    int cnt = 0, lo = 0, hi;
    out[cnt++] = j;
    hi = cnt;
    while (lo < hi) {
        for (int c = 0; c < n; c++) {
            int in = 0;
            for (int q = lo; q < hi; q++) if (parents[c] == out[q]) in = 1;
            if (in) out[cnt++] = c;
        }
        lo = hi;
        hi = cnt;
    }
    memmove(out, out + 1, (size_t)(cnt - 1) * sizeof(int));
    return cnt - 1;
}

enum { B_HIPS = 0, B_SPINE = 1, B_LUL = 2, B_RUL = 3, B_CHEST = 4, B_LLL = 5, B_RLL = 6, B_UCHEST = 7, B_LFOOT = 8,
       B_RFOOT = 9, B_NECK = 10, B_HEAD = 15, B_LUA = 16, B_RUA = 17, B_LLA = 21, B_RLA = 22, B_LHAND = 23,
       B_RHAND = 24, B_LMIDDLE = 27, B_RMIDDLE = 32 };

int wd_body_build(wd_body *b, int n, const int *bones, const int *parents, const double *pos0, int sex,
                  double mass_kg, const double loads[3], int all_loads, char *err, size_t errn)
{
    int idx[WINDED_N_BONES];
    for (int i = 0; i < WINDED_N_BONES; i++) idx[i] = -1;
    for (int i = 0; i < n; i++) idx[bones[i]] = i;
    static const int required[] = {B_HIPS, B_HEAD, B_LUA, B_LLA, B_LHAND, B_LUL, B_LLL, B_LFOOT,
                                   B_RUA, B_RLA, B_RHAND, B_RUL, B_RLL, B_RFOOT};
    char missing[400] = "";
    for (size_t r = 0; r < sizeof required / sizeof *required; r++)
        if (idx[required[r]] < 0) {
            if (missing[0]) strncat(missing, ", ", sizeof missing - strlen(missing) - 1);
            strncat(missing, wd_bone_names[required[r]], sizeof missing - strlen(missing) - 1);
        }
    if (missing[0]) {
        wd_set_error(err, errn, "the body model needs the bones %s, which the skeleton lacks", missing);
        return WINDED_ERR_ARGUMENT;
    }
    memset(b, 0, sizeof *b);
    b->n_joints = n;
    point midhip, cerv, vertex;
    point lul = pt_joint(idx[B_LUL]), rul = pt_joint(idx[B_RUL]);
    midhip = pt_lerp(&lul, &rul, 0.5);
    cerv = pt_joint(idx[B_NECK] >= 0 ? idx[B_NECK] : idx[B_HEAD]);
    double lat[3], up[3], fwd[3], cp[3], mp[3];
    for (int c = 0; c < 3; c++) lat[c] = pos0[3 * idx[B_LUL] + c] - pos0[3 * idx[B_RUL] + c];
    pt_pos(&cerv, pos0, cp);
    pt_pos(&midhip, pos0, mp);
    for (int c = 0; c < 3; c++) up[c] = cp[c] - mp[c];
    double nl = fmax(norm3(lat), 1e-9), nu = fmax(norm3(up), 1e-9);
    for (int c = 0; c < 3; c++) { lat[c] /= nl; up[c] /= nu; }
    cross3(lat, up, fwd);
    double nf = fmax(norm3(fwd), 1e-9);
    for (int c = 0; c < 3; c++) fwd[c] /= nf;
    double d_cm[3];
    for (int c = 0; c < 3; c++) d_cm[c] = cp[c] - mp[c];
    double trunk_len = norm3(d_cm);
    /* vertex: no End Sites in a stream, so estimated along cervicale -> head */
    int head_j = idx[B_HEAD];
    double head_vec[3], d[3];
    for (int c = 0; c < 3; c++) head_vec[c] = pos0[3 * head_j + c] - cp[c];
    double hn_len = trunk_len * len_mm(sex, L_HEAD) / len_mm(sex, L_TRUNK);
    if (norm3(head_vec) > 1e-6) memcpy(d, head_vec, sizeof d);
    else memcpy(d, up, sizeof d);
    double nd = norm3(d);
    for (int c = 0; c < 3; c++) d[c] /= nd;
    vertex = pt_joint(head_j);
    vertex.attach = head_j;
    for (int c = 0; c < 3; c++) vertex.v[c] = cp[c] + d[c] * hn_len - pos0[3 * head_j + c];

    point tips[2], toes[2];
    int desc[WINDED_N_BONES];
    for (int s = 0; s < 2; s++) {
        int h = idx[s ? B_RHAND : B_LHAND], e = idx[s ? B_RLA : B_LLA];
        int nd2 = descendants(parents, n, h, desc), done = 0;
        int mid = idx[s ? B_RMIDDLE : B_LMIDDLE];
        if (mid >= 0 && dist(pos0, mid, h) >= 0.01) { tips[s] = pt_joint(mid); done = 1; }
        if (!done) {
            int best = -1;
            double bd = -1;
            for (int q = 0; q < nd2; q++) {
                const char *nm = wd_bone_names[bones[desc[q]]];
                if (strstr(nm, "Thumb")) continue;
                double dd = dist(pos0, desc[q], h);
                if (dd > bd) { bd = dd; best = desc[q]; }
            }
            if (best >= 0 && bd >= 0.01) { tips[s] = pt_joint(best); done = 1; }
        }
        if (!done) {
            tips[s] = pt_joint(h);
            tips[s].attach = h;
            for (int c = 0; c < 3; c++)
                tips[s].v[c] = (pos0[3 * h + c] - pos0[3 * e + c]) * len_mm(sex, L_HAND) / len_mm(sex, L_FOREARM);
        }
        int f = idx[s ? B_RFOOT : B_LFOOT], k = idx[s ? B_RLL : B_LLL];
        int nd3 = descendants(parents, n, f, desc), best = -1;
        double bd = -1;
        for (int q = 0; q < nd3; q++) {
            double dd = dist(pos0, desc[q], f);
            if (dd > bd) { bd = dd; best = desc[q]; }
        }
        if (best >= 0 && bd >= 0.01) toes[s] = pt_joint(best);
        else {
            double shank = dist(pos0, f, k);
            toes[s] = pt_joint(f);
            toes[s].attach = f;
            for (int c = 0; c < 3; c++) toes[s].v[c] = fwd[c] * shank * len_mm(sex, L_FOOT) / len_mm(sex, L_SHANK);
        }
    }
    int trunk_att = idx[B_CHEST] >= 0 ? idx[B_CHEST] : idx[B_SPINE] >= 0 ? idx[B_SPINE]
                  : idx[B_UCHEST] >= 0 ? idx[B_UCHEST] : idx[B_HIPS];
    struct { int kind, region; point a, b; int att; } segs[14];
    int ns = 0;
    segs[ns].kind = K_HEAD; segs[ns].region = 0; segs[ns].a = vertex; segs[ns].b = cerv; segs[ns++].att = head_j;
    segs[ns].kind = K_TRUNK; segs[ns].region = 1; segs[ns].a = cerv; segs[ns].b = midhip; segs[ns++].att = trunk_att;
    for (int s = 0; s < 2; s++) {
        int ua = idx[s ? B_RUA : B_LUA], la = idx[s ? B_RLA : B_LLA], h = idx[s ? B_RHAND : B_LHAND];
        int ul = idx[s ? B_RUL : B_LUL], ll = idx[s ? B_RLL : B_LLL], f = idx[s ? B_RFOOT : B_LFOOT];
        int kinds[6] = {K_UPPER_ARM, K_FOREARM, K_HAND, K_THIGH, K_SHANK, K_FOOT};
        point as[6] = {pt_joint(ua), pt_joint(la), pt_joint(h), pt_joint(ul), pt_joint(ll), pt_joint(f)};
        point bs[6] = {pt_joint(la), pt_joint(h), tips[s], pt_joint(ll), pt_joint(f), toes[s]};
        int atts[6] = {ua, la, h, ul, ll, f};
        for (int q = 0; q < 6; q++) {
            segs[ns].kind = kinds[q];
            segs[ns].region = q < 3 ? 2 : 3;
            segs[ns].a = as[q];
            segs[ns].b = bs[q];
            segs[ns++].att = atts[q];
        }
    }
    point com_pts[WD_MAX_SEG];
    for (int s = 0; s < ns; s++) {
        double mfrac, cfrac, rg[3], pa[3], pb[3], y[3], x[3], z[3];
        seg_params(sex, segs[s].kind, &mfrac, &cfrac, rg);
        pt_pos(&segs[s].a, pos0, pa);
        pt_pos(&segs[s].b, pos0, pb);
        for (int c = 0; c < 3; c++) y[c] = pb[c] - pa[c];
        double L = norm3(y);
        if (L < 0.01) {
            wd_set_error(err, errn, "segment %d has zero length on this skeleton (a helper bone was probably mapped)", s);
            return WINDED_ERR_ARGUMENT;
        }
        double m = mass_kg * mfrac;
        for (int c = 0; c < 3; c++) y[c] /= L;
        if (fabs(dot3(y, lat)) < 0.9) {
            double t = dot3(lat, y);
            for (int c = 0; c < 3; c++) x[c] = lat[c] - t * y[c];
            double nx = norm3(x);
            for (int c = 0; c < 3; c++) x[c] /= nx;
            cross3(x, y, z);
        } else {
            double t = dot3(fwd, y);
            for (int c = 0; c < 3; c++) z[c] = fwd[c] - t * y[c];
            double nz = norm3(z);
            for (int c = 0; c < 3; c++) z[c] /= nz;
            cross3(y, z, x);
        }
        double rr[3] = {rg[1], rg[2], rg[0]};
        for (int c = 0; c < 3; c++) { double v = rr[c] * L; b->inertia[s][c] = m * (v * v); }
        double M[3][3];
        for (int r = 0; r < 3; r++) { M[r][0] = x[r]; M[r][1] = y[r]; M[r][2] = z[r]; }
        matrix_to_quat(M, b->frame_q[s]);
        b->mass[s] = m;
        b->region[s] = segs[s].region;
        b->attach[s] = segs[s].att;
        com_pts[s] = pt_lerp(&segs[s].a, &segs[s].b, cfrac);
    }
    /* loads: point masses with the hands' CoM and on the upper back */
    int hand_rows[2] = {4, 10};
    for (int l = 0; l < 3; l++) {
        if (!(loads[l] > 0) && !all_loads) continue;
        point pt;
        int att;
        if (l < 2) { pt = com_pts[hand_rows[l]]; att = b->attach[hand_rows[l]]; }
        else {
            pt = pt_lerp(&cerv, &midhip, 0.3);
            att = idx[B_UCHEST] >= 0 ? idx[B_UCHEST] : idx[B_CHEST] >= 0 ? idx[B_CHEST]
                : idx[B_SPINE] >= 0 ? idx[B_SPINE] : idx[B_HIPS];
        }
        b->mass[ns] = loads[l] > 0 ? loads[l] : 0.0;
        b->region[ns] = l < 2 ? 2 : 1;
        b->attach[ns] = pt.attach < 0 ? att : pt.attach;
        b->frame_q[ns][3] = 1.0;
        com_pts[ns++] = pt;
    }
    b->n_seg = ns;
    for (int s = 0; s < ns; s++) {
        b->nk[s] = com_pts[s].n;
        for (int k = 0; k < com_pts[s].n; k++) { b->cidx[s][k] = com_pts[s].j[k]; b->cw[s][k] = com_pts[s].w[k]; }
        if (com_pts[s].attach >= 0) memcpy(b->offset[s], com_pts[s].v, sizeof b->offset[s]);
    }
    b->body_mass = mass_kg;
    b->total_mass = mass_kg + (loads[0] + loads[1] + loads[2]);
    return WINDED_OK;
}

/* ================================================================ StreamingMechanics
 * winded.mechanics.StreamingMechanics for the L lanes of a block at once.  The scalar parts
 * (the clock, gaps, glitch and pose-cut tests, the preroll's start, the work window) run per
 * member; the per-tick parts (resampling, the causal Butterworth, the differences, energies and
 * power) run over the lanes in loops the compiler vectorizes (-O3; lanes of members that do not
 * tick keep their state by selects).  The arithmetic is the reference's, in its order, except
 * the rotation angle: 2 atan2(|v|, w) / |v| is a series in tan(angle / 2) below 0.08 (the
 * truncation is below 1e-17 relative; libm's atan2 above, per lane), and the divisions by the
 * tick dt, the quaternion's norm and its w, which are multiplications by their reciprocals (an
 * ulp each; a division costs ~10x a multiplication in SIMD registers), and a segment's power,
 * where the reference sums |dE| / dt over the three energies and this sums |dE| and multiplies
 * once by 1 / dt (the sum rounds before the scaling instead of after each division: a few ulps
 * of the power, inside the conformance test's 1e-6 and the float32 bound; crowd members and
 * characters alone do it alike). */
/* WD_INLINE, WD_CLONES (the AVX2 clones of the kernels): wd_internal.h */

#define ANGLE_SERIES_MAX 0.08

/* the state of every segment's value c at [c RS + s L + l], RS = WD_MAX_SEG L (coordinate first:
 * the kernel's loops run over the segments' lanes s L + l at once): prev_q, prev_c, e_prev,
 * inertia (a block's; a lane alone lays out its own) */
#define SEG_RS(L) (WD_MAX_SEG * (L))

/* numpy's complex product and quotient (Smith's method with the denominator's reciprocal,
 * numpy's loops and scalar math), so the filter's coefficients are the reference's bits */
typedef struct { double re, im; } wd_cx;
static wd_cx cx_mul(wd_cx a, wd_cx b) { return (wd_cx){a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re}; }
static wd_cx cx_div(wd_cx a, wd_cx b)
{
    if (fabs(b.re) >= fabs(b.im)) {
        double rat = b.im / b.re, scl = 1.0 / (b.re + b.im * rat);
        return (wd_cx){(a.re + a.im * rat) * scl, (a.im - a.re * rat) * scl};
    }
    double rat = b.re / b.im, scl = 1.0 / (b.im + b.re * rat);
    return (wd_cx){(a.re * rat + a.im) * scl, (a.im * rat - a.re) * scl};
}

void wd_mech_params_init(wd_mech_params *m, const wd_body *body, double cutoff_hz, double window_s, double rate_hz,
                         double max_gap_s)
{
    memset(m, 0, sizeof *m);
    m->body = body;
    m->dt = 1.0 / rate_hz;
    m->max_gap_s = max_gap_s;
    m->window_s = window_s;
    m->S = body->n_seg;
    m->nx = body->n_seg * 7;
    /* scipy.signal.butter(2, fc, fs=rate, output="sos") as winded.dsp.butter_lowpass_sos computes
     * it: analog prototype poles, prewarp, bilinear transform, in numpy's complex arithmetic
     * (cx_mul, cx_div) on pairs of doubles: no C99 complex, which MSVC's C does not have */
    double wn = 2.0 * cutoff_hz / rate_hz, fs = 2.0, fs2 = 2.0 * fs;
    double warped = 2.0 * fs * tan(WD_PI * wn / fs);
    wd_cx p[2], pz[2], den = {1.0, 0.0};
    for (int j = 0; j < 2; j++) { /* -exp(i pi m / 4) warped, m = -1, 1 */
        double th = WD_PI * (2 * j - 1) / 4.0;
        p[j] = (wd_cx){-cos(th) * warped, -sin(th) * warped};
        wd_cx num = {fs2 + p[j].re, p[j].im}, d = {fs2 - p[j].re, -p[j].im};
        pz[j] = cx_div(num, d);
        den = j ? cx_mul(den, d) : d; /* np.prod(fs2 - p) */
    }
    double gain = pow(warped, 2.0) * cx_div((wd_cx){1.0, 0.0}, den).re; /* warped ** 2 * real(1 / prod) */
    wd_cx q = pz[0].im > 0 ? pz[0] : pz[1]; /* the pole above the real axis */
    m->b0 = gain;
    m->b1 = 2.0 * gain;
    m->b2 = gain;
    m->a1 = -2.0 * q.re;
    m->a2 = pow(hypot(q.re, q.im), 2.0); /* abs(q) ** 2 */
    /* sosfilt_zi: steady state of a unit step */
    double B0 = m->b1 - m->a1 * m->b0, B1 = m->b2 - m->a2 * m->b0;
    m->zi0[0] = (B0 + B1) / (1.0 + m->a1 + m->a2);
    m->zi0[1] = B1 - m->a2 * m->zi0[0];
    int np = (int)rint(0.5 / m->dt); /* PREROLL_S */
    for (int basis = 0; basis < 2; basis++) {
        double x0 = basis == 0, slope = basis == 1, start = x0 + (-m->dt * np) * slope;
        double z0 = m->zi0[0] * start, z1 = m->zi0[1] * start;
        for (int k = np; k >= 0; k--) {
            double xs = x0 + (-m->dt * k) * slope, y = m->b0 * xs + z0;
            z0 = m->b1 * xs - m->a1 * y + z1;
            z1 = m->b2 * xs - m->a2 * y;
            if (k < 3) m->pre_y[2 - k][basis] = y;
        }
        m->pre_z[0][basis] = z0;
        m->pre_z[1][basis] = z1;
    }
    /* the pose values lanes_state reads, for push_lanes' transposition (every segment's, also
     * those a block may leave out) */
    unsigned char used[2][4 * WINDED_N_BONES] = {{0}};
    for (int s = 0; s < body->n_seg; s++) {
        for (int k = 0; k < body->nk[s]; k++)
            for (int c = 0; c < 3; c++) used[0][3 * body->cidx[s][k] + c] = 1;
        for (int c = 0; c < 4; c++) used[1][4 * body->attach[s] + c] = 1;
    }
    const int nv[2] = {3 * body->n_joints, 4 * body->n_joints};
    m->tp_last = -1;
    for (int w = 0; w < 2; w++) {
        m->n_tp[w] = 0;
        for (int pr = 0, run = 0; 2 * pr < nv[w]; pr++) {
            const int use = used[w][2 * pr] || used[w][2 * pr + 1];
            if (use && 2 * pr + 1 == nv[w]) m->tp_last = 2 * pr;
            else if (use && run) m->tp[w][2 * m->n_tp[w] - 1]++;
            else if (use) m->tp[w][2 * m->n_tp[w]] = (unsigned char)pr, m->tp[w][2 * m->n_tp[w]++ + 1] = 1;
            run = use && 2 * pr + 1 < nv[w];
        }
    }
}

void wd_lanes_init(wd_lanes *ln, int L, double *buf)
{
    memset(buf, 0, WD_LANES_BUF(L) * sizeof(double));
    ln->L = L;
    ln->pf = NULL;
    /* G: the segments' room per value: L lanes of WD_MAX_SEG, or a lane alone's padded ones */
    const int G = L == 1 ? WD_SOLO_SEG : L * WD_MAX_SEG;
    double *d = buf;
    ln->cw = d, d += G * WD_MAX_K;
    ln->offset = d, d += G * 3;
    ln->frame_q = d, d += G * 4;
    ln->mass_w = d, d += G;
    ln->last_v = d, d += G * 3;
    wd_real *r;
    if (L > 1) {
        /* a crowd block: the geometry first (a run of blocks of one body reads a shared copy of
         * it: wd_pipeline.c, "crowd"), then the state every frame reads and writes, together and
         * in the order a frame's step first reads it (so a block's state is one run of lines,
         * which the hardware prefetcher follows); no x: the crowd's scratch, set by the caller */
        r = (wd_real *)d;
        ln->last_x = r, r += G * 7;
        ln->zi0 = r, r += G * 7;
        ln->zi1 = r, r += G * 7;
        ln->prev_q = r, r += G * 4;
        ln->prev_c = r, r += G * 3;
        ln->e_prev = r, r += G * 3;
        ln->mass = r, r += G;
        ln->inertia = r;
        ln->x = NULL;
        return;
    }
    /* a lane alone: after last_v its joint indices (solo_index) */
    d += WD_SOLO_SEG * (WD_MAX_K + 3) + 4;
    r = (wd_real *)d;
    ln->mass = r, r += G;
    ln->inertia = r, r += G * 3;
    ln->last_x = r, r += G * 7;
    ln->zi0 = r, r += G * 7;
    ln->zi1 = r, r += G * 7;
    ln->x = ln->own_x = r, r += G * 7;
    ln->prev_c = r, r += G * 3;
    ln->prev_q = r, r += G * 4;
    ln->e_prev = r;
}

/* a lane alone's segment table (doubles holding small integers, so the buffer stays one type):
 * [k WD_SOLO_SEG + i] 3 x the joint of CoM term k of its segment i (none, and pads: 0, its
 * weight 0), [WD_MAX_K WD_SOLO_SEG + i] 4 x its attached joint, [(WD_MAX_K + 1) WD_SOLO_SEG + i]
 * its region, [(WD_MAX_K + 2) WD_SOLO_SEG + i] its number of terms, then the terms summed over
 * the segments at once and the range of the segments with more (SOLO_IX_NK_VEC, _EX_LO, _EX_HI) */
static double *solo_index(const wd_lanes *ln) { return ln->last_v + 3 * WD_SOLO_SEG; }
static void solo_layout(const wd_lanes *ln, const wd_body *b, double total);

void wd_mech_member_reset(wd_mech_member *m)
{
    m->have_last = m->have_zi = m->have_prev = 0;
    m->n_hist = 0;
    m->work_head = m->work_n = 0;
    m->work_sum = 0.0;
    memset(&m->frame, 0, sizeof m->frame);
    m->glitches = 0;
    m->have_last_v = m->have_dev_mean = 0;
}

void wd_mech_member_init(wd_mech_member *m, const wd_lanes *ln, int l, const wd_body *b)
{
    int L = ln->L;
    memset(m, 0, sizeof *m);
    double total = 0.0;
    for (int s = 0; s < b->n_seg; s++) total += b->mass[s];
    const int S = b->n_seg;
    /* value r of segment s: at [(s R + r) L + l] in a block (R values per segment), the
     * inertias at [r SEG_RS(L) + s L + l]; a lane of its own is laid out by solo_layout */
#define AT(R, r) ((s * (R) + (r)) * L + l)
    if (L == 1) solo_layout(ln, b, total);
    for (int s = 0; s < S; s++) {
        m->n_seg_used += b->mass[s] > 0;
        if (L == 1) continue;
        ln->mass_w[AT(1, 0)] = b->mass[s] / total;
        for (int k = 0; k < WD_MAX_K; k++) ln->cw[AT(WD_MAX_K, k)] = k < b->nk[s] ? b->cw[s][k] : 0.0;
        for (int c = 0; c < 3; c++) ln->offset[AT(3, c)] = b->offset[s][c];
        for (int c = 0; c < 4; c++) ln->frame_q[AT(4, c)] = b->frame_q[s][c];
        ln->mass[AT(1, 0)] = (wd_real)b->mass[s];
        for (int c = 0; c < 3; c++) ln->inertia[c * SEG_RS(L) + s * L + l] = (wd_real)b->inertia[s][c];
    }
#undef AT
    m->body_mass = b->body_mass;
    wd_mech_member_reset(m);
}

/* one segment's state: its CoM (c plus the offset v turned by the attached joint's rotation
 * (x, y, z, w): quat_rotate) and orientation (that rotation times the segment frame b:
 * wd_quat_mul), in the hemisphere of the previous frame's quaternion p when hl; into xc, xq
 * (values st apart) */
WD_INLINE void seg_pose(double x, double y, double z, double w, double v0, double v1, double v2, double bx, double by,
                        double bz, double bw, double p0, double p1, double p2, double p3, int hl, double c0, double c1,
                        double c2, wd_real *restrict xc, wd_real *restrict xq, const int st)
{
    double tx = 2.0 * (y * v2 - z * v1), ty = 2.0 * (z * v0 - x * v2), tz = 2.0 * (x * v1 - y * v0);
    double r0 = v0 + w * tx + (y * tz - z * ty);
    double r1 = v1 + w * ty + (z * tx - x * tz);
    double r2 = v2 + w * tz + (x * ty - y * tx);
    double q0 = w * bx + x * bw + y * bz - z * by;
    double q1 = w * by - x * bz + y * bw + z * bx;
    double q2 = w * bz + x * by - y * bx + z * bw;
    double q3 = w * bw - x * bx - y * by - z * bz;
    double d = q0 * p0 + q1 * p1 + q2 * p2 + q3 * p3;
    double sg = hl && d < 0 ? -1.0 : 1.0;
    xc[0] = (wd_real)(c0 + r0), xc[st] = (wd_real)(c1 + r1), xc[2 * st] = (wd_real)(c2 + r2);
    xq[0] = (wd_real)(sg * q0), xq[st] = (wd_real)(sg * q1), xq[2 * st] = (wd_real)(sg * q2), xq[3 * st] = (wd_real)(sg * q3);
}

/* segment CoMs and orientations of every lane (body.segment_state), into the lanes' x (pack).
 * gp, gr: the lanes' joint positions and rotations, value c of joint j of lane l at
 * [(3 j + c) gs + l] and [(4 j + c) gs + l]; positions in the world are gp sc[l] (the
 * stature's rescaling; sc NULL: 1 in every lane, as given, the same bits without the
 * multiplications); hl[l]: the lane has a previous frame (its quaternions take that frame's
 * hemisphere). */
WD_INLINE void lanes_state(const wd_mech_params *p, wd_lanes *ln, const int L, const double *restrict gp,
                           const double *restrict gr, const size_t gs, const double *restrict sc,
                           const double *restrict hl)
{
    const wd_body *b = p->body;
    const int S = p->S;
    for (int s = 0; s < S; s++) {
        const double *restrict ra = gr + 4 * b->attach[s] * gs, *restrict cw = ln->cw + s * WD_MAX_K * L,
                     *restrict off = ln->offset + 3 * s * L, *restrict fq = ln->frame_q + 4 * s * L;
        const wd_real *restrict pq = ln->last_x + (3 * S + 4 * s) * L;
        wd_real *restrict xc = ln->x + 3 * s * L, *restrict xq = ln->x + (3 * S + 4 * s) * L;
        double com[3][WD_LANES];
        for (int c = 0; c < 3; c++)
            for (int l = 0; l < L; l++) com[c][l] = 0.0;
        for (int k = 0; k < b->nk[s]; k++)
            for (int c = 0; c < 3; c++) {
                const double *restrict g = gp + (3 * b->cidx[s][k] + c) * gs, *restrict w = cw + k * L;
                if (sc) {
                    WD_SIMD
                    for (int l = 0; l < L; l++) com[c][l] += (g[l] * sc[l]) * w[l];
                } else {
                    WD_SIMD
                    for (int l = 0; l < L; l++) com[c][l] += g[l] * w[l];
                }
            }
        WD_SIMD
        for (int l = 0; l < L; l++) {
            seg_pose(ra[l], ra[gs + l], ra[2 * gs + l], ra[3 * gs + l], off[l], off[L + l], off[2 * L + l], fq[l],
                     fq[L + l], fq[2 * L + l], fq[3 * L + l], pq[l], pq[L + l], pq[2 * L + l], pq[3 * L + l], hl[l] != 0,
                     com[0][l], com[1][l], com[2][l], xc + l, xq + l, L);
        }
    }
}

WD_INLINE void lane_copy(int nx, int L, int l, wd_real *dst, const wd_real *src)
{
    for (int i = 0; i < nx; i++) dst[i * L + l] = src[i * L + l];
}

/* the filter restarts at this frame (a first frame, a gap, the third glitch in a row) */
WD_INLINE void lane_restart(int nx, int L, int l, wd_lanes *ln, wd_mech_member *m, double t)
{
    wd_mech_member_reset(m);
    m->have_last = 1;
    m->last_t = m->tick = t;
    lane_copy(nx, L, l, ln->last_x, ln->x);
}

/* the filter's coefficients in the mechanics' real type */
typedef struct { wd_real b0, b1, a1, a2; } wd_sos;

WD_INLINE wd_sos sos_coefs(const wd_mech_params *p)
{
    wd_sos f = {(wd_real)p->b0, (wd_real)p->b1, (wd_real)p->a1, (wd_real)p->a2};
    return f;
}

/* one biquad step (sosfilt, transposed form II) of input xn on the state (z0, z1): the output y
 * and the next state.  (The kernels' helpers return values, never write through pointers to
 * locals: a local whose address is taken in an OpenMP simd loop becomes a per-lane array, and
 * the loop stays scalar.) */
typedef struct { wd_real y, z0, z1; } wd_sos_out;

WD_INLINE wd_sos_out sos_step(const wd_sos f, const wd_real xn, const wd_real z0, const wd_real z1)
{
    wd_sos_out o;
    const wd_real bx = f.b0 * xn; /* b2 xn: b2 is b0 (the numerator is gain (1, 2, 1)) */
    o.y = bx + z0;
    o.z0 = f.b1 * xn - f.a1 * o.y + z1;
    o.z1 = bx - f.a2 * o.y;
    return o;
}

/* a filtered sample's rotation against the previous one p: its quaternion (q0..q3) normalised
 * (q), r = conj(p) q (wd_quat_mul's order) in the hemisphere r3 >= 0, sc the angle's factor
 * 2 atan2(|r_xyz|, r3) / |r_xyz| as the series in tan(angle / 2); big: the series does not hold
 * there (rot_big's formula does).  rot_step is its three parts in a row (quat_unit, rot_rel,
 * rot_angle); a character alone runs each part over all its segments before the next one
 * (solo_ticks), the same operations on the same values. */
typedef struct { wd_real q0, q1, q2, q3, r0, r1, r2, r3, sc, big; } wd_rot;

/* rot_step's first part: q0..q3 normalised */
typedef struct { wd_real q0, q1, q2, q3; } wd_quat;

WD_INLINE wd_quat quat_unit(const wd_real q0, const wd_real q1, const wd_real q2, const wd_real q3)
{
    const wd_real nq = WD_SQRT(((q0 * q0 + q1 * q1) + q2 * q2) + q3 * q3);
    const wd_real inq = (wd_real)1 / nq;
    wd_quat o = {q0 * inq, q1 * inq, q2 * inq, q3 * inq};
    return o;
}

/* rot_step's second part: r = conj(p) u in the hemisphere r3 >= 0 of the normalised u, the norm sn
 * of r's vector part and 1 / r3 */
typedef struct { wd_real r0, r1, r2, r3, sn, ir3; } wd_rel;

WD_INLINE wd_rel rot_rel(const wd_quat u, const wd_real p0, const wd_real p1, const wd_real p2, const wd_real p3)
{
    const wd_real q0 = u.q0, q1 = u.q1, q2 = u.q2, q3 = u.q3;
    /* conj(p) = (-p0, -p1, -p2, p3): its negations folded into the sums ((-a) b = -(a b) and
     * x + (-y) = x - y exactly) */
    wd_real r0 = p3 * q0 - p0 * q3 - p1 * q2 + p2 * q1;
    wd_real r1 = p3 * q1 + p0 * q2 - p1 * q3 - p2 * q0;
    wd_real r2 = p3 * q2 - p0 * q1 + p1 * q0 - p2 * q3;
    wd_real r3 = p3 * q3 + p0 * q0 + p1 * q1 + p2 * q2;
    wd_real sg = r3 < 0 ? (wd_real)-1 : (wd_real)1;
    wd_rel o;
    o.r0 = r0 * sg, o.r1 = r1 * sg, o.r2 = r2 * sg, o.r3 = r3 * sg;
    o.sn = WD_SQRT((o.r0 * o.r0 + o.r1 * o.r1) + o.r2 * o.r2);
    o.ir3 = (wd_real)1 / o.r3;
    return o;
}

/* rot_step's third part: the angle's factor sc and big of r (r3, sn, ir3: rot_rel's) */
typedef struct { wd_real sc, big; } wd_angle;

WD_INLINE wd_angle rot_angle(const wd_real r3, const wd_real sn, const wd_real ir3)
{
    const wd_real zmax = (wd_real)ANGLE_SERIES_MAX;
    wd_real z = sn * ir3, w = z * z; /* tan(angle / 2) */
    /* atan(z) / z = 1 - z^2/3 + z^4/5 - ... */
    wd_real at = (wd_real)1
                 + w * ((wd_real)(-1.0 / 3) + w * ((wd_real)(1.0 / 5) + w * ((wd_real)(-1.0 / 7)
                 + w * ((wd_real)(1.0 / 9) + w * ((wd_real)(-1.0 / 11) + w * (wd_real)(1.0 / 13))))));
    wd_angle o;
    o.sc = (wd_real)2 * ir3 * at;
    o.big = r3 > 0 && z < zmax ? (wd_real)0 : (wd_real)1; /* NaN: big */
    return o;
}

WD_INLINE wd_rot rot_step(wd_real q0, wd_real q1, wd_real q2, wd_real q3, const wd_real p0, const wd_real p1,
                          const wd_real p2, const wd_real p3)
{
    const wd_quat u = quat_unit(q0, q1, q2, q3);
    const wd_rel r = rot_rel(u, p0, p1, p2, p3);
    const wd_angle a = rot_angle(r.r3, r.sn, r.ir3);
    wd_rot o = {u.q0, u.q1, u.q2, u.q3, r.r0, r.r1, r.r2, r.r3, a.sc, a.big};
    return o;
}

/* sc of a large rotation r within one tick: the reference's formula */
static wd_real rot_big(const wd_real r0, const wd_real r1, const wd_real r2, const wd_real r3)
{
    wd_real sn = WD_SQRT((r0 * r0 + r1 * r1) + r2 * r2);
    double angle = 2.0 * atan2((double)sn, (double)r3);
    return (wd_real)(sn > 1e-12 ? angle / fmax(sn, 1e-300) : 2.0 / fmax(r3, 1e-12));
}

/* a sample's energies e (potential, translational, rotational) from its CoM c, the previous
 * sample's pc and the rotation between them r sc (the angular velocity r sc / dt), of a segment
 * of mass ms and principal inertias i; ps: the power against the previous energies f */
typedef struct { wd_real ps, e0, e1, e2; } wd_power;

WD_INLINE wd_power seg_power(const wd_real idt, const wd_real cx, const wd_real cy, const wd_real cz, const wd_real px,
                             const wd_real py, const wd_real pz, const wd_real r0, const wd_real r1, const wd_real r2,
                             const wd_real sc, const wd_real ms, const wd_real i0, const wd_real i1, const wd_real i2,
                             const wd_real f0, const wd_real f1, const wd_real f2)
{
    const wd_real g = (wd_real)G_M_S2, half = (wd_real)0.5;
    wd_real vx = (cx - px) * idt, vy = (cy - py) * idt, vz = (cz - pz) * idt;
    wd_real ox = r0 * sc * idt, oy = r1 * sc * idt, oz = r2 * sc * idt;
    wd_power o;
    o.e0 = ms * g * cy;
    o.e1 = half * ms * ((vx * vx + vy * vy) + vz * vz);
    o.e2 = half * ((ox * ox * i0 + oy * oy * i1) + oz * oz * i2);
    o.ps = ((WD_FABS(o.e0 - f0) + WD_FABS(o.e1 - f1)) + WD_FABS(o.e2 - f2)) * idt;
    return o;
}

/* ticks a block's kernel (block_ticks) runs at once: seg_ticks spells out its ticks 0 and 1 */
#define WD_TK 2

/* segments seg_ticks steps at once (their lanes in one loop; the loops' set-up once a chunk) */
#define SEG_CHUNK WD_MAX_SEG

/* the ticks k < K (1 or 2) of segments s0 <= s < s1 of every lane from their filtered samples
 * (yf[k][c], block_ticks): the rotation, energies and power, added to total[k][l] and
 * reg[k][region L + l] in the segments' order (the reference's sums); the previous filtered
 * sample stays in registers over the ticks.  masked: lanes with act[k][l] == 0 keep their state
 * at tick k (as[k][s L + l]: act[k][l]); unmasked, every lane ticks (lanes without a member
 * hold nothing that is read). */
WD_INLINE void seg_ticks(const wd_mech_params *p, wd_lanes *ln, const int L, const int masked, const int K,
                         const int s0, const int s1, const wd_real idt,
                         wd_real (*restrict yf)[7][WD_MAX_SEG * WD_LANES],
                         wd_real (*restrict as)[WD_MAX_SEG * WD_LANES], wd_real (*restrict total)[WD_LANES],
                         wd_real (*restrict reg)[4 * WD_LANES])
{
    const int RS = SEG_RS(L), j0 = s0 * L, j1 = s1 * L;
    const wd_real *restrict a0 = as[0], *restrict a1 = as[1];
    /* the rows of the filtered sample yf[k][c][s L + l]: CoM value c < 3, quaternion value c - 3 */
    const wd_real *restrict c0 = yf[0][0], *restrict q0 = yf[0][3], *restrict c1 = yf[1][0], *restrict q1 = yf[1][3];
    const int RY = WD_MAX_SEG * WD_LANES;
    wd_real rq[WD_TK][4][SEG_CHUNK * WD_LANES], sc[WD_TK][SEG_CHUNK * WD_LANES], big[WD_TK][SEG_CHUNK * WD_LANES],
        ps[WD_TK][SEG_CHUNK * WD_LANES], n_big = 0;
    wd_real *restrict pq = ln->prev_q;
    WD_SIMD_REDUCE(+ : n_big)
    for (int j = j0; j < j1; j++) {
        const int u = j - j0;
        wd_real p0 = pq[j], p1 = pq[RS + j], p2 = pq[2 * RS + j], p3 = pq[3 * RS + j];
        wd_rot r = rot_step(q0[j], q0[RY + j], q0[2 * RY + j], q0[3 * RY + j], p0, p1, p2, p3);
        rq[0][0][u] = r.r0, rq[0][1][u] = r.r1, rq[0][2][u] = r.r2, rq[0][3][u] = r.r3;
        sc[0][u] = r.sc;
        big[0][u] = r.big;
        n_big += r.big; /* a count: exact in any order */
        const int t0 = !masked || a0[j] != 0;
        p0 = t0 ? r.q0 : p0, p1 = t0 ? r.q1 : p1, p2 = t0 ? r.q2 : p2, p3 = t0 ? r.q3 : p3;
        if (K > 1) {
            wd_rot v = rot_step(q1[j], q1[RY + j], q1[2 * RY + j], q1[3 * RY + j], p0, p1, p2, p3);
            rq[1][0][u] = v.r0, rq[1][1][u] = v.r1, rq[1][2][u] = v.r2, rq[1][3][u] = v.r3;
            sc[1][u] = v.sc;
            big[1][u] = v.big;
            n_big += v.big;
            const int t1 = !masked || a1[j] != 0;
            p0 = t1 ? v.q0 : p0, p1 = t1 ? v.q1 : p1, p2 = t1 ? v.q2 : p2, p3 = t1 ? v.q3 : p3;
        }
        pq[j] = p0, pq[RS + j] = p1, pq[2 * RS + j] = p2, pq[3 * RS + j] = p3;
    }
    if (n_big != 0)
        for (int k = 0; k < K; k++)
            for (int u = 0; u < j1 - j0; u++) /* large rotations within one tick (of lanes that tick) */
                if ((!masked || as[k][j0 + u] != 0) && big[k][u] != 0)
                    sc[k][u] = rot_big(rq[k][0][u], rq[k][1][u], rq[k][2][u], rq[k][3][u]);
    wd_real *restrict pc = ln->prev_c, *restrict pe = ln->e_prev;
    const wd_real *restrict ms = ln->mass, *restrict in = ln->inertia;
    WD_SIMD
    for (int j = j0; j < j1; j++) {
        const int u = j - j0;
        wd_real px = pc[j], py = pc[RS + j], pz = pc[2 * RS + j], f0 = pe[j], f1 = pe[RS + j], f2 = pe[2 * RS + j];
        wd_real cx = c0[j], cy = c0[RY + j], cz = c0[2 * RY + j];
        wd_power e = seg_power(idt, cx, cy, cz, px, py, pz, rq[0][0][u], rq[0][1][u], rq[0][2][u], sc[0][u], ms[j], in[j],
                               in[RS + j], in[2 * RS + j], f0, f1, f2);
        ps[0][u] = e.ps;
        const int t0 = !masked || a0[j] != 0;
        px = t0 ? cx : px, py = t0 ? cy : py, pz = t0 ? cz : pz;
        f0 = t0 ? e.e0 : f0, f1 = t0 ? e.e1 : f1, f2 = t0 ? e.e2 : f2;
        if (K > 1) {
            cx = c1[j], cy = c1[RY + j], cz = c1[2 * RY + j];
            wd_power g = seg_power(idt, cx, cy, cz, px, py, pz, rq[1][0][u], rq[1][1][u], rq[1][2][u], sc[1][u], ms[j],
                                   in[j], in[RS + j], in[2 * RS + j], f0, f1, f2);
            ps[1][u] = g.ps;
            const int t1 = !masked || a1[j] != 0;
            px = t1 ? cx : px, py = t1 ? cy : py, pz = t1 ? cz : pz;
            f0 = t1 ? g.e0 : f0, f1 = t1 ? g.e1 : f1, f2 = t1 ? g.e2 : f2;
        }
        pc[j] = px, pc[RS + j] = py, pc[2 * RS + j] = pz, pe[j] = f0, pe[RS + j] = f1, pe[2 * RS + j] = f2;
    }
    for (int s = s0; s < s1; s++) { /* the sums in the segments' order */
        const wd_real *restrict e0 = ps[0] + (s - s0) * L, *restrict e1 = ps[1] + (s - s0) * L;
        wd_real *restrict rg0 = reg[0] + p->body->region[s] * L, *restrict rg1 = reg[1] + p->body->region[s] * L;
        WD_SIMD
        for (int l = 0; l < L; l++) {
            total[0][l] += e0[l];
            rg0[l] += e0[l];
            if (K > 1) {
                total[1][l] += e1[l];
                rg1[l] += e1[l];
            }
        }
    }
}

/* row i of every lane: the resampling between the last and current frames (weights am[k][l],
 * ap[k][l]) and the filter over the ticks k < K (its state in registers; kept where act[k][l] ==
 * 0 when masked; last_x = x when keep), its outputs into y0[l], y1[l] */
WD_INLINE void filter_row(const wd_sos f, wd_lanes *ln, const int L, const int masked, const int K, const int keep,
                          const int i, wd_real (*am)[WD_LANES], wd_real (*ap)[WD_LANES], wd_real (*act)[WD_LANES],
                          wd_real *restrict y0, wd_real *restrict y1)
{
    wd_real *restrict x0 = ln->last_x + i * L, *restrict zi0 = ln->zi0 + i * L, *restrict zi1 = ln->zi1 + i * L;
    const wd_real *restrict x1 = ln->x + i * L, *restrict a0 = act[0], *restrict a1 = act[1];
    WD_SIMD
    for (int l = 0; l < L; l++) {
        wd_real z0 = zi0[l], z1 = zi1[l];
        wd_sos_out u = sos_step(f, am[0][l] * x0[l] + ap[0][l] * x1[l], z0, z1);
        const int t0 = !masked || a0[l] != 0;
        z0 = t0 ? u.z0 : z0, z1 = t0 ? u.z1 : z1;
        y0[l] = u.y;
        if (K > 1) {
            wd_sos_out v = sos_step(f, am[1][l] * x0[l] + ap[1][l] * x1[l], z0, z1);
            const int t1 = !masked || a1[l] != 0;
            z0 = t1 ? v.z0 : z0, z1 = t1 ? v.z1 : z1;
            y1[l] = v.y;
        }
        zi0[l] = z0, zi1[l] = z1;
        if (keep) x0[l] = x1[l];
    }
}

/* the ticks k < K (1 or 2) of every lane: every channel's resampling and filter over the ticks
 * (one pass over the rows, the filter's state in registers), then seg_ticks SEG_CHUNK segments
 * at a time.  keep (unmasked, the frame's last ticks): every lane's frame becomes its last one
 * (last_x = x), in the same pass */
WD_INLINE void block_ticks(const wd_mech_params *p, wd_lanes *ln, const int L, const int masked, const int K,
                           const int keep, wd_real (*am)[WD_LANES], wd_real (*ap)[WD_LANES], wd_real (*act)[WD_LANES],
                           wd_real (*total)[WD_LANES], wd_real (*reg)[4 * WD_LANES])
{
    const int S = p->S;
    for (int k = 0; k < K; k++) {
        for (int l = 0; l < L; l++) total[k][l] = 0;
        for (int l = 0; l < 4 * L; l++) reg[k][l] = 0;
    }
    /* every row of every lane: the resampling between the last and current frames (weights
     * am[k][l], ap[k][l]) and the filter (kept where act[k][l] == 0 when masked), its output
     * value c of segment s at y[k][c][s L + l] (the rows of x: 3 S CoM values, segment first,
     * then 4 S quaternion values) */
    const wd_sos f = sos_coefs(p);
    wd_real y[WD_TK][7][WD_MAX_SEG * WD_LANES];
    /* segment by segment, its values c: the CoM's rows 3 s + c, then the quaternion's 3 S + 4 s + c - 3,
     * so the state is read in memory order (two sequential runs the hardware prefetcher follows; value
     * by value, rows 3 apart, a crowd of 10,000 took 1.76 against 1.43 us a member-frame) */
    for (int s = 0; s < S; s++) {
        if (ln->pf) wd_prefetch_step(ln->pf, s, S); /* a large crowd's hint for its next stages (wd_internal.h) */
        for (int c = 0; c < 7; c++)
            filter_row(f, ln, L, masked, K, keep, c < 3 ? 3 * s + c : 3 * S + 4 * s + c - 3, am, ap, act,
                       y[0][c] + s * L, y[1][c] + s * L);
    }
    wd_real as[WD_TK][WD_MAX_SEG * WD_LANES]; /* act over the segments' lanes */
    if (masked)
        for (int k = 0; k < K; k++)
            for (int s = 0; s < S; s++)
                for (int l = 0; l < L; l++) as[k][s * L + l] = act[k][l];
    const wd_real idt = (wd_real)1 / (wd_real)p->dt;
    for (int s = 0; s < S; s += SEG_CHUNK)
        seg_ticks(p, ln, L, masked, K, s, s + SEG_CHUNK < S ? s + SEG_CHUNK : S, idt, y, as, total, reg);
}

/* a work-window ring index (>= 0, so the modulo of a power of two is a mask) */
WD_INLINE int work_wrap(int i) { return (int)((unsigned)i % WD_WORK_CAP); }

/* after a tick of lane l: the sample counters, and the power into the work window and the frame */
WD_INLINE void member_after_tick(const wd_mech_params *p, wd_mech_member *m, int record, double tick, double total,
                              const double reg[4])
{
    int ok = m->n_hist >= 1, had = m->have_prev;
    if (m->n_hist < 2) m->n_hist++;
    if (!ok) return;
    m->have_prev = 1;
    if (!had || !record) return;
    double dt = p->dt, pdt = total * dt;
    if (m->work_n == WD_WORK_CAP) { /* cannot happen at window_s * rate < WD_WORK_CAP */
        m->work_sum -= m->work[m->work_head].v;
        m->work_head = work_wrap(m->work_head + 1);
        m->work_n--;
    }
    int slot = work_wrap(m->work_head + m->work_n);
    m->work[slot].t = tick;
    m->work[slot].v = pdt;
    m->work_n++;
    m->work_sum += pdt;
    while (m->work_n && m->work[m->work_head].t <= tick - p->window_s + 1e-6 * dt) {
        m->work_sum -= m->work[m->work_head].v;
        m->work_head = work_wrap(m->work_head + 1);
        m->work_n--;
    }
    m->frame.power_w = total;
    m->frame.power_w_per_kg = total / m->body_mass;
    /* libm's fmax: the inline wd_fmax here, 33 instructions fewer a crowd member, measured 20 %
     * more CPU time (N = 100, side by side; the cause not found) */
    m->frame.work_j = fmax(m->work_sum, 0.0);
    memcpy(m->frame.regions, reg, 4 * sizeof(double));
    m->frame.t_s = tick;
}

/* the filter's history of lane l (member m, its last frame at t0, this one at t): the first two
 * frames' line extended 0.5 s back (PREROLL_S), in closed form (wd_mech_params.pre_z, pre_y).
 * Of the three samples the reference passes through the differences (unrecorded) only the last
 * two leave anything: the second one's CoM and quaternion become the previous sample of the
 * third, whose energies and sample stay (the first one's are overwritten by the second's, which
 * do not depend on them; the second's energies only enter the third's power, never recorded).
 * One lane alone: the others keep computing in the block. */
WD_CLONES static void lane_preroll(const wd_mech_params *p, wd_lanes *ln, const int L, const int l, wd_mech_member *m,
                         double t0, double t)
{
    const int S = p->S, nx = p->nx;
    const wd_real idt = (wd_real)1 / (wd_real)p->dt, rt = (wd_real)(t - t0);
    const wd_real c10 = (wd_real)p->pre_y[1][0], c11 = (wd_real)p->pre_y[1][1], c20 = (wd_real)p->pre_y[2][0],
                  c21 = (wd_real)p->pre_y[2][1];
    const wd_real z00 = (wd_real)p->pre_z[0][0], z01 = (wd_real)p->pre_z[0][1], z10 = (wd_real)p->pre_z[1][0],
                  z11 = (wd_real)p->pre_z[1][1];
    wd_real y1[WD_X_MAX], y2[WD_X_MAX];
    WD_SIMD
    for (int i = 0; i < nx; i++) {
        const int j = i * L + l;
        wd_real x0 = ln->last_x[j], sl = (ln->x[j] - x0) / rt;
        y1[i] = c10 * x0 + c11 * sl;
        y2[i] = c20 * x0 + c21 * sl;
        ln->zi0[j] = z00 * x0 + z01 * sl;
        ln->zi1[j] = z10 * x0 + z11 * sl;
    }
    for (int s = 0; s < S; s++) {
        const wd_real *c1 = y1 + 3 * s, *q1 = y1 + 3 * S + 4 * s, *c2 = y2 + 3 * s, *q2 = y2 + 3 * S + 4 * s;
        const wd_quat u1 = quat_unit(q1[0], q1[1], q1[2], q1[3]); /* the second sample's, normalised */
        wd_rot r2 = rot_step(q2[0], q2[1], q2[2], q2[3], u1.q0, u1.q1, u1.q2, u1.q3);
        wd_real sc = r2.big != 0 ? rot_big(r2.r0, r2.r1, r2.r2, r2.r3) : r2.sc;
        const int RS = SEG_RS(L), j = s * L + l;
        const wd_real *in = ln->inertia + j;
        wd_power e = seg_power(idt, c2[0], c2[1], c2[2], c1[0], c1[1], c1[2], r2.r0, r2.r1, r2.r2, sc, ln->mass[j],
                               in[0], in[RS], in[2 * RS], 0, 0, 0);
        wd_real *pc = ln->prev_c + j, *pq = ln->prev_q + j, *pe = ln->e_prev + j;
        pc[0] = c2[0], pc[RS] = c2[1], pc[2 * RS] = c2[2];
        pq[0] = r2.q0, pq[RS] = r2.q1, pq[2 * RS] = r2.q2, pq[3 * RS] = r2.q3;
        pe[0] = e.e0, pe[RS] = e.e1, pe[2 * RS] = e.e2;
    }
    const double none[4] = {0, 0, 0, 0};
    for (int k = 0; k < 3; k++) member_after_tick(p, m, 0, t0, 0.0, none); /* the sample counters */
    m->tick = t0;
    m->have_zi = 1;
}

enum { LANE_IDLE, LANE_TICK };

/* the glitch and pose-cut verdict on a frame of member m: jump its largest segment step (segments
 * with mass), acc the mass-weighted sum of its squared deviations from the last velocity.  1:
 * the frame is taken (the cut test's running mean updated); 0: dropped (counted; at the third in a
 * row the caller restarts the member) */
WD_INLINE int member_verdict(wd_mech_member *m, double jump, double acc, double dt_f)
{
    double dev_m = 0.0;
    int cut = 0;
    if (m->have_last_v) { /* a pose cut: a loop seam, a take change (mechanics.LIVE_CUT_M, LIVE_CUT_RATIO) */
        dev_m = sqrt(acc);
        /* before the running mean exists (the 3rd frame after a restart) the ratio test has
         * nothing to compare with: the absolute threshold decides */
        cut = dev_m > 0.04 && (!m->have_dev_mean || dev_m > 10.0 * m->dev_mean);
    }
    if (cut || jump > 0.25 + 40.0 * dt_f) { /* GLITCH_M + MAX_SEGMENT_SPEED_M_S dt */
        m->glitches++;
        m->rejected++;
        return 0;
    }
    m->glitches = 0;
    if (m->have_last_v) {
        double a = fmin(1.0, dt_f / 1.0); /* LIVE_CUT_MEAN_S */
        m->dev_mean = m->have_dev_mean ? (1 - a) * m->dev_mean + a * dev_m : dev_m;
        m->have_dev_mean = 1;
    }
    return 1;
}

/* one frame of the lanes' members mem[l] (NULL: none) at time t: gp, gr, gs, sc their poses
 * as lanes_state takes them (every lane's values finite, also where no member is) */
WD_INLINE void push_block(const wd_mech_params *p, wd_lanes *ln, const int L, wd_mech_member *const *mem,
                          const double *gp, const double *gr, const size_t gs, const double *sc, double t,
                          wd_mech_frame *out)
{
    const int S = p->S, nx = p->nx;
    int state[WD_LANES], n[WD_LANES], kmax = 0;
    /* the lanes that take this frame; the others (no member, an old frame) compute on a copy of
     * the first one's pose and keep their state */
    int live[WD_LANES], first = -1;
    double hl[WD_LANES], dtf[WD_LANES], ok[WD_LANES];
    for (int l = 0; l < L; l++) {
        wd_mech_member *m = mem[l];
        state[l] = LANE_IDLE;
        n[l] = 0;
        live[l] = m && !(m->have_last && t <= m->last_t);
        if (m && !live[l]) out[l] = m->frame;
        if (live[l] && first < 0) first = l;
        hl[l] = live[l] && m->have_last;
    }
    if (first < 0) return;
    lanes_state(p, ln, L, gp, gr, gs, sc, hl);
    for (int l = 0; l < L; l++) {
        wd_mech_member *m = mem[l];
        dtf[l] = 1.0;
        ok[l] = 0.0;
        if (!live[l]) continue;
        if (!m->have_last || t - m->last_t > p->max_gap_s) {
            lane_restart(nx, L, l, ln, m, t);
            out[l] = m->frame;
            live[l] = 0;
            continue;
        }
        dtf[l] = t - m->last_t;
    }
    /* the glitch and pose-cut tests' sums over the segments, every lane at once: the largest
     * segment step (segments with mass) and the mass-weighted deviation from the last velocity */
    double jump[WD_LANES], acc[WD_LANES];
    for (int l = 0; l < L; l++) jump[l] = acc[l] = 0.0;
    for (int s = 0; s < S; s++) {
        const wd_real *restrict xa = ln->x + 3 * s * L, *restrict xb = ln->last_x + 3 * s * L;
        const double *restrict mw = ln->mass_w + s * L, *restrict lv = ln->last_v + 3 * s * L;
        WD_SIMD
        for (int l = 0; l < L; l++) {
            double d0 = (double)xa[l] - (double)xb[l], d1 = (double)xa[L + l] - (double)xb[L + l],
                   d2 = (double)xa[2 * L + l] - (double)xb[2 * L + l];
            double dd = sqrt((d0 * d0 + d1 * d1) + d2 * d2);
            jump[l] = dd > jump[l] && mw[l] > 0 ? dd : jump[l];
            double e0 = d0 - lv[l] * dtf[l], e1 = d1 - lv[L + l] * dtf[l], e2 = d2 - lv[2 * L + l] * dtf[l];
            acc[l] = ((acc[l] + e0 * e0 * mw[l]) + e1 * e1 * mw[l]) + e2 * e2 * mw[l];
        }
    }
    for (int l = 0; l < L; l++) {
        wd_mech_member *m = mem[l];
        if (!live[l]) continue;
        if (!member_verdict(m, jump[l], acc[l], dtf[l])) {
            if (m->glitches >= 3) lane_restart(nx, L, l, ln, m, t);
            out[l] = m->frame;
            continue;
        }
        ok[l] = 1.0;
        m->have_last_v = 1;
        state[l] = LANE_TICK;
        if (!m->have_zi) lane_preroll(p, ln, L, l, m, m->last_t, t);
        n[l] = (int)floor((t - m->tick) / p->dt + 1e-9);
        if (n[l] > kmax) kmax = n[l];
    }
    for (int i = 0; i < 3 * S; i++) { /* the accepted lanes' velocities, for the next cut test */
        const wd_real *restrict xa = ln->x + i * L, *restrict xb = ln->last_x + i * L;
        double *restrict lv = ln->last_v + i * L;
        WD_SIMD
        for (int l = 0; l < L; l++) {
            double v = ((double)xa[l] - (double)xb[l]) / dtf[l];
            lv[l] = ok[l] != 0 ? v : lv[l];
        }
    }
    int kept = 0; /* last_x = x done by the last ticks' pass */
    for (int k0 = 0; k0 < kmax; k0 += WD_TK) { /* the ticks, WD_TK at a time */
        const int K = kmax - k0 < WD_TK ? kmax - k0 : WD_TK;
        wd_real am[WD_TK][WD_LANES], ap[WD_TK][WD_LANES], act[WD_TK][WD_LANES], total[WD_TK][WD_LANES],
            reg[WD_TK][4 * WD_LANES];
        double tick[WD_TK][WD_LANES];
        /* masked: a member with a filter state does not tick at one of these ticks (the
         * kernel's selects keep its state); all: every member ticks at every one.  A member
         * without a state (have_zi 0: restarted, its preroll to come, which rewrites it) is
         * stepped with the others, its state unread until then. */
        int masked = 0, all = 1;
        for (int k = 0; k < K; k++)
            for (int l = 0; l < L; l++) {
                act[k][l] = state[l] == LANE_TICK && k0 + k + 1 <= n[l];
                double a = 0.0;
                tick[k][l] = 0.0;
                if (act[k][l] != 0) {
                    tick[k][l] = mem[l]->tick + p->dt * (k0 + k + 1);
                    a = (tick[k][l] - mem[l]->last_t) / (t - mem[l]->last_t);
                }
                am[k][l] = (wd_real)(1 - a);
                ap[k][l] = (wd_real)a;
                masked |= mem[l] && mem[l]->have_zi && act[k][l] == 0;
                all &= !mem[l] || act[k][l] != 0;
            }
        if (masked || (!all && K == 1)) {
            if (K == 1) block_ticks(p, ln, L, 1, 1, 0, am, ap, act, total, reg);
            else block_ticks(p, ln, L, 1, WD_TK, 0, am, ap, act, total, reg);
        } else if (!all || k0 + K < kmax) /* not every member takes the frame, or ticks follow in another pass */
            block_ticks(p, ln, L, 0, WD_TK, 0, am, ap, act, total, reg);
        else { /* every member ticks at the frame's last ticks, so every one takes the frame */
            if (K == 1) block_ticks(p, ln, L, 0, 1, 1, am, ap, act, total, reg);
            else block_ticks(p, ln, L, 0, WD_TK, 1, am, ap, act, total, reg);
            kept = 1;
        }
        for (int k = 0; k < K; k++)
            for (int l = 0; l < L; l++)
                if (act[k][l] != 0) {
                    double r4[4] = {reg[k][l], reg[k][L + l], reg[k][2 * L + l], reg[k][3 * L + l]};
                    member_after_tick(p, mem[l], 1, tick[k][l], total[k][l], r4);
                }
    }
    int n_upd = 0;
    for (int l = 0; l < L; l++) {
        if (state[l] != LANE_TICK) continue;
        wd_mech_member *m = mem[l];
        if (n[l] > 0) m->tick = m->tick + p->dt * n[l];
        m->last_t = t;
        out[l] = m->frame;
        n_upd++;
    }
    if (kept) return;
    if (n_upd == L) memcpy(ln->last_x, ln->x, (size_t)(nx * L) * sizeof(wd_real));
    else if (n_upd) { /* the lanes that took the frame keep it as their last one (a select) */
        double tk[WD_LANES];
        for (int l = 0; l < L; l++) tk[l] = state[l] == LANE_TICK;
        for (int i = 0; i < nx; i++) {
            wd_real *restrict d = ln->last_x + i * L;
            const wd_real *restrict x = ln->x + i * L;
            WD_SIMD
            for (int l = 0; l < L; l++) d[l] = tk[l] != 0 ? x[l] : d[l];
        }
    }
}

/* ================================================================ a character alone
 * A lane of its own (L = 1) is laid out with its segments as the fastest index, padded to whole
 * 32-byte vectors: value r of segment s at [r R + s], R = WD_SOLO_SEG, and every loop runs over
 * SP = S rounded up to WD_SOLO_V segments (pads: no mass, the identity frame, attached to joint
 * 0, no CoM term; computed and never summed), so the loops over the segments are whole SIMD
 * vectors with no remainder.  The CoM terms are gathered by the joint indices solo_layout
 * stores, the attached joints' rotations loaded whole four segments at a time and transposed; a
 * frame's state x and the last one's swap buffers (own_x, last_x), no copy.  The ticks run two
 * at a time over the segments (solo_ticks); the sums over
 * segments (the power, the regions, the cut test) are then taken in the segments' order, the
 * reference's, so the values are the crowd's to the last bit. */
/* after the per-segment rows of the solo index: the CoM terms summed over the segments at once
 * (NK_VEC: term k while more than two segments have one), and the range of the segments with
 * more (the trunk, its third joint: the point between the hips), summed one by one */
#define SOLO_IX_NK_VEC ((WD_MAX_K + 3) * WD_SOLO_SEG)
#define SOLO_IX_EX_LO (SOLO_IX_NK_VEC + 1)
#define SOLO_IX_EX_HI (SOLO_IX_NK_VEC + 2)
/* the padded length of the common case: 14 de Leva segments and up to two loads */
#define SOLO_SP_COMMON 16
_Static_assert(SOLO_SP_COMMON % WD_SOLO_V == 0 && SOLO_SP_COMMON <= WD_SOLO_SEG, "whole vectors of segments");
_Static_assert(SOLO_SP_COMMON % 4 == 0 && WD_SOLO_SEG % 4 == 0, "the rotations are transposed four segments at a time");

static void solo_layout(const wd_lanes *ln, const wd_body *b, double total)
{
    double *ix = solo_index(ln);
    int n = 0;
    for (int s = 0; s < b->n_seg; s++) {
        if (!(b->mass[s] > 0)) continue; /* a load of 0 kg: it adds exactly 0 to every sum */
        for (int k = 0; k < WD_MAX_K; k++) {
            const int on = k < b->nk[s];
            ix[k * WD_SOLO_SEG + n] = on ? 3 * b->cidx[s][k] : 0;
            ln->cw[k * WD_SOLO_SEG + n] = on ? b->cw[s][k] : 0.0;
        }
        ix[WD_MAX_K * WD_SOLO_SEG + n] = 4 * b->attach[s];
        ix[(WD_MAX_K + 1) * WD_SOLO_SEG + n] = b->region[s];
        ix[(WD_MAX_K + 2) * WD_SOLO_SEG + n] = b->nk[s];
        ln->mass_w[n] = b->mass[s] / total;
        ln->mass[n] = (wd_real)b->mass[s];
        for (int c = 0; c < 3; c++) {
            ln->offset[c * WD_SOLO_SEG + n] = b->offset[s][c];
            ln->inertia[c * WD_SOLO_SEG + n] = (wd_real)b->inertia[s][c];
        }
        for (int c = 0; c < 4; c++) ln->frame_q[c * WD_SOLO_SEG + n] = b->frame_q[s][c];
        n++;
    }
    for (int i = n; i < WD_SOLO_SEG; i++) { /* the pads */
        for (int k = 0; k < WD_MAX_K; k++) ix[k * WD_SOLO_SEG + i] = 0, ln->cw[k * WD_SOLO_SEG + i] = 0.0;
        ix[WD_MAX_K * WD_SOLO_SEG + i] = ix[(WD_MAX_K + 1) * WD_SOLO_SEG + i] = ix[(WD_MAX_K + 2) * WD_SOLO_SEG + i] = 0;
        ln->mass_w[i] = 0.0;
        ln->mass[i] = 0;
        for (int c = 0; c < 3; c++) ln->offset[c * WD_SOLO_SEG + i] = 0.0, ln->inertia[c * WD_SOLO_SEG + i] = 0;
        for (int c = 0; c < 4; c++) ln->frame_q[c * WD_SOLO_SEG + i] = c == 3;
    }
    int nv = 0, more = n;
    for (; nv < WD_MAX_K && more > 2; nv++) {
        more = 0;
        for (int i = 0; i < n; i++) more += ix[(WD_MAX_K + 2) * WD_SOLO_SEG + i] > nv + 1;
    }
    /* summed at once, a term of weight 0 counts as missing: none is (de Leva's fractions lie
     * strictly between 0 and 1), else every term is summed one by one */
    for (int k = 0; k < nv; k++)
        for (int i = 0; i < n; i++)
            if (k < ix[(WD_MAX_K + 2) * WD_SOLO_SEG + i] && ln->cw[k * WD_SOLO_SEG + i] == 0.0) nv = 0;
    int lo = n, hi = 0;
    for (int i = 0; i < n; i++)
        if (ix[(WD_MAX_K + 2) * WD_SOLO_SEG + i] > nv) lo = i < lo ? i : lo, hi = i + 1;
    ix[SOLO_IX_NK_VEC] = nv;
    ix[SOLO_IX_EX_LO] = lo < hi ? lo : 0;
    ix[SOLO_IX_EX_HI] = hi;
}

/* v where the mask is all ones, +0 where it is 0 (a select in bits: as a conditional, gcc loads v
 * only where it is taken, a masked gather it does not vectorize) */
WD_INLINE double solo_mask(const double v, const uint64_t mask)
{
    uint64_t u;
    memcpy(&u, &v, sizeof u);
    u &= mask;
    double o;
    memcpy(&o, &u, sizeof o);
    return o;
}

/* four doubles in one value (GNU C vectors: AVX2's clones load and shuffle them in one register,
 * the baseline in two SSE2 halves, WebAssembly in two SIMD128 ones) */
#if defined(__GNUC__) && defined(__has_builtin)
#if __has_builtin(__builtin_shufflevector)
#define WD_V4 1
typedef double wd_v4 __attribute__((vector_size(32)));
#endif
#endif

/* the segments' CoMs and orientations (body.segment_state, lanes_state's arithmetic) into x */
WD_INLINE void solo_state(wd_lanes *ln, const int SP, const double *restrict pos,
                          const double *restrict rot, int have_last)
{
    const double *restrict cw = ln->cw, *restrict off = ln->offset, *restrict fq = ln->frame_q,
                 *restrict ix = solo_index(ln);
    const int nk = (int)ix[SOLO_IX_NK_VEC], R = WD_SOLO_SEG;
    const int hl = have_last != 0;
    const wd_real *restrict pq = ln->last_x + 3 * WD_SOLO_SEG;
    wd_real *restrict xc = ln->own_x, *restrict xq = ln->own_x + 3 * WD_SOLO_SEG;
    /* the joints' weighted sum, as body.segment_state and the crowd add it (from 0, term by
     * term): the first terms over the segments at once, a missing one (weight 0, joint 0; the
     * pads') adding an exact 0 (masked: 0 x joint 0 would be NaN for a joint that is not finite,
     * a pose far out and rescaled), then the few segments' further terms one by one.  So each
     * segment adds its own terms only: the crowd's sums to the last bit, whatever the pose. */
    double com[3][WD_SOLO_SEG];
    for (int c = 0; c < 3; c++)
        for (int s = 0; s < SP; s++) com[c][s] = 0.0;
    for (int k = 0; k < nk; k++) {
        const double *restrict ik = ix + k * WD_SOLO_SEG, *restrict wk = cw + k * WD_SOLO_SEG;
        WD_SIMD
        for (int s = 0; s < SP; s++) {
            const int j = (int)ik[s];
            const double w = wk[s];
            const uint64_t on = (uint64_t)0 - (uint64_t)(w != 0.0); /* all ones, or 0 */
            com[0][s] += solo_mask(pos[j] * w, on);
            com[1][s] += solo_mask(pos[j + 1] * w, on);
            com[2][s] += solo_mask(pos[j + 2] * w, on);
        }
    }
    for (int s = (int)ix[SOLO_IX_EX_LO]; s < (int)ix[SOLO_IX_EX_HI]; s++)
        for (int k = nk; k < (int)ix[(WD_MAX_K + 2) * WD_SOLO_SEG + s]; k++) {
            const int j = (int)ix[k * WD_SOLO_SEG + s];
            const double w = cw[k * WD_SOLO_SEG + s];
            com[0][s] += pos[j] * w;
            com[1][s] += pos[j + 1] * w;
            com[2][s] += pos[j + 2] * w;
        }
    const double *restrict ir = ix + WD_MAX_K * WD_SOLO_SEG;
    /* the attached joints' rotations, each segment's a row ra[c][s]: four segments' quaternions
     * loaded whole and transposed (the loop over the segments reading them by their indices
     * loaded each value alone: ~30 instructions for four segments, ~20 this way) */
    double ra[4][WD_SOLO_SEG];
#if defined(__GNUC__) && defined(WD_V4) /* (the test of __GNUC__ again: the portability scan reads this #if) */
    for (int g = 0; g < SP; g += 4) {
        wd_v4 v0, v1, v2, v3;
        memcpy(&v0, rot + (int)ir[g], sizeof v0);
        memcpy(&v1, rot + (int)ir[g + 1], sizeof v1);
        memcpy(&v2, rot + (int)ir[g + 2], sizeof v2);
        memcpy(&v3, rot + (int)ir[g + 3], sizeof v3);
        const wd_v4 t0 = __builtin_shufflevector(v0, v1, 0, 4, 2, 6), t1 = __builtin_shufflevector(v0, v1, 1, 5, 3, 7),
                    t2 = __builtin_shufflevector(v2, v3, 0, 4, 2, 6), t3 = __builtin_shufflevector(v2, v3, 1, 5, 3, 7);
        const wd_v4 X = __builtin_shufflevector(t0, t2, 0, 1, 4, 5), Z = __builtin_shufflevector(t0, t2, 2, 3, 6, 7),
                    Y = __builtin_shufflevector(t1, t3, 0, 1, 4, 5), W = __builtin_shufflevector(t1, t3, 2, 3, 6, 7);
        memcpy(ra[0] + g, &X, sizeof X);
        memcpy(ra[1] + g, &Y, sizeof Y);
        memcpy(ra[2] + g, &Z, sizeof Z);
        memcpy(ra[3] + g, &W, sizeof W);
    }
#else
    for (int s = 0; s < SP; s++)
        for (int c = 0; c < 4; c++) ra[c][s] = rot[(int)ir[s] + c];
#endif
    WD_SIMD
    for (int s = 0; s < SP; s++) {
        seg_pose(ra[0][s], ra[1][s], ra[2][s], ra[3][s], off[s], off[R + s], off[2 * R + s], fq[s], fq[R + s],
                 fq[2 * R + s], fq[3 * R + s], pq[s], pq[R + s], pq[2 * R + s], pq[3 * R + s], hl, com[0][s], com[1][s],
                 com[2][s], xc + s, xq + s, R);
    }
}

/* the ticks k < K (1 or 2) of a character alone: the resampled input am[k] last_x + ap[k] x
 * through the filter (or, yg, the filtered sample given: the preroll's, K = 1), the rotations,
 * energies and power of every segment (the crowd's helpers: sos_step, rot_step's three parts,
 * seg_power), each tick's summed in the segments' order into member_after_tick.  In stages over
 * all the segments, the filter's state and the previous sample kept over the ticks within a
 * stage: a stage's chains are short, so the segment vectors overlap in the CPU (one pass per
 * vector with the whole chain ran at 1.60 us per frame, the stages at 1.46).  The rotation is
 * three stages (normalise, relative rotation, angle): as one its chain (two square roots and two
 * divisions deep, then the series) left the vectors waiting on each other (1.230 -> 1.168 us
 * per frame split, alternated). */
WD_INLINE void solo_ticks(const wd_mech_params *p, wd_lanes *ln, wd_mech_member *m, const int S, const int SP,
                          const int K, const wd_real *am, const wd_real *ap, const wd_real *restrict yg, int record,
                          const double *tick)
{
    const int R = WD_SOLO_SEG;
    const double *rg = solo_index(ln) + (WD_MAX_K + 1) * WD_SOLO_SEG;
    const wd_sos f = sos_coefs(p);
    const wd_real idt = (wd_real)1 / (wd_real)p->dt;
    const wd_real *restrict lx = ln->last_x, *restrict xx = ln->own_x, *restrict ms = ln->mass,
                            *restrict in = ln->inertia;
    wd_real *restrict zi0 = ln->zi0, *restrict zi1 = ln->zi1, *restrict pc = ln->prev_c, *restrict pq = ln->prev_q,
            *restrict pe = ln->e_prev;
    wd_real yb[WD_TK][7 * WD_SOLO_SEG], rq[WD_TK][4][WD_SOLO_SEG], sc[WD_TK][WD_SOLO_SEG], big[WD_TK][WD_SOLO_SEG],
        ps[WD_TK][WD_SOLO_SEG], n_big = 0;
    const wd_real *restrict y0 = yg ? yg : yb[0], *restrict y1 = yb[1];
    if (!yg) {
        const wd_real am0 = am[0], ap0 = ap[0], am1 = am[K - 1], ap1 = ap[K - 1];
        wd_real *restrict u0 = yb[0], *restrict u1 = yb[1];
        for (int c = 0; c < 7; c++) {
            WD_SIMD
            for (int s = 0; s < SP; s++) {
                const int j = c * R + s;
                wd_sos_out u = sos_step(f, am0 * lx[j] + ap0 * xx[j], zi0[j], zi1[j]);
                u0[j] = u.y;
                if (K > 1) {
                    u = sos_step(f, am1 * lx[j] + ap1 * xx[j], u.z0, u.z1);
                    u1[j] = u.y;
                }
                zi0[j] = u.z0, zi1[j] = u.z1;
            }
        }
    }
    wd_real un[WD_TK][4][WD_SOLO_SEG];
    WD_SIMD
    for (int s = 0; s < SP; s++) { /* the filtered quaternions normalised (both ticks': independent) */
        wd_quat u = quat_unit(y0[3 * R + s], y0[4 * R + s], y0[5 * R + s], y0[6 * R + s]);
        un[0][0][s] = u.q0, un[0][1][s] = u.q1, un[0][2][s] = u.q2, un[0][3][s] = u.q3;
        if (K > 1) {
            u = quat_unit(y1[3 * R + s], y1[4 * R + s], y1[5 * R + s], y1[6 * R + s]);
            un[1][0][s] = u.q0, un[1][1][s] = u.q1, un[1][2][s] = u.q2, un[1][3][s] = u.q3;
        }
    }
    wd_real sn[WD_TK][WD_SOLO_SEG], ir3[WD_TK][WD_SOLO_SEG];
    WD_SIMD
    for (int s = 0; s < SP; s++) { /* each against the one before it */
        const wd_quat u0 = {un[0][0][s], un[0][1][s], un[0][2][s], un[0][3][s]};
        wd_rel r = rot_rel(u0, pq[s], pq[R + s], pq[2 * R + s], pq[3 * R + s]);
        rq[0][0][s] = r.r0, rq[0][1][s] = r.r1, rq[0][2][s] = r.r2, rq[0][3][s] = r.r3;
        sn[0][s] = r.sn, ir3[0][s] = r.ir3;
        wd_quat u = u0;
        if (K > 1) {
            u = (wd_quat){un[1][0][s], un[1][1][s], un[1][2][s], un[1][3][s]};
            r = rot_rel(u, u0.q0, u0.q1, u0.q2, u0.q3);
            rq[1][0][s] = r.r0, rq[1][1][s] = r.r1, rq[1][2][s] = r.r2, rq[1][3][s] = r.r3;
            sn[1][s] = r.sn, ir3[1][s] = r.ir3;
        }
        pq[s] = u.q0, pq[R + s] = u.q1, pq[2 * R + s] = u.q2, pq[3 * R + s] = u.q3;
    }
    WD_SIMD_REDUCE(+ : n_big)
    for (int s = 0; s < SP; s++) {
        wd_angle a = rot_angle(rq[0][3][s], sn[0][s], ir3[0][s]);
        sc[0][s] = a.sc;
        big[0][s] = a.big;
        n_big += a.big; /* a count: exact in any order */
        if (K > 1) {
            a = rot_angle(rq[1][3][s], sn[1][s], ir3[1][s]);
            sc[1][s] = a.sc;
            big[1][s] = a.big;
            n_big += a.big;
        }
    }
    if (n_big != 0)
        for (int k = 0; k < K; k++)
            for (int s = 0; s < S && s < SP; s++) /* large rotations within one tick */
                if (big[k][s] != 0) sc[k][s] = rot_big(rq[k][0][s], rq[k][1][s], rq[k][2][s], rq[k][3][s]);
    WD_SIMD
    for (int s = 0; s < SP; s++) {
        wd_real px = pc[s], py = pc[R + s], pz = pc[2 * R + s], cx = y0[s], cy = y0[R + s], cz = y0[2 * R + s];
        wd_power e = seg_power(idt, cx, cy, cz, px, py, pz, rq[0][0][s], rq[0][1][s], rq[0][2][s], sc[0][s], ms[s],
                               in[s], in[R + s], in[2 * R + s], pe[s], pe[R + s], pe[2 * R + s]);
        ps[0][s] = e.ps;
        if (K > 1) {
            px = cx, py = cy, pz = cz, cx = y1[s], cy = y1[R + s], cz = y1[2 * R + s];
            e = seg_power(idt, cx, cy, cz, px, py, pz, rq[1][0][s], rq[1][1][s], rq[1][2][s], sc[1][s], ms[s], in[s],
                          in[R + s], in[2 * R + s], e.e0, e.e1, e.e2);
            ps[1][s] = e.ps;
        }
        pc[s] = cx, pc[R + s] = cy, pc[2 * R + s] = cz, pe[s] = e.e0, pe[R + s] = e.e1, pe[2 * R + s] = e.e2;
    }
    wd_real total[WD_TK] = {0, 0}, reg[WD_TK][4] = {{0, 0, 0, 0}, {0, 0, 0, 0}};
    for (int s = 0; s < S && s < SP; s++) { /* both ticks' sums in one pass */
        const int r = (int)rg[s];
        total[0] += ps[0][s];
        reg[0][r] += ps[0][s];
        if (K > 1) {
            total[1] += ps[1][s];
            reg[1][r] += ps[1][s];
        }
    }
    for (int k = 0; k < K; k++) {
        double r4[4] = {reg[k][0], reg[k][1], reg[k][2], reg[k][3]};
        member_after_tick(p, m, record, tick[k], total[k], r4);
    }
}

/* the frame becomes the last one: its buffer and last_x's swap (no copy) */
WD_INLINE void solo_keep(wd_lanes *ln)
{
    wd_real *const last = ln->last_x;
    ln->last_x = ln->own_x;
    ln->own_x = last;
}

/* the filter restarts at this frame (lane_restart for a lane alone) */
WD_INLINE void solo_restart(wd_lanes *ln, wd_mech_member *m, double t)
{
    wd_mech_member_reset(m);
    m->have_last = 1;
    m->last_t = m->tick = t;
    solo_keep(ln);
}

/* one frame of a character alone (SP: its segments padded, a constant in each use) */
WD_INLINE void solo_frame(const wd_mech_params *p, wd_lanes *ln, wd_mech_member *m, const double *pos,
                          const double *rot, double t, wd_mech_frame *out, const int SP)
{
    const int S = m->n_seg_used, R = WD_SOLO_SEG;
    if (m->have_last && t <= m->last_t) { *out = m->frame; return; }
    solo_state(ln, SP, pos, rot, m->have_last);
    if (!m->have_last || t - m->last_t > p->max_gap_s) {
        solo_restart(ln, m, t);
        *out = m->frame;
        return;
    }
    /* the glitch and pose-cut tests: per segment over the segments, summed in their order; the
     * largest step is the square root of the largest squared step (sqrt is monotonic and
     * correctly rounded, so the same bits as the largest of the roots: one root, not 16) */
    const double dt_f = t - m->last_t;
    const wd_real *restrict xa = ln->own_x, *restrict xb = ln->last_x;
    const double *restrict mw = ln->mass_w;
    double *restrict lv = ln->last_v;
    double dd[WD_SOLO_SEG], t0[WD_SOLO_SEG], t1[WD_SOLO_SEG], t2[WD_SOLO_SEG];
    WD_SIMD
    for (int s = 0; s < SP; s++) {
        double d0 = (double)xa[s] - (double)xb[s], d1 = (double)xa[R + s] - (double)xb[R + s],
               d2 = (double)xa[2 * R + s] - (double)xb[2 * R + s];
        dd[s] = (d0 * d0 + d1 * d1) + d2 * d2;
        double e0 = d0 - lv[s] * dt_f, e1 = d1 - lv[R + s] * dt_f, e2 = d2 - lv[2 * R + s] * dt_f;
        t0[s] = e0 * e0 * mw[s], t1[s] = e1 * e1 * mw[s], t2[s] = e2 * e2 * mw[s];
    }
    double jump2 = 0.0, acc = 0.0;
    for (int s = 0; s < S; s++) {
        if (dd[s] > jump2 && mw[s] > 0) jump2 = dd[s];
        acc = ((acc + t0[s]) + t1[s]) + t2[s];
    }
    if (!member_verdict(m, sqrt(jump2), acc, dt_f)) {
        if (m->glitches >= 3) solo_restart(ln, m, t);
        *out = m->frame;
        return;
    }
    for (int c = 0; c < 3; c++) {
        WD_SIMD
        for (int s = 0; s < SP; s++) lv[c * R + s] = ((double)xa[c * R + s] - (double)xb[c * R + s]) / dt_f;
    }
    m->have_last_v = 1;
    if (!m->have_zi) {
        /* the filter's history: the first two frames' line extended 0.5 s back (PREROLL_S), in
         * closed form (wd_mech_params.pre_z, pre_y).  Of the reference's three samples only the
         * last two leave state (lane_preroll): the second one's CoM and normalised quaternion
         * are the previous sample of the third, which is stepped (not recorded) */
        const double t0s = m->last_t;
        m->tick = t0s;
        wd_real slope[7 * WD_SOLO_SEG], y[7 * WD_SOLO_SEG];
        const wd_real dts = (wd_real)(t - t0s);
        const wd_real *restrict lx = ln->last_x, *restrict xx = ln->own_x;
        WD_SIMD
        for (int j = 0; j < 7 * R; j++) slope[j] = (xx[j] - lx[j]) / dts;
        const wd_real c10 = (wd_real)p->pre_y[1][0], c11 = (wd_real)p->pre_y[1][1], c20 = (wd_real)p->pre_y[2][0],
                      c21 = (wd_real)p->pre_y[2][1];
        wd_real *restrict pc = ln->prev_c, *restrict pq = ln->prev_q;
        WD_SIMD
        for (int j = 0; j < 7 * R; j++) y[j] = c10 * lx[j] + c11 * slope[j]; /* the second sample */
        for (int j = 0; j < 3 * R; j++) pc[j] = y[j];
        WD_SIMD
        for (int s = 0; s < SP; s++) {
            const wd_quat u = quat_unit(y[3 * R + s], y[4 * R + s], y[5 * R + s], y[6 * R + s]);
            pq[s] = u.q0, pq[R + s] = u.q1, pq[2 * R + s] = u.q2, pq[3 * R + s] = u.q3;
        }
        WD_SIMD
        for (int j = 0; j < 7 * R; j++) y[j] = c20 * lx[j] + c21 * slope[j]; /* the third */
        const double none[4] = {0, 0, 0, 0};
        for (int k = 0; k < 2; k++) member_after_tick(p, m, 0, t0s, 0.0, none); /* the first two's counters */
        solo_ticks(p, ln, m, S, SP, 1, NULL, NULL, y, 0, &t0s);
        const wd_real z00 = (wd_real)p->pre_z[0][0], z01 = (wd_real)p->pre_z[0][1], z10 = (wd_real)p->pre_z[1][0],
                      z11 = (wd_real)p->pre_z[1][1];
        for (int j = 0; j < 7 * R; j++) {
            wd_real x0 = lx[j], sl = slope[j];
            ln->zi0[j] = z00 * x0 + z01 * sl;
            ln->zi1[j] = z10 * x0 + z11 * sl;
        }
        m->tick = t0s;
        m->have_zi = 1;
    }
    const int n = (int)floor((t - m->tick) / p->dt + 1e-9);
    for (int k = 1; k <= n; k += WD_TK) { /* the ticks two at a time (60 fps: a frame's two) */
        const int K = n - k + 1 < WD_TK ? n - k + 1 : WD_TK;
        double tick[WD_TK];
        wd_real am[WD_TK], ap[WD_TK];
        for (int i = 0; i < K; i++) {
            tick[i] = m->tick + p->dt * (k + i);
            const double a = (tick[i] - m->last_t) / (t - m->last_t);
            am[i] = (wd_real)(1 - a), ap[i] = (wd_real)a;
        }
        if (K == WD_TK) solo_ticks(p, ln, m, S, SP, WD_TK, am, ap, NULL, 1, tick);
        else solo_ticks(p, ln, m, S, SP, 1, am, ap, NULL, 1, tick);
    }
    if (n > 0) m->tick = m->tick + p->dt * n;
    m->last_t = t;
    *out = m->frame;
    solo_keep(ln);
}

/* 14 segments (16 padded: up to two loads) or 17 (three loads), the loops' lengths known to the
 * compiler; the rare second case in a function of its own, so the common one's code is half as
 * large (with both in one function, its CPU time depended on where the code fell by 20 %) */
WD_CLONES static void push_solo_17(const wd_mech_params *p, wd_lanes *ln, wd_mech_member *m, const double *pos,
                                   const double *rot, double t, wd_mech_frame *out)
{
    solo_frame(p, ln, m, pos, rot, t, out, WD_SOLO_SEG);
}

WD_CLONES static void push_solo(const wd_mech_params *p, wd_lanes *ln, wd_mech_member *m, const double *pos,
                                const double *rot, double t, wd_mech_frame *out)
{
    if (m->n_seg_used <= SOLO_SP_COMMON) solo_frame(p, ln, m, pos, rot, t, out, SOLO_SP_COMMON);
    else push_solo_17(p, ln, m, pos, rot, t, out);
}

/* pairs of values: 2 doubles in one SIMD register (SSE2, SIMD128; AVX2's clones too) */
#if defined(__GNUC__) && defined(__has_builtin)
#if __has_builtin(__builtin_shufflevector)
#define WD_PAIRS 1
typedef double wd_pair __attribute__((vector_size(16)));
WD_INLINE wd_pair pair_load(const double *p)
{
    wd_pair v;
    memcpy(&v, p, sizeof v);
    return v;
}
WD_INLINE void pair_store(double *p, const wd_pair v) { memcpy(p, &v, sizeof v); }
/* values i, i + 1 of four lanes a, b, c, e into o[0..3] and o[L + 0..3] (transposed two by two) */
WD_INLINE void pair_transpose(double *restrict o, const int L, const double *restrict a, const double *restrict b,
                              const double *restrict c, const double *restrict e)
{
    const wd_pair va = pair_load(a), vb = pair_load(b), vc = pair_load(c), ve = pair_load(e);
    pair_store(o, __builtin_shufflevector(va, vb, 0, 2));
    pair_store(o + 2, __builtin_shufflevector(vc, ve, 0, 2));
    pair_store(o + L, __builtin_shufflevector(va, vb, 1, 3));
    pair_store(o + L + 2, __builtin_shufflevector(vc, ve, 1, 3));
}
#if defined(WD_HAVE_CLONES) && defined(WD_V4)
/* the same for four values i..i+3 at a time in AVX registers (wd_v4; into o[0..3], o[L..],
 * o[2 L..], o[3 L..]): AVX2 machines (where the kernels' AVX2 clones run) take this one (push_lanes) */
#define WD_QUADS 1
#endif
#endif
#endif

/* four lanes' values a[i], b[i], c[i], e[i] into d[i L + 0..3], i = 2 q, 2 q + 1 of the pairs q
 * of the runs of tq (wd_mech_params.tp, n runs) and i = last when last >= 0: a pair of each lane
 * loaded as a vector and transposed two by two, the values the kernel does not read left out
 * (every value one at a time: ~2 instructions a value; the pairs: ~1.6) */
WD_INLINE void transpose4(double *restrict d, const int L, const double *restrict a, const double *restrict b,
                          const double *restrict c, const double *restrict e, const unsigned char *tq, const int n,
                          const int last)
{
    for (int r = 0; r < n; r++)
        for (int i = 2 * tq[2 * r]; i < 2 * (tq[2 * r] + tq[2 * r + 1]); i += 2) {
            double *restrict o = d + i * L;
#ifdef WD_PAIRS
            pair_transpose(o, L, a + i, b + i, c + i, e + i);
#else
            o[0] = a[i], o[1] = b[i], o[2] = c[i], o[3] = e[i];
            o[L] = a[i + 1], o[L + 1] = b[i + 1], o[L + 2] = c[i + 1], o[L + 3] = e[i + 1];
#endif
        }
    if (last >= 0) d[last * L] = a[last], d[last * L + 1] = b[last], d[last * L + 2] = c[last], d[last * L + 3] = e[last];
}

#if defined(__GNUC__) && defined(WD_QUADS)
/* transpose4 four values at a time (a run's last pair two at a time) */
__attribute__((target("avx2"))) static void transpose4_avx2(double *restrict d, const int L, const double *restrict a,
                                                            const double *restrict b, const double *restrict c,
                                                            const double *restrict e, const unsigned char *tq,
                                                            const int n, const int last)
{
    for (int r = 0; r < n; r++) {
        int i = 2 * tq[2 * r];
        const int end = 2 * (tq[2 * r] + tq[2 * r + 1]);
        for (; i + 4 <= end; i += 4) {
            const wd_pair a0 = pair_load(a + i), a1 = pair_load(a + i + 2), b0 = pair_load(b + i),
                          b1 = pair_load(b + i + 2), c0 = pair_load(c + i), c1 = pair_load(c + i + 2),
                          e0 = pair_load(e + i), e1 = pair_load(e + i + 2);
            /* (a0 a1 c0 c1), (b0 b1 e0 e1) -> rows (a0 b0 c0 e0), (a1 b1 c1 e1); the same for 2, 3 */
            const wd_v4 ac0 = __builtin_shufflevector(a0, c0, 0, 1, 2, 3), be0 = __builtin_shufflevector(b0, e0, 0, 1, 2, 3),
                          ac1 = __builtin_shufflevector(a1, c1, 0, 1, 2, 3), be1 = __builtin_shufflevector(b1, e1, 0, 1, 2, 3);
            const wd_v4 r0 = __builtin_shufflevector(ac0, be0, 0, 4, 2, 6), r1 = __builtin_shufflevector(ac0, be0, 1, 5, 3, 7),
                          r2 = __builtin_shufflevector(ac1, be1, 0, 4, 2, 6), r3 = __builtin_shufflevector(ac1, be1, 1, 5, 3, 7);
            double *restrict o = d + i * L;
            memcpy(o, &r0, sizeof r0);
            memcpy(o + L, &r1, sizeof r1);
            memcpy(o + 2 * L, &r2, sizeof r2);
            memcpy(o + 3 * L, &r3, sizeof r3);
        }
        if (i < end) pair_transpose(d + i * L, L, a + i, b + i, c + i, e + i);
    }
    if (last >= 0) d[last * L] = a[last], d[last * L + 1] = b[last], d[last * L + 2] = c[last], d[last * L + 3] = e[last];
}

/* 1 on a CPU with AVX2 (which also runs the kernels' AVX2 clones) */
WD_INLINE int have_avx2(void) { return __builtin_cpu_supports("avx2"); }
#endif

WD_CLONES static void push_lanes(const wd_mech_params *p, wd_lanes *ln, wd_mech_member *const *mem,
                                 const double *const *pos, const double *const *rot, double t, wd_mech_frame *out)
{
    const int L = WD_LANES;
    int first = -1;
    for (int l = 0; l < L && first < 0; l++) if (mem[l]) first = l;
    if (first < 0) return;
    double gp[WINDED_N_BONES * 3 * WD_LANES], gr[WINDED_N_BONES * 4 * WD_LANES];
    _Static_assert(WD_LANES % 4 == 0, "the poses are transposed four lanes at a time");
    for (int l = 0; l < L; l += 4) { /* the poses transposed: joints' values with the lanes fastest (those read) */
        const double *P[4], *R[4];
        for (int k = 0; k < 4; k++) P[k] = pos[mem[l + k] ? l + k : first], R[k] = rot[mem[l + k] ? l + k : first];
#ifdef WD_QUADS
        if (have_avx2()) {
            transpose4_avx2(gp + l, L, P[0], P[1], P[2], P[3], p->tp[0], p->n_tp[0], p->tp_last);
            transpose4_avx2(gr + l, L, R[0], R[1], R[2], R[3], p->tp[1], p->n_tp[1], -1);
            continue;
        }
#endif
        transpose4(gp + l, L, P[0], P[1], P[2], P[3], p->tp[0], p->n_tp[0], p->tp_last);
        transpose4(gr + l, L, R[0], R[1], R[2], R[3], p->tp[1], p->n_tp[1], -1);
    }
    push_block(p, ln, L, mem, gp, gr, (size_t)L, NULL, t, out);
}

WD_CLONES static void push_lanes_soa(const wd_mech_params *p, wd_lanes *ln, wd_mech_member *const *mem,
                                     const double *gp, const double *gr, size_t gs, const double *sc, double t,
                                     wd_mech_frame *out)
{
    push_block(p, ln, WD_LANES, mem, gp, gr, gs, sc, t, out);
}

void wd_mech_push_soa(const wd_mech_params *p, wd_lanes *ln, wd_mech_member *const *mem, const double *gp,
                      const double *gr, size_t gs, const double *sc, double t, wd_mech_frame *out)
{
    push_lanes_soa(p, ln, mem, gp, gr, gs, sc, t, out);
}

void wd_mech_push(const wd_mech_params *p, wd_lanes *ln, wd_mech_member *const *mem, const double *const *pos,
                  const double *const *rot, double t, wd_mech_frame *out)
{
    if (ln->L == 1) {
        if (mem[0]) push_solo(p, ln, mem[0], pos[0], rot[0], t, out);
    } else
        push_lanes(p, ln, mem, pos, rot, t, out);
}
