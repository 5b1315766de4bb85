/* Body (winded.body.build_body for a streamed humanoid: rest pose with identity rotations, no
 * End Sites) and causal mechanics (winded.mechanics.StreamingMechanics, method "segments"). */
#include <complex.h>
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
                  double mass_kg, const double loads[3], char *err, size_t errn)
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
        if (!(loads[l] > 0)) continue;
        point pt;
        int att;
        if (l < 2) { pt = com_pts[hand_rows[l]]; att = b->attach[hand_rows[l]]; }
        else {
            pt = pt_lerp(&cerv, &midhip, 0.3);
            att = idx[B_UCHEST] >= 0 ? idx[B_UCHEST] : idx[B_CHEST] >= 0 ? idx[B_CHEST]
                : idx[B_SPINE] >= 0 ? idx[B_SPINE] : idx[B_HIPS];
        }
        b->mass[ns] = loads[l];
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

static void quat_rotate(const double *q, const double *v, double *o)
{
    double x = q[0], y = q[1], z = q[2], w = q[3];
    double tx = 2.0 * (y * v[2] - z * v[1]), ty = 2.0 * (z * v[0] - x * v[2]), tz = 2.0 * (x * v[1] - y * v[0]);
    o[0] = v[0] + w * tx + (y * tz - z * ty);
    o[1] = v[1] + w * ty + (z * tx - x * tz);
    o[2] = v[2] + w * tz + (x * ty - y * tx);
}

void wd_segment_state(const wd_body *b, const double *pos, const double *rot, double *com, double *q)
{
    for (int s = 0; s < b->n_seg; s++) {
        double r[3];
        const double *ra = rot + 4 * b->attach[s];
        for (int c = 0; c < 3; c++) {
            double acc = 0.0;
            for (int k = 0; k < b->nk[s]; k++) acc += pos[3 * b->cidx[s][k] + c] * b->cw[s][k];
            com[3 * s + c] = acc;
        }
        quat_rotate(ra, b->offset[s], r);
        for (int c = 0; c < 3; c++) com[3 * s + c] += r[c];
        wd_quat_mul(ra, b->frame_q[s], q + 4 * s);
    }
}

/* ================================================================ StreamingMechanics */
int wd_mechanics_init(wd_mechanics *m, const wd_body *body, double cutoff_hz, double window_s, double rate_hz,
                      double max_gap_s)
{
    memset(m, 0, sizeof *m);
    m->body = body;
    m->dt = 1.0 / rate_hz;
    m->max_gap_s = max_gap_s;
    m->window_s = window_s;
    m->nx = body->n_seg * 7;
    double total = 0.0;
    for (int s = 0; s < body->n_seg; s++) total += body->mass[s];
    for (int s = 0; s < body->n_seg; s++) m->mass_w[s] = body->mass[s] / total;
    /* scipy.signal.butter(2, fc, fs=rate, output="sos"): analog prototype, prewarp, bilinear */
    double wn = 2.0 * cutoff_hz / rate_hz, fs = 2.0;
    double warped = 2.0 * fs * tan(WD_PI * wn / fs);
    double complex p[2] = {-cexp(I * WD_PI * -1.0 / 4.0) * warped, -cexp(I * WD_PI * 1.0 / 4.0) * warped};
    double k = warped * warped, fs2 = 2.0 * fs;
    double complex pz[2] = {(fs2 + p[0]) / (fs2 - p[0]), (fs2 + p[1]) / (fs2 - p[1])};
    k = k * creal(1.0 / ((fs2 - p[0]) * (fs2 - p[1])));
    m->b0 = k;
    m->b1 = 2.0 * k;
    m->b2 = k;
    m->a1 = creal(-(pz[0] + pz[1]));
    m->a2 = creal(pz[0] * pz[1]);
    /* sosfilt_zi: steady state of a unit step */
    double B0 = m->b1 - m->a1 * m->b0, B1 = m->b2 - m->a2 * m->b0;
    m->zi0[0] = (B0 + B1) / (1.0 + m->a1 + m->a2);
    m->zi0[1] = B1 - m->a2 * m->zi0[0];
    wd_mechanics_reset(m);
    return WINDED_OK;
}

void wd_mechanics_reset(wd_mechanics *m)
{
    m->have_last = m->have_zi = m->have_prev = 0;
    m->n_hist = 0;
    m->work_head = m->work_n = 0;
    m->work_sum = 0.0;
    memset(&m->frame, 0, sizeof m->frame);
    m->glitches = 0;
    m->have_last_v = m->have_dev_mean = 0;
}

static void pack(wd_mechanics *m, const double *pos, const double *rot, double *x)
{
    int S = m->body->n_seg;
    wd_segment_state(m->body, pos, rot, x, x + 3 * S);
    if (m->have_last) {
        for (int s = 0; s < S; s++) {
            double *q = x + 3 * S + 4 * s;
            const double *pq = m->last_x + 3 * S + 4 * s;
            double d = q[0] * pq[0] + q[1] * pq[1] + q[2] * pq[2] + q[3] * pq[3];
            if (d < 0) for (int c = 0; c < 4; c++) q[c] = -q[c];
        }
    }
}

static void filter_sample(wd_mechanics *m, const double *x, double *y)
{
    for (int i = 0; i < m->nx; i++) {
        double xn = x[i];
        double yn = m->b0 * xn + m->zi[0][i];
        m->zi[0][i] = m->b1 * xn - m->a1 * yn + m->zi[1][i];
        m->zi[1][i] = m->b2 * xn - m->a2 * yn;
        y[i] = yn;
    }
}

static void hist_push(wd_mechanics *m, const double *y)
{
    int S = m->body->n_seg;
    int h;
    if (m->n_hist < 2) h = m->n_hist++;
    else h = 1 - m->hist_new; /* overwrite the older of the two */
    m->hist_new = h;
    for (int s = 0; s < S; s++) {
        for (int c = 0; c < 3; c++) m->hist_c[h][s][c] = y[3 * s + c];
        const double *q = y + 3 * S + 4 * s;
        double n = sqrt(((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3]);
        for (int c = 0; c < 4; c++) m->hist_q[h][s][c] = q[c] / n;
    }
}

static void step_tick(wd_mechanics *m, double tick, int record)
{
    if (m->n_hist < 2) return;
    const wd_body *b = m->body;
    int S = b->n_seg, h2 = m->hist_new, h1 = 1 - h2;
    double dt = m->dt;
    double (*e)[WD_MAX_SEG] = m->e_buf[1 - m->e_cur], (*prev)[WD_MAX_SEG] = m->e_buf[m->e_cur];
    for (int s = 0; s < S; s++) {
        const double *c1 = m->hist_c[h1][s], *c2 = m->hist_c[h2][s], *q1 = m->hist_q[h1][s], *q2 = m->hist_q[h2][s];
        double v[3], cq[4] = {-q1[0], -q1[1], -q1[2], q1[3]}, r[4], om[3];
        for (int c = 0; c < 3; c++) v[c] = (c2[c] - c1[c]) / dt;
        wd_quat_mul(cq, q2, r);
        if (r[3] < 0) for (int c = 0; c < 4; c++) r[c] = -r[c];
        double sn = sqrt((r[0] * r[0] + r[1] * r[1]) + r[2] * r[2]);
        double angle = 2.0 * atan2(sn, r[3]);
        double scale = sn > 1e-12 ? angle / fmax(sn, 1e-300) : 2.0 / fmax(r[3], 1e-12);
        for (int c = 0; c < 3; c++) om[c] = r[c] * scale / dt;
        double mass = b->mass[s];
        e[0][s] = mass * G_M_S2 * c2[1];
        e[1][s] = 0.5 * mass * ((v[0] * v[0] + v[1] * v[1]) + v[2] * v[2]);
        e[2][s] = 0.5 * ((om[0] * om[0] * b->inertia[s][0] + om[1] * om[1] * b->inertia[s][1])
                         + om[2] * om[2] * b->inertia[s][2]);
    }
    int had = m->have_prev;
    m->e_cur = 1 - m->e_cur; /* this tick's energies become the previous ones */
    m->have_prev = 1;
    if (!had || !record) return;
    double total = 0.0, reg[4] = {0, 0, 0, 0};
    for (int s = 0; s < S; s++) {
        double ps = fabs((e[0][s] - prev[0][s]) / dt) + fabs((e[1][s] - prev[1][s]) / dt)
                    + fabs((e[2][s] - prev[2][s]) / dt);
        total += ps;
        reg[b->region[s]] += ps;
    }
    double pdt = total * dt;
    if (m->work_n == WD_WORK_CAP) { /* cannot happen at window_s * rate < WD_WORK_CAP */
        m->work_sum -= m->work_v[m->work_head];
        m->work_head = (m->work_head + 1) % WD_WORK_CAP;
        m->work_n--;
    }
    int slot = (m->work_head + m->work_n) % WD_WORK_CAP;
    m->work_t[slot] = tick;
    m->work_v[slot] = pdt;
    m->work_n++;
    m->work_sum += pdt;
    while (m->work_n && m->work_t[m->work_head] <= tick - m->window_s + 1e-6 * dt) {
        m->work_sum -= m->work_v[m->work_head];
        m->work_head = (m->work_head + 1) % WD_WORK_CAP;
        m->work_n--;
    }
    m->frame.power_w = total;
    m->frame.power_w_per_kg = total / b->body_mass;
    m->frame.work_j = fmax(m->work_sum, 0.0);
    memcpy(m->frame.regions, reg, sizeof reg);
    m->frame.t_s = tick;
}

static void preroll(wd_mechanics *m, const double *x1, double t1)
{
    double x0[WD_X_MAX], slope[WD_X_MAX], xs[WD_X_MAX], y[WD_X_MAX];
    double t0 = m->last_t;
    memcpy(x0, m->last_x, (size_t)m->nx * sizeof(double));
    for (int i = 0; i < m->nx; i++) slope[i] = (x1[i] - x0[i]) / (t1 - t0);
    int n = (int)rint(0.5 / m->dt); /* PREROLL_S */
    for (int k = n; k >= 0; k--) {
        double tick = t0 - m->dt * k;
        for (int i = 0; i < m->nx; i++) xs[i] = x0[i] + (tick - t0) * slope[i];
        if (k == n)
            for (int i = 0; i < m->nx; i++) { m->zi[0][i] = m->zi0[0] * xs[i]; m->zi[1][i] = m->zi0[1] * xs[i]; }
        filter_sample(m, xs, y);
        if (k < 3) {
            hist_push(m, y);
            step_tick(m, t0, 0);
        }
    }
    m->tick = t0;
    m->have_zi = 1;
}

void wd_mechanics_push(wd_mechanics *m, const double *pos, const double *rot, double t, wd_mech_frame *out)
{
    double x[WD_X_MAX];
    if (m->have_last && t <= m->last_t) { *out = m->frame; return; }
    pack(m, pos, rot, x);
    if (!m->have_last || t - m->last_t > m->max_gap_s) {
        wd_mechanics_reset(m);
        m->have_last = 1;
        m->last_t = m->tick = t;
        memcpy(m->last_x, x, (size_t)m->nx * sizeof(double));
        *out = m->frame;
        return;
    }
    int S = m->body->n_seg;
    double jump = 0.0, step[WD_MAX_SEG * 3], dt_f = t - m->last_t, dev_m = 0.0;
    for (int i = 0; i < 3 * S; i++) step[i] = x[i] - m->last_x[i];
    for (int s = 0; s < S; s++) {
        const double *d = step + 3 * s;
        double dd = sqrt((d[0] * d[0] + d[1] * d[1]) + d[2] * d[2]);
        if (dd > jump) jump = dd;
    }
    int cut = 0;
    if (m->have_last_v) { /* a pose cut: a loop seam, a take change (mechanics.LIVE_CUT_M, LIVE_CUT_RATIO) */
        double acc = 0.0;
        for (int s = 0; s < S; s++)
            for (int c = 0; c < 3; c++) {
                double dv = step[3 * s + c] - m->last_v[3 * s + c] * dt_f;
                acc += dv * dv * m->mass_w[s];
            }
        dev_m = sqrt(acc);
        /* before the running mean exists (the 3rd frame after a restart) the ratio test has
         * nothing to compare with: the absolute threshold decides */
        cut = dev_m > 0.04 && (!m->have_dev_mean || dev_m > 10.0 * m->dev_mean);
    }
    if (cut || jump > 0.25 + 40.0 * dt_f) { /* GLITCH_M + MAX_SEGMENT_SPEED_M_S dt */
        m->glitches++;
        m->rejected++;
        if (m->glitches < 3) { *out = m->frame; return; }
        wd_mechanics_reset(m);
        m->have_last = 1;
        m->last_t = m->tick = t;
        memcpy(m->last_x, x, (size_t)m->nx * sizeof(double));
        *out = m->frame;
        return;
    }
    m->glitches = 0;
    if (m->have_last_v) {
        double a = fmin(1.0, dt_f / 1.0); /* LIVE_CUT_MEAN_S */
        m->dev_mean = m->have_dev_mean ? (1 - a) * m->dev_mean + a * dev_m : dev_m;
        m->have_dev_mean = 1;
    }
    for (int i = 0; i < 3 * S; i++) m->last_v[i] = step[i] / dt_f;
    m->have_last_v = 1;
    if (!m->have_zi) preroll(m, x, t);
    int n = (int)floor((t - m->tick) / m->dt + 1e-9);
    if (n <= 0) {
        m->last_t = t;
        memcpy(m->last_x, x, (size_t)m->nx * sizeof(double));
        *out = m->frame;
        return;
    }
    double xs[WD_X_MAX], y[WD_X_MAX], tick = m->tick;
    for (int k = 1; k <= n; k++) {
        tick = m->tick + m->dt * k;
        double a = (tick - m->last_t) / (t - m->last_t);
        for (int i = 0; i < m->nx; i++) xs[i] = (1 - a) * m->last_x[i] + a * x[i];
        filter_sample(m, xs, y);
        hist_push(m, y);
        step_tick(m, tick, 1);
    }
    m->tick = tick;
    m->last_t = t;
    memcpy(m->last_x, x, (size_t)m->nx * sizeof(double));
    *out = m->frame;
}
