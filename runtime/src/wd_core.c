/* Physiology (winded.physiology.heart/epoc/person), expression (winded.expression: rules,
 * filters, events) and retargeting (winded.retarget), one character, one frame at a time.
 * Each function follows its Python reference line by line, in the same order of operations, so
 * that the two agree to rounding; the constants name their sources there. */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "wd_internal.h"
#include "wd_math.h"

void wd_set_error(char *buf, size_t n, const char *fmt, ...)
{
    if (!buf || n == 0) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, n, fmt, ap);
    va_end(ap);
}

/* ================================================================ person and heart params */
#define VO2_REST 3.5
/* NetFit resting-HR chart (winded.physiology.person._REST_HR_CHART): class midpoints */
static const double CHART_TL[7] = {0.0, 2.0, 4.0, 6.0, 7.0, 8.5, 10.0};
static const double CHART_MEN[7] = {(82 + 86) / 2.0, (74 + 81) / 2.0, (70 + 73) / 2.0, (66 + 69) / 2.0,
                                    (62 + 65) / 2.0, (56 + 61) / 2.0, (49 + 55) / 2.0};
static const double CHART_WOMEN[7] = {(85 + 89) / 2.0, (79 + 84) / 2.0, (74 + 78) / 2.0, (70 + 73) / 2.0,
                                      (66 + 69) / 2.0, (61 + 65) / 2.0, (54 + 60) / 2.0};

static double np_interp(double x, const double *xp, const double *fp, int n)
{
    if (x <= xp[0]) return fp[0];
    if (x >= xp[n - 1]) return fp[n - 1];
    int j = 0;
    while (j < n - 2 && x >= xp[j + 1]) j++;
    if (x == xp[j]) return fp[j];
    double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    return slope * (x - xp[j]) + fp[j];
}

static int in_range(double v, double lo, double hi) { return v >= lo && v <= hi; }

int wd_heart_params_init(wd_heart_params *p, const winded_options *o, char *err, size_t n)
{
    if (!in_range(o->age_years, 10, 100)) return wd_set_error(err, n, "age must be 10-100 years, got %g", o->age_years), WINDED_ERR_ARGUMENT;
    if (o->sex < 0 || o->sex > 2) return wd_set_error(err, n, "sex must be 0 (unspecified), 1 (female) or 2 (male), got %d", o->sex), WINDED_ERR_ARGUMENT;
    if (!in_range(o->height_m, 1.0, 2.5)) return wd_set_error(err, n, "height must be 1-2.5 m, got %g", o->height_m), WINDED_ERR_ARGUMENT;
    if (!in_range(o->mass_kg, 20, 300)) return wd_set_error(err, n, "mass must be 20-300 kg, got %g", o->mass_kg), WINDED_ERR_ARGUMENT;
    if (!in_range(o->training_level, 0, 10)) return wd_set_error(err, n, "training level must be 0-10, got %g", o->training_level), WINDED_ERR_ARGUMENT;
    if (!isnan(o->hr_rest_bpm) && !in_range(o->hr_rest_bpm, 25, 120)) return wd_set_error(err, n, "resting HR must be 25-120 bpm, got %g", o->hr_rest_bpm), WINDED_ERR_ARGUMENT;
    if (!isnan(o->hr_max_bpm) && !in_range(o->hr_max_bpm, 100, 240)) return wd_set_error(err, n, "maximal HR must be 100-240 bpm, got %g", o->hr_max_bpm), WINDED_ERR_ARGUMENT;
    if (!isnan(o->vo2max_ml_kg_min) && !in_range(o->vo2max_ml_kg_min, 10, 95)) return wd_set_error(err, n, "VO2max must be 10-95 ml/kg/min, got %g", o->vo2max_ml_kg_min), WINDED_ERR_ARGUMENT;
    if (o->heart_model != WINDED_HEART_IMPROVED && o->heart_model != WINDED_HEART_PAPER) return wd_set_error(err, n, "heart model must be 0 (improved) or 1 (paper), got %d", o->heart_model), WINDED_ERR_ARGUMENT;
    double tl = o->training_level, age = o->age_years;
    double hr_max = isnan(o->hr_max_bpm) ? 208.0 - 0.7 * age : o->hr_max_bpm; /* Tanaka 2001 */
    double hr_rest;
    if (!isnan(o->hr_rest_bpm)) hr_rest = o->hr_rest_bpm;
    else {
        double men = np_interp(tl, CHART_TL, CHART_MEN, 7), women = np_interp(tl, CHART_TL, CHART_WOMEN, 7);
        hr_rest = o->sex == WINDED_SEX_MALE ? men : (o->sex == WINDED_SEX_FEMALE ? women : 0.5 * (men + women));
        if (age >= 36 && age <= 65) hr_rest += 1.0;
    }
    if (hr_max <= hr_rest + 20) return wd_set_error(err, n, "maximal HR (%.0f bpm) must exceed resting HR (%.0f bpm) by more than 20 bpm", hr_max, hr_rest), WINDED_ERR_ARGUMENT;
    double vo2max = o->vo2max_ml_kg_min;
    if (isnan(vo2max)) { /* Jackson et al. 1990 */
        double bmi = o->mass_kg / pow(o->height_m, 2.0);
        double sex_code = o->sex == WINDED_SEX_MALE ? 1.0 : (o->sex == WINDED_SEX_FEMALE ? 0.0 : 0.5);
        double v = 56.363 + 1.921 * tl - 0.381 * age - 0.754 * bmi + 10.987 * sex_code;
        vo2max = v > 15.0 ? v : 15.0;
    }
    double train = 1.0 - 0.04 * (tl - 5.0);
    p->paper = o->heart_model == WINDED_HEART_PAPER;
    p->hr_rest = hr_rest;
    p->hr_max = hr_max;
    p->vo2max = vo2max;
    p->mass = o->mass_kg;
    p->tl = tl;
    p->efficiency = 1.4;
    p->t_root = 7.13 + 0.42 * tl;
    p->c_inc = 0.0056 - 0.00043 * tl;
    p->c_dec = 0.0009 + 0.00025 * tl;
    p->tau_on = 48.8 * train;
    p->tau_off = 102.1 * train;
    p->drift_gain = 0.25 * wd_clip(1.0 - 0.08 * (tl - 5.0), 0.2, 2.0);
    p->epoc_ref = 60.6 * wd_clip(1.0 + 0.12 * (tl - 7.0), 0.3, 2.0);
    /* winded.physiology.metabolic: VO2 compartments, lung_params (Hankinson 1999, VT1/VT2, Hey) */
    p->tau_vo2_on = 20.0 * train;
    p->tau_vo2_off = 4.0 * train;
    p->tau_vo2_slow = 150.0 * train;
    double male = o->sex == WINDED_SEX_MALE ? 1.0 : (o->sex == WINDED_SEX_FEMALE ? 0.0 : 0.5);
    double h2 = (100.0 * o->height_m) * (100.0 * o->height_m);
    double am = wd_fmax(age, 20.0), af = wd_fmax(age, 18.0);
    double fev1_m = 0.5536 - 0.01303 * am - 0.000172 * (am * am) + 0.00014098 * h2;
    double fvc_m = -0.1933 + 0.00064 * am - 0.000269 * (am * am) + 0.00018642 * h2;
    double fev1_f = 0.4333 - 0.00361 * af - 0.000194 * (af * af) + 0.00011496 * h2;
    double fvc_f = -0.3560 + 0.01870 * af - 0.000382 * (af * af) + 0.00014815 * h2;
    double fev1 = wd_fmax(male * fev1_m + (1 - male) * fev1_f, 0.8);
    double fvc = wd_fmax(male * fvc_m + (1 - male) * fvc_f, 1.0);
    double vt1 = 0.50 + 0.02 * tl, vt2 = 0.75 + 0.014 * tl;
    p->q_rest = VO2_REST * o->mass_kg * 1e-3;
    p->q_max = vo2max * o->mass_kg * 1e-3;
    p->q1 = vt1 * p->q_max;
    p->q2 = vt2 * p->q_max;
    p->ve_rest = 30.0 * p->q_rest;
    p->ve_max = wd_fmin(34.0 * p->q_max, 0.75 * (1.0 + 0.02 * (tl - 5.0)) * 40.0 * fev1);
    p->ve1 = wd_fmin(22.0 * p->q1, 0.55 * p->ve_max);
    p->ve2 = wd_fmin(wd_fmax(25.0 * p->q2, p->ve1 + 1e-3), 0.85 * p->ve_max);
    p->ve2 = wd_fmax(p->ve2, p->ve1 + 1e-3);
    p->vt_rest = p->ve_rest / 13.5;
    p->vt_plateau = wd_fmax(0.38 * fvc, p->vt_rest + 0.1);
    p->ve_plateau = wd_fmax(0.70 * p->ve_max, p->ve_rest + 1.0);
    return WINDED_OK;
}

void wd_phys_lane_init(wd_phys_lanes *v, int l, const wd_heart_params *p)
{
#define X(f) v->f[l] = 0.0;
    WD_HEART_STATE(X)
#undef X
    v->mets_filtered[l] = 1.0;
#define X(f) v->f[l] = p->f;
    WD_HEART_LANE_PARAMS(X)
#undef X
}

/* exp(x) for x <= 0 where only 1 - exp(x) is used: below -WD_EXP_MID_MAX, exp(x) < 1e-304 and
 * 1 - exp(x) is 1 exactly, as it is for x clamped there; so wd_exp_mid of the clamped x gives
 * the same 1 - exp(x) as wd_exp, bit for bit */
WD_INLINE double exp_neg_from_1(double x) { return wd_exp_mid(wd_fmax(x, -WD_EXP_MID_MAX)); }

/* winded.physiology.epoc */
#define EPOC_A 14.06391
#define EPOC_B 4.10281
#define EPOC_K0 0.08419
#define EPOC_I_HALF 0.55077
#define EPOC_S 0.11145
/* exp(EPOC_B (0.15 - 1)): wd_exp's value, printed with 17 digits (a constant, not a call the
 * compiler may or may not fold) */
#define EPOC_A_FLOOR 0.030580629296430697

/* i: an intensity in (0, 1] (VO2 over VO2max), so exp's argument is within -5..5: wd_exp_mid */
WD_INLINE double epoc_k(double i) { return EPOC_K0 / (1.0 + wd_exp_mid((i - EPOC_I_HALF) / EPOC_S)); }

/* near: dt_s <= HEART_NEAR_DT (then kdt < EPOC_K0 x 0.25 / 60 = 3.6e-4, within 2^-11: the decay
 * and the gain by their degree-4 series) */
WD_INLINE double epoc_step(double e, double i, double dt_s, const int near)
{
    const double a_floor = EPOC_A_FLOOR;
    double a = EPOC_A * wd_fmax(wd_exp_mid(EPOC_B * (i - 1.0)) - a_floor, 0.0);
    double k = epoc_k(i);
    double dt_min = dt_s / 60.0, kdt = k * dt_min, decay = wd_exp_decay(-kdt, 4, near);
    /* -expm1(-kdt) / kdt */
    double g4 = wd_one_minus_exp_neg_over_series(kdt, 4), g_any = wd_one_minus_exp_neg_over(kdt);
    double g = near || kdt <= wd_exp_near_max(4) ? g4 : g_any;
    double gain = (kdt > 1e-9 ? g : 1.0) * a * dt_min;
    return e * decay + gain;
}

/* The decays exp(-dt / tau) of the heart step, each by wd_exp_near of the degree d its
 * shortest tau needs for dt up to HEART_NEAR_DT = 0.25 s (train = 1 - 0.04 (tl - 5) >= 0.8 for
 * training levels up to 10): tau 2 s and tau_vo2_off = 4 s x train >= 3.2 s: |x| <= 0.125, d 10;
 * 15 s and the improved model's tau >= 48.8 s x train x 0.4 = 15.6 s: 0.017, d 8; 60 s and
 * tau_vo2_slow >= 120 s: 0.0042, d 6; 420 s: 6e-4, d 5.  `near`: the loop over lanes that all
 * have such a dt calls it directly; otherwise wd_exp_near_any picks it per lane (the same bits for
 * a lane either way) */
#define HEART_NEAR_DT 0.25

/* one lane of the heart step (heart_near_lanes, heart_any_lanes) */
WD_INLINE void heart_lane(wd_phys_lanes *restrict v, int l, const double *restrict on_in,
                          const double *restrict power_in, const double *restrict dt_in,
                          const double *restrict obs_in, const double *restrict gain_in, const int near)
{
    {
        const double w_per_kg_per_met = 3.5 * 20.92 / 60.0;
        const double dt = dt_in[l], power = power_in[l], observed = obs_in[l], gain = gain_in[l];
        const double vo2max = v->vo2max[l], reserve = vo2max - VO2_REST, mets = v->mets_filtered[l];
        const double n0 = v->nhr[l], drift0 = v->drift[l], epoc0 = v->epoc[l];
        const int has_obs = observed == observed, has_gain = gain == gain, on = on_in[l] != 0.0;
        double w_in = wd_fmin(1.0 + wd_fmax(power, 0.0) / (v->efficiency[l] * w_per_kg_per_met), 40.0);
        double a_in = wd_exp_decay(-dt / 2.0, 10, near);
        double w_f = w_in + (mets - w_in) * a_in;
        double w = 0.5 * (mets + w_f);
        /* EPOC's repayment rate at the present intensity (used twice below, as in the reference) */
        const double k_now = epoc_k((VO2_REST + n0 * (vo2max - VO2_REST)) / vo2max);
        /* the paper's model */
        double d = w - v->t_root[l];
        int up = d > 0;
        double kp = fabs(d) * (up ? v->c_inc[l] : v->c_dec[l]) * (dt / 1.0);
        double m = up ? 1.0 - n0 : n0;
        double m1 = m / (1.0 + kp * m);
        double n1_paper = up ? 1.0 - m1 : m1;
        /* the improved model */
        double x = (w - 1.0) * VO2_REST / (vo2max - VO2_REST);
        x = x + 1.0 * k_now * epoc0 / (vo2max - VO2_REST);
        double a = wd_exp_decay(-dt / 420.0, 5, near);
        double drift_ss = v->drift_gain[l] * wd_fmax(x - 0.5, 0.0);
        double drift_imp = drift_ss + (drift0 - drift_ss) * a;
        double target = wd_clip01(x + 0.5 * (drift0 + drift_imp));
        double tau = target > n0 ? v->tau_on[l] * (0.4 + (1.0 - 0.4) * target) : v->tau_off[l];
        double n1_imp = target + (n0 - target) * wd_exp_decay(-dt / tau, 8, near);
        const int paper = v->paper[l] != 0;
        double n1 = paper ? n1_paper : n1_imp, drift1 = paper ? drift0 : drift_imp;
        double obs01 = wd_clip01(observed);
        double n1_obs = has_gain ? n1 + gain * (obs01 - n1) : obs01;
        n1 = wd_clip01(has_obs ? n1_obs : n1);
        double nm = 0.5 * (n0 + n1);
        /* demand (%VO2R): the work plus the EPOC repaid; with an observed NHR combined with the
         * demand inferred from the heart (x_hr = n + tau dn/dt), winded.physiology.heart.step */
        double x_work = (w - 1.0) * VO2_REST / reserve;
        double repay = k_now * epoc0 / reserve;
        double xd = x_work + repay;
        double lp1 = n1 + (v->nhr_lp[l] - n1) * wd_exp_decay(-dt / 15.0, 8, near);
        double tau_hr = n1 > lp1 ? v->tau_on[l] * (0.4 + (1.0 - 0.4) * n1) : v->tau_off[l];
        double x_hr = n1 + tau_hr * (n1 - lp1) / 15.0;
        double x_obs = 0.5 * x_hr + (1.0 - 0.5) * xd;
        double demand1 = has_obs ? x_hr - repay : x_work;
        x_work = has_obs ? x_obs - repay : x_work;
        xd = has_obs ? x_obs : xd;
        double v_target = wd_clip01(xd);
        double tau_f = v_target > v->vo2_fast[l] ? v->tau_vo2_on[l] : v->tau_vo2_off[l];
        double f1 = v_target + (v->vo2_fast[l] - v_target) * wd_exp_decay(-dt / tau_f, 10, near);
        double sl1 = v_target + (v->vo2_slow[l] - v_target) * wd_exp_decay(-dt / v->tau_vo2_slow[l], 6, near);
        double v1 = (1.0 - 0.6) * f1 + 0.6 * sl1;
        double vm = 0.5 * (v->vo2r[l] + v1);
        double vo2 = VO2_REST + vm * reserve;
        double i_demand = (VO2_REST + wd_clip01(x_work) * reserve) / vo2max;
        double epoc1 = epoc_step(epoc0, i_demand, dt, near);
        double energy1 = v->energy[l] + vo2 * v->mass[l] * 1e-3 * 5.0 * dt / 60.0;
        double strain1 = nm + (v->strain[l] - nm) * wd_exp_decay(-dt / 60.0, 6, near);
        double time1 = v->time_s[l] + dt;
        demand1 = wd_fmax(demand1, 0.0);
        v->epoc[l] = on ? epoc1 : epoc0;
        v->energy[l] = on ? energy1 : v->energy[l];
        v->strain[l] = on ? strain1 : v->strain[l];
        v->time_s[l] = on ? time1 : v->time_s[l];
        v->nhr[l] = on ? n1 : n0;
        v->mets_filtered[l] = on ? w_f : mets;
        v->drift[l] = on ? drift1 : drift0;
        v->vo2r[l] = on ? v1 : v->vo2r[l];
        v->vo2_fast[l] = on ? f1 : v->vo2_fast[l];
        v->vo2_slow[l] = on ? sl1 : v->vo2_slow[l];
        v->nhr_lp[l] = on ? lp1 : v->nhr_lp[l];
        v->demand[l] = on ? demand1 : v->demand[l];
    }
}

/* The physiology step (winded.physiology.heart.step) of lanes l0..l1-1 of a block, its state
 * and parameters read and written in place (the lanes whose on[l] is 0 keep theirs): one loop
 * over the lanes (branches as selects, both heart models computed, the observed-NHR paths picked
 * per lane).  A character alone is one lane of the same code, so crowd members and characters
 * alone agree to the bit.  Two copies: every lane's decays near 0, or any (one function each:
 * as two loops of one function their register allocation was worse, +145 instructions a block) */
#define HEART_KERNEL(name, near)                                                                            \
    WD_CLONES static void name(wd_phys_lanes *restrict v, int l0, int l1, const double *restrict on_in,     \
                               const double *restrict power_in, const double *restrict dt_in,               \
                               const double *restrict obs_in, const double *restrict gain_in)               \
    {                                                                                                       \
        WD_SIMD                                                                                             \
        for (int l = l0; l < l1; l++) heart_lane(v, l, on_in, power_in, dt_in, obs_in, gain_in, near);      \
    }
HEART_KERNEL(heart_near_lanes, 1)
HEART_KERNEL(heart_any_lanes, 0)

/* every one of n values at most lim (a loop with an exit: not vectorized, ~3 instructions a
 * lane; gcc's vectorized reduction cost ~30 for one lane) */
static int all_at_most(const double *v, int n, double lim)
{
    for (int l = 0; l < n; l++)
        if (!(v[l] <= lim)) return 0;
    return 1;
}

/* The forwarding wrappers (this one and the others around WD_CLONES kernels): a target_clones
 * function is an ifunc (its AVX2 or baseline copy picked by the CPU at load time); kept static,
 * its resolver and copies stay inside this file and the interface of wd_internal.h is one plain
 * declaration for every compiler and build (WD_CLONES is empty off Linux and gcc/clang, where
 * the kernel is one function).  A wrapper costs a call; bench/runtime.py's stage table counts
 * by these names. */
void wd_heart_step_lanes(wd_phys_lanes *v, int l0, int l1, const double *on, const double *power, const double *dt,
                         const double *observed, const double *gain)
{
    if (all_at_most(dt + l0, l1 - l0, HEART_NEAR_DT)) heart_near_lanes(v, l0, l1, on, power, dt, observed, gain);
    else heart_any_lanes(v, l0, l1, on, power, dt, observed, gain);
}

/* the frame of lanes l0..l1-1 (winded.physiology.metabolic.ventilation and .breathing, fatigue) */
WD_INLINE void phys_frame_lane(const wd_phys_lanes *restrict v, int l, wd_phys_frames *restrict fr)
{
    {
        double nn = v->nhr[l];
        fr->nhr[l] = nn;
        fr->hr_bpm[l] = v->hr_rest[l] + nn * (v->hr_max[l] - v->hr_rest[l]);
        double vo2 = VO2_REST + v->vo2r[l] * (v->vo2max[l] - VO2_REST);
        fr->vo2[l] = vo2;
        double q = vo2 * v->mass[l] * 1e-3;
        /* the piece of the ventilation curve that q is on, then its line (one division, not three) */
        const int below1 = q < v->q1[l], below2 = q < v->q2[l];
        const double ve_lo = below1 ? v->ve_rest[l] : (below2 ? v->ve1[l] : v->ve2[l]);
        const double ve_hi = below1 ? v->ve1[l] : (below2 ? v->ve2[l] : v->ve_max[l]);
        const double q_lo = below1 ? v->q_rest[l] : (below2 ? v->q1[l] : v->q2[l]);
        const double q_hi = below1 ? v->q1[l] : (below2 ? v->q2[l] : v->q_max[l]);
        double ve = ve_lo + (ve_hi - ve_lo) * (q - q_lo) / (q_hi - q_lo);
        ve = wd_fmin(wd_fmax(ve, v->ve_rest[l]), v->ve_max[l]);
        double vt = wd_fmin(v->vt_rest[l] + (v->vt_plateau[l] - v->vt_rest[l]) * (ve - v->ve_rest[l])
                                                / (v->ve_plateau[l] - v->ve_rest[l]),
                            v->vt_plateau[l]);
        vt = wd_fmax(vt, v->vt_rest[l]);
        fr->ve[l] = ve;
        fr->resp_bpm[l] = ve / vt;
        fr->epoc[l] = v->epoc[l];
        fr->energy[l] = v->energy[l];
        double f_epoc = 1.0 - exp_neg_from_1(-v->epoc[l] / (3.0 * v->epoc_ref[l]));
        double u = wd_clip((v->strain[l] - 0.6) / 0.4, 0.0, 1.0);
        double f_strain = 0.6 * (u * u);
        fr->fatigue[l] = wd_clip(1.0 - (1.0 - f_epoc) * (1.0 - f_strain), 0.0, 1.0);
    }
}
WD_CLONES static void phys_frame_lanes(const wd_phys_lanes *restrict v, int l0, int l1, wd_phys_frames *restrict fr)
{
    if (l1 - l0 == 1) { /* a character alone: no loop to set up */
        phys_frame_lane(v, l0, fr);
        return;
    }
    WD_SIMD
    for (int l = l0; l < l1; l++) phys_frame_lane(v, l, fr);
}

void wd_phys_frame_lanes(const wd_phys_lanes *v, int l0, int l1, wd_phys_frames *f) { phys_frame_lanes(v, l0, l1, f); }

/* ================================================================ random numbers (events.PortableRng) */
#define GOLDEN64 0x9E3779B97F4A7C15ULL
static uint64_t mix64(uint64_t z)
{
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

void wd_rng_init(wd_rng *r, const int64_t *key, int n)
{
    uint64_t s = 0;
    for (int i = 0; i < n; i++) s = mix64(s + GOLDEN64 + (uint64_t)key[i]);
    r->state = s;
}

static double rng_unit(wd_rng *r)
{
    r->state += GOLDEN64;
    return (double)(mix64(r->state) >> 11) * (1.0 / 9007199254740992.0);
}

double wd_rng_uniform(wd_rng *r, double lo, double hi) { return lo + (hi - lo) * rng_unit(r); }
double wd_rng_exponential(wd_rng *r) { return -log1p(-rng_unit(r)); }

/* ================================================================ events (winded.expression.events) */
/* EventParams defaults */
#define PUFF_REST 0.1
#define PUFF_FATIGUE 3.0
#define PUFF_RESP 3.0
#define GULP_REST 0.5
#define GULP_RATE 4.0
static const double REFRACTORY[2] = {2.0, 4.0};
static const double PEAK[2] = {0.12, 0.3};
static const double SHAPE[2] = {2.0, 3.0};
#define AMPLITUDE_MIN 0.6

static double powk(double u, double k) { return k == 2.0 ? u * u : pow(u, k); }
/* per frame: u^3 as two products (within an ulp of pow; it shapes a pulse's height, not when it fires) */
static double powk_frame(double u, double k) { return k == 3.0 ? u * u * u : powk(u, k); }

static double pulse_value(double u, double k) { return powk(u, k) * exp(k * (1.0 - u)); }

static double pulse_length(double peak, double k)
{
    /* np.linspace(1, 60, 6000): first u where the pulse < 1e-3.  The pulse falls for u > 1, so
     * the first such grid point is found by bisection (the same point as a scan, ~13 values
     * instead of up to 6,000 per event train: a crowd of 100,000 is created in a fraction of
     * the time) */
    const double step = (60.0 - 1.0) / 5999.0;
#define GRID(i) ((i) == 5999 ? 60.0 : (i) * step + 1.0)
    if (!(pulse_value(GRID(5999), k) < 1e-3)) return peak * 1.0;
    int lo = 0, hi = 5999; /* pulse(grid[hi]) < 1e-3; grid[lo] = 1 is the peak (1 >= 1e-3) */
    while (hi - lo > 1) {
        int mid = lo + (hi - lo) / 2;
        if (pulse_value(GRID(mid), k) < 1e-3) hi = mid;
        else lo = mid;
    }
    return peak * GRID(hi);
#undef GRID
}

void wd_events_init(wd_events *e, uint64_t seed)
{
    memset(e, 0, sizeof *e);
    for (int i = 0; i < 2; i++) {
        int64_t key[3] = {(int64_t)seed, 7919, i};
        wd_rng_init(&e->rng[i], key, 3);
        e->threshold[i] = wd_rng_exponential(&e->rng[i]);
        e->since[i] = 0.0;
        e->t_since[i] = INFINITY;
        e->length[i] = pulse_length(PEAK[i], SHAPE[i]);
    }
    int64_t key[3] = {(int64_t)seed, 7919, 99};
    wd_rng ph;
    wd_rng_init(&ph, key, 3);
    e->phase = wd_rng_uniform(&ph, 0.0, 2 * WD_PI);
}

/* one frame at time t (dt since the previous one): returns the pulse sum, sets *fired */
static double events_train(wd_events *e, int i, double rate, double t, double dt, int *fired)
{
    double lam = rate * dt, tt = dt;
    double last_lam = -e->since[i], last_t = -e->t_since[i];
    *fired = 0;
    if (lam >= last_lam + e->threshold[i] && tt >= last_t + REFRACTORY[i] - 1e-9) {
        last_lam = lam;
        last_t = tt;
        double u = wd_rng_uniform(&e->rng[i], 0.0, 1.0);
        e->threshold[i] = wd_rng_exponential(&e->rng[i]);
        if (e->n_active[i] == WD_MAX_PULSES) { /* documented bound: the oldest visible pulse goes */
            memmove(e->te[i], e->te[i] + 1, (WD_MAX_PULSES - 1) * sizeof(double));
            memmove(e->u[i], e->u[i] + 1, (WD_MAX_PULSES - 1) * sizeof(double));
            e->n_active[i]--;
        }
        e->te[i][e->n_active[i]] = t;
        e->u[i][e->n_active[i]] = u;
        e->n_active[i]++;
        *fired = 1;
    }
    e->since[i] = lam - last_lam;
    e->t_since[i] = tt - last_t;
    /* render, oldest first; drop the pulses that ended */
    double out = 0.0, length = e->length[i];
    int keep = 0;
    for (int k = 0; k < e->n_active[i]; k++) {
        double te = e->te[i][k], uu = e->u[i][k];
        if (t >= te && t < te + length) {
            double tau = t - te;
            double x = wd_fmax(tau / PEAK[i], 0.0);
            double g = tau >= 0 ? powk_frame(x, SHAPE[i]) * wd_exp_mid(SHAPE[i] * (1.0 - x)) : 0.0; /* x <= 60 */
            if (!(tau < length)) g = 0.0;
            out += (AMPLITUDE_MIN + (1.0 - AMPLITUDE_MIN) * uu) * g;
        }
        if (te + length > t) {
            e->te[i][keep] = te;
            e->u[i][keep] = uu;
            keep++;
        }
    }
    e->n_active[i] = keep;
    return wd_fmin(out, 1.0);
}

/* ================================================================ rules (winded.expression.rules) */
/* de Leva region mass fractions, mean of female and male (rules.REGION_MASS_FRACTION) */
static const double REGION_MASS_FRACTION[4] = {
    (0.0668 + 0.0694) / 2, (0.4257 + 0.4346) / 2,
    (2 * (0.0255 + 0.0138 + 0.0056) + 2 * (0.0271 + 0.0162 + 0.0061)) / 2,
    (2 * (0.1478 + 0.0481 + 0.0129) + 2 * (0.1416 + 0.0433 + 0.0137)) / 2};

/* decay_recursion for one frame: the closed form's arithmetic, not a y0 + u.  The factors of
 * a decay a = exp(y), exp(-L) and exp(L) with L = max(log a, -50), are computed once for the
 * five sums that share it, from y: log(exp(y)) is y within an ulp of y, so L = max(y, -50),
 * exp(L) is a itself when y >= -50 and exp(-L) its reciprocal (within 1.5 ulp of the
 * reference's exp: three of its four transcendentals a decay saved; its clip of a to 1e-300
 * only matters below L = -50, where the factors are constants) */
typedef struct { double up, down; } decay_factors;
/* wd_exp(50) and wd_exp(-50), printed with 17 digits (constants, not calls the compiler may or
 * may not fold) */
#define EXP_50 5.184705528587072e+21
#define EXP_MINUS_50 1.9287498479639178e-22
WD_INLINE decay_factors decay_of(double y, double a)
{
    const int in = y >= -50.0;
    decay_factors f = {in ? 1.0 / a : EXP_50, in ? a : EXP_MINUS_50};
    return f;
}
WD_INLINE double decay_sum(decay_factors f, double u, double prev) { return (prev + u * f.up) * f.down; }
WD_INLINE double decay_max(double y, double a, double u, double prev)
{
    decay_factors f = decay_of(y, a);
    return wd_fmax(prev, u * f.up) * f.down;
}

WD_INLINE double smoothstep(double x, double lo, double hi)
{
    double u = wd_clip((x - lo) / (hi - lo), 0.0, 1.0);
    return u * u * (3.0 - 2.0 * u);
}

typedef struct { double comps[4][WD_LANES], fatigue[WD_LANES], resp[WD_LANES], mb[WD_LANES]; } rules_out;

/* The rules' two decays for dt up to RULES_NEAR_DT = 0.35 s / 8 (23 frames per second and more;
 * as the heart's, by wd_exp_decay): exp(-dt / 0.35), |x| <= 0.125, degree 10, and exp(-dt / tau_rec)
 * with tau_rec >= 3 / (1 + 0.15 x 10) = 1.2 s, |x| <= 0.037, degree 9 */
#define RULES_NEAR_DT (0.35 / 8.0)

/* one lane of the rules engine (rules_near_lanes, rules_any_lanes); on[l]: 0 the lane keeps its state, 1 it steps,
 * 2 it steps for the first time (its filters start at the frame's values) */
WD_INLINE void rules_lane(wd_rules_lanes *restrict v, int l, const double *restrict on_in,
                          const double *restrict power_w, const double (*restrict regions)[4],
                          const double *restrict nhr, const double *restrict rr, const double *restrict epoc,
                          const double *restrict dt, rules_out *restrict o, const int near)
{
    {
        const double dtl = dt[l], P = wd_fmax(power_w[l], 0.0);
        const int on = on_in[l] != 0.0, started = on_in[l] != 2.0;
        const double Q0 = wd_fmax(regions[l][0], 0.0), Q1 = wd_fmax(regions[l][1], 0.0);
        const double Q2 = wd_fmax(regions[l][2], 0.0), Q3 = wd_fmax(regions[l][3], 0.0);
        /* the first frame starts the filters at its values */
        const double P_lp0 = started ? v->power_lp[l] : P;
        const double R_lp0 = started ? v->region_lp[0][l] : Q0, R_lp1 = started ? v->region_lp[1][l] : Q1;
        const double R_lp2 = started ? v->region_lp[2][l] : Q2, R_lp3 = started ? v->region_lp[3][l] : Q3;
        const double ya = -dtl / 0.35, a = wd_exp_decay(ya, 10, near); /* exertion_smoothing_s */
        decay_factors fa = decay_of(ya, a);
        double P_lp = decay_sum(fa, (1 - a) * P, P_lp0);
        double R0 = decay_sum(fa, (1 - a) * Q0, R_lp0);
        double R1 = decay_sum(fa, (1 - a) * Q1, R_lp1);
        double R2 = decay_sum(fa, (1 - a) * Q2, R_lp2);
        double R3 = decay_sum(fa, (1 - a) * Q3, R_lp3);
        double total = ((R0 + R1) + R2) + R3;
        double weighted = R0 * REGION_MASS_FRACTION[0] + R1 * REGION_MASS_FRACTION[1] + R2 * REGION_MASS_FRACTION[2]
                          + R3 * REGION_MASS_FRACTION[3];
        double legs = REGION_MASS_FRACTION[3];
        double active = total > 1e-9 ? weighted / wd_fmax(total, 1e-9) : legs;
        double muscle = sqrt(legs / active);                            /* muscle_mass_exponent 0.5 */
        double load = v->displaced_mass[l] / v->body_mass[l];           /* load_exponent 1 */
        double power_eff = P_lp / v->body_mass[l] * load * muscle;
        double e = power_eff / 10.0;                                    /* exertion_ref_w_per_kg */
        double exertion = 1.0 - exp_neg_from_1(-(e * e));               /* exertion_shape 2 */
        double drive = 1.0 * wd_clip(nhr[l], 0.0, 1.0) + 0.6 * wd_fmax(epoc[l], 0.0) / 50.0;
        double fatigue = 1.0 - exp_neg_from_1(-drive);
        double tau_rec = 3.0 * (1.0 + 6.0 * fatigue) / (1.0 + 0.15 * v->tl[l]);
        const double ys = -dtl / tau_rec;
        double strain = decay_max(ys, wd_exp_decay(ys, 9, near), exertion, v->strain[l]);
        double resp = wd_clip((rr[l] - 12.0) / (50.0 - 12.0), 0.0, 1.0);
        double stretch = 1.0 - (1.0 - 0.85 * strain) * (1.0 - 0.45 * fatigue);
        double demand = 0.6 * resp + 0.6 * fatigue;
        double mb = smoothstep(demand, 0.3, 0.3 + 0.5);
        double mouth_open = 0.75 * mb;
        double relax = smoothstep(fatigue, 0.6 - 0.2 / 2, 0.6 + 0.2 / 2);
        double squint = (1.0 - relax) * 0.9 * strain + relax * 0.3;
        double brows = 0.8 * strain - 0.9 * fatigue;
        v->power_lp[l] = on ? P_lp : v->power_lp[l];
        v->region_lp[0][l] = on ? R0 : v->region_lp[0][l];
        v->region_lp[1][l] = on ? R1 : v->region_lp[1][l];
        v->region_lp[2][l] = on ? R2 : v->region_lp[2][l];
        v->region_lp[3][l] = on ? R3 : v->region_lp[3][l];
        v->strain[l] = on ? strain : v->strain[l];
        o->comps[0][l] = wd_clip(stretch, 0, 1);
        o->comps[1][l] = wd_clip(mouth_open, 0, 1);
        o->comps[2][l] = wd_clip(squint, 0, 1);
        o->comps[3][l] = wd_clip(brows, -1, 1);
        o->fatigue[l] = fatigue;
        o->resp[l] = resp;
        o->mb[l] = mb;
    }
}

/* the rules engine for lanes l0..l1-1 of a block (those with on[l] != 0; the others keep their
 * state): one loop over the lanes, the state and parameters read and written in place, the
 * inputs and outputs at [l] (a character alone: one lane of the same code); two copies, as the
 * heart's */
#define RULES_KERNEL(name, near)                                                                             \
    WD_CLONES static void name(wd_rules_lanes *restrict v, int l0, int l1, const double *restrict on_in,     \
                               const double *restrict power_w, const double (*restrict regions)[4],         \
                               const double *restrict nhr, const double *restrict rr,                       \
                               const double *restrict epoc, const double *restrict dt, rules_out *restrict o) \
    {                                                                                                        \
        WD_SIMD                                                                                              \
        for (int l = l0; l < l1; l++) rules_lane(v, l, on_in, power_w, regions, nhr, rr, epoc, dt, o, near); \
    }
RULES_KERNEL(rules_near_lanes, 1)
RULES_KERNEL(rules_any_lanes, 0)

/* ================================================================ Hampel (filters.StreamingHampel) */
static double median_of(const double *v, int n)
{
    double s[WD_MAX_HAMPEL];
    memcpy(s, v, (size_t)n * sizeof(double));
    for (int i = 1; i < n; i++) { /* insertion sort: n <= 41 */
        double x = s[i];
        int j = i - 1;
        while (j >= 0 && s[j] > x) { s[j + 1] = s[j]; j--; }
        s[j + 1] = x;
    }
    return s[n / 2];
}

static inline double min2(double a, double b) { return a < b ? a : b; }
static inline double max2(double a, double b) { return a > b ? a : b; }
static inline double med3(double a, double b, double c) { return max2(min2(a, b), min2(max2(a, b), c)); }

/* the median of each of the 4 columns of v (n rows): min/max networks for the windows of 3 and
 * 5 frames (30 and 60 fps; a network picks an element, as a sort does), a sort otherwise */
WD_INLINE void medians4(const double (*v)[4], int n, double med[4])
{
    if (n == 3)
        for (int c = 0; c < 4; c++) med[c] = med3(v[0][c], v[1][c], v[2][c]);
    else if (n == 5)
        for (int c = 0; c < 4; c++) {
            double a = v[0][c], b = v[1][c], d = v[2][c], e = v[3][c];
            med[c] = med3(v[4][c], max2(min2(a, b), min2(d, e)), min2(max2(a, b), max2(d, e)));
        }
    else
        for (int c = 0; c < 4; c++) {
            double col[WD_MAX_HAMPEL];
            for (int i = 0; i < n; i++) col[i] = v[i][c];
            med[c] = median_of(col, n);
        }
}

static void hampel_init(wd_hampel *h, int half)
{
    memset(h, 0, sizeof *h);
    h->h = half;
    h->size = 2 * half + 1;
}

WD_INLINE void hampel_push(wd_hampel *h, const double *x, double *out)
{
    const double n_sigma = 3.0, min_jump = 0.1, mad_to_sigma = 1.4826;
    int size = h->size;
    int slot;
    if (h->n == 0) {
        for (int i = 0; i < size; i++) memcpy(h->buf[i], x, 4 * sizeof(double));
        h->head = 0;
        slot = size - 1;
    } else {
        slot = h->head;                 /* overwrite the oldest */
        memcpy(h->buf[slot], x, 4 * sizeof(double));
        h->head = h->head + 1 == size ? 0 : h->head + 1; /* not % size: an integer division */
    }
    double med[4], dev[4], mad[4];
    medians4((const double (*)[4])h->buf, size, med);
    for (int c = 0; c < 4; c++) dev[c] = fabs(x[c] - med[c]);
    if (h->n == 0) for (int i = 0; i < size; i++) memcpy(h->dev[i], dev, sizeof dev);
    else memcpy(h->dev[slot], dev, sizeof dev);
    h->n++;
    medians4((const double (*)[4])h->dev, size, mad);
    for (int c = 0; c < 4; c++) {
        int mask = (dev[c] > n_sigma * mad_to_sigma * mad[c]) && (dev[c] > min_jump);
        if (h->have_prev) mask = mask && fabs(x[c] - h->prev_out[c]) > min_jump;
        else mask = 0;
        out[c] = mask ? med[c] : x[c];
    }
    memcpy(h->prev_out, out, 4 * sizeof(double));
    h->have_prev = 1;
}

/* ================================================================ expression (StreamingExpression) */
void wd_expression_init(wd_expression *x, const winded_options *o, double body_mass, double displaced_mass,
                        double dt_nominal, const winded_face_model *model, wd_rules_lanes *rules, int lane)
{
    memset(x, 0, sizeof *x);
    x->rules = rules;
    x->lane = lane;
    rules->power_lp[lane] = rules->strain[lane] = 0.0;
    for (int k = 0; k < 4; k++) rules->region_lp[k][lane] = 0.0;
    rules->body_mass[lane] = body_mass;
    rules->displaced_mass[lane] = wd_fmax(displaced_mass, body_mass);
    rules->tl[lane] = o->training_level;
    memcpy(x->expr, o->expressiveness, sizeof x->expr);
    int h = (int)rint(0.04 / dt_nominal); /* FilterParams.half_window: Python round, half to even */
    if (h < 1) h = 1;
    if (h > (WD_MAX_HAMPEL - 1) / 2) h = (WD_MAX_HAMPEL - 1) / 2;
    hampel_init(&x->hampel, h);
    wd_events_init(&x->events, o->seed);
    x->model = model;
}

static void model_predict(const winded_face_model *m, const double *f, double *out)
{
    double xs[4];
    for (int d = 0; d < 4; d++) xs[d] = (f[d] - m->mean[d]) / m->scale[d];
    for (int c = 0; c < 4; c++) {
        double s = 0.0;
        const double *sv = m->sv[c];
        for (int i = 0; i < m->n_sv[c]; i++) {
            double d0 = xs[0] - sv[4 * i], d1 = xs[1] - sv[4 * i + 1], d2 = xs[2] - sv[4 * i + 2], d3 = xs[3] - sv[4 * i + 3];
            s += exp(-m->gamma[c] * (((d0 * d0 + d1 * d1) + d2 * d2) + d3 * d3)) * m->dual[c][i];
        }
        out[c] = s + m->intercept[c];
    }
}

int winded_face_model_predict(const winded_face_model *model, const double features[4], double out[4])
{
    if (!model || !features || !out) return WINDED_ERR_ARGUMENT;
    model_predict(model, features, out);
    return WINDED_OK;
}

/* the breathing phase modulo 2 pi: fmod's exact result (below 4 pi it is the subtraction, exact
 * by Sterbenz's lemma; fmod itself beyond) */
static double phase_mod(double phase)
{
    if (phase >= 0 && phase < 2 * WD_PI) return phase;
    if (phase >= 2 * WD_PI && phase < 4 * WD_PI) return phase - 2 * WD_PI;
    double r = fmod(phase, 2 * WD_PI);
    return r < 0 ? r + 2 * WD_PI : r;
}

/* the breathing cycle's depth of lanes l0..l1-1: their phases' cosines over the lanes */
WD_INLINE double breath_depth(double ph, double mb, double e1)
{
    double cycle = 0.5 * (1.0 - wd_cos(ph));
    return wd_clip(0.25 * mb * cycle * e1, 0.0, 1.0);
}
WD_CLONES static void breath_lanes(int l0, int l1, const double *ph, const double *mb, const double *e1, double *br)
{
    if (l1 - l0 == 1) { /* a character alone: no loop to set up */
        br[l0] = breath_depth(ph[l0], mb[l0], e1[l0]);
        return;
    }
    WD_SIMD
    for (int l = l0; l < l1; l++) br[l] = breath_depth(ph[l], mb[l], e1[l]);
}

/* one member's components through the Hampel filter, the rate limit and its expressiveness, in
 * one function with an AVX2 copy (the 4 components are one vector; with the events in it too,
 * +59 instructions alone, +57 a member) */
WD_CLONES static void face_filter(wd_expression *x, const double *raw, double dt, double *comps)
{
    double clean[4];
    hampel_push(&x->hampel, raw, clean);
    if (x->have_last) {
        double st = 5.0 * dt; /* FilterParams.max_rate_per_s */
        for (int c = 0; c < 4; c++) clean[c] = wd_clip(clean[c], x->last_out[c] - st, x->last_out[c] + st);
    }
    memcpy(x->last_out, clean, sizeof clean);
    x->have_last = 1;
    for (int c = 0; c < 4; c++) comps[c] = clean[c] * x->expr[c];
    for (int c = 0; c < 3; c++) comps[c] = wd_clip(comps[c], 0.0, 1.0);
    comps[3] = wd_clip(comps[3], -1.0, 1.0);
}

void wd_expression_push_lanes(int l0, int l1, wd_expression *const *xs, const double *power_w,
                              const double (*regions)[4], const double *work_j, const double *nhr, const double *rr,
                              const double *epoc, const double *dt, wd_expr_frame *const *outs)
{
    rules_out r;
    double on[WD_LANES], ph[WD_LANES], mbs[WD_LANES], e1[WD_LANES], br[WD_LANES]; /* at [l0, l1) */
    wd_rules_lanes *rules = NULL;
    for (int l = l0; l < l1; l++) {
        wd_expression *x = xs[l];
        on[l] = ph[l] = mbs[l] = e1[l] = 0.0;
        if (!x) continue;
        x->time_s = x->started ? x->time_s + dt[l] : 0.0;
        on[l] = x->started ? 1.0 : 2.0; /* 2: the rules' first frame */
        x->started = 1;
        rules = x->rules;
    }
    if (!rules) return;
    if (all_at_most(dt + l0, l1 - l0, RULES_NEAR_DT)) rules_near_lanes(rules, l0, l1, on, power_w, regions, nhr, rr, epoc, dt, &r);
    else rules_any_lanes(rules, l0, l1, on, power_w, regions, nhr, rr, epoc, dt, &r);
    for (int l = l0; l < l1; l++) {
        wd_expression *x = xs[l];
        if (!x) continue;
        wd_expr_frame *out = outs[l];
        double raw[4], mb = r.mb[l];
        for (int c = 0; c < 4; c++) raw[c] = r.comps[c][l];
        if (x->model) {
            double f[4] = {work_j[l], power_w[l], nhr[l], epoc[l]};
            model_predict(x->model, f, raw);
            for (int c = 0; c < 3; c++) raw[c] = wd_clip(raw[c], 0.0, 1.0);
            raw[3] = wd_clip(raw[3], -1.0, 1.0);
            mb = wd_clip(raw[1] / wd_fmax(0.75, 1e-9), 0.0, 1.0);
        }
        face_filter(x, raw, dt[l], out->comps);
        double puff = (PUFF_REST + PUFF_FATIGUE * r.fatigue[l] + PUFF_RESP * r.resp[l]) / 60.0;
        double gulp = (GULP_REST + GULP_RATE * r.fatigue[l] * r.resp[l]) / 60.0;
        int f0, f1;
        out->puff = events_train(&x->events, 0, puff, x->time_s, dt[l], &f0);
        out->gulp = events_train(&x->events, 1, gulp, x->time_s, dt[l], &f1);
        out->fired = f0 | (f1 << 1);
        ph[l] = x->events.phase + (2 * WD_PI) * (rr[l] / 60.0 * dt[l]);
        x->events.phase = phase_mod(ph[l]);
        mbs[l] = mb;
        e1[l] = x->expr[1];
    }
    breath_lanes(l0, l1, ph, mbs, e1, br);
    for (int l = l0; l < l1; l++)
        if (xs[l]) outs[l]->breath = br[l];
}

void wd_expression_push(wd_expression *x, double power_w, const double regions[4], double work_j, double nhr,
                        double rr, double epoc, double dt, wd_expr_frame *out)
{
    /* its lane's inputs at [lane] */
    const int l = x->lane;
    wd_expression *xs[WD_LANES];
    wd_expr_frame *outs[WD_LANES];
    double pw[WD_LANES], reg[WD_LANES][4], work[WD_LANES], n[WD_LANES], r[WD_LANES], e[WD_LANES], d[WD_LANES];
    xs[l] = x;
    outs[l] = out;
    pw[l] = power_w;
    memcpy(reg[l], regions, sizeof reg[l]);
    work[l] = work_j;
    n[l] = nhr;
    r[l] = rr;
    e[l] = epoc;
    d[l] = dt;
    wd_expression_push_lanes(l, l + 1, xs, pw, (const double (*)[4])reg, work, n, r, e, d, outs);
}

/* ================================================================ ARKit and FACS (winded.retarget) */
enum { A_JAW_OPEN = 17, A_MOUTH_CLOSE = 18, A_FUNNEL = 19, A_PUCKER = 20, A_STRETCH_L = 29, A_STRETCH_R = 30,
       A_ROLL_LOWER = 31, A_PRESS_L = 35, A_PRESS_R = 36, A_UPPER_UP_L = 39, A_UPPER_UP_R = 40, A_BROW_DOWN_L = 41,
       A_BROW_DOWN_R = 42, A_BROW_INNER_UP = 43, A_CHEEK_PUFF = 46, A_CHEEK_SQUINT_L = 47, A_CHEEK_SQUINT_R = 48,
       A_EYE_SQUINT_L = 5, A_EYE_SQUINT_R = 12, A_EYE_BLINK_L = 0, A_EYE_BLINK_R = 7, A_NOSE_SNEER_L = 49,
       A_NOSE_SNEER_R = 50 };
#define BROW_GAIN 2.0 /* winded.retarget.BROW_GAIN */

/* DEFAULT_ARKIT_MAPPING of n frames: their 14 distinct values over the lanes, then each frame's
 * 52 weights stored once (runs of zeros as wide stores; a memset of all 52 was a rep stos of 52
 * steps).  Sources in the mapping's order; each target clipped to 0..1, the others 0. */
enum { K_STRETCH, K_UPPER_UP, K_JAW, K_EYE_SQUINT, K_CHEEK_SQUINT, K_BLINK, K_BROW_DOWN, K_SNEER, K_BROW_INNER_UP,
       K_CHEEK_PUFF, K_FUNNEL, K_PUCKER, K_PRESS, K_ROLL_LOWER, K_MOUTH_CLOSE, K_N };
/* the 14 values of one frame at k[K s] (s: the stride of the lanes' arrays) */
WD_INLINE void arkit_values(double c0, double c1, double c2, double c3, double p, double g, double b, double *k,
                            int s)
{
    double bd = wd_fmax(c3, 0.0), bu = wd_fmax(-c3, 0.0);
    k[s * K_STRETCH] = wd_clip(c0 * 1.0, 0.0, 1.0);
    k[s * K_UPPER_UP] = wd_clip(c0 * 0.3, 0.0, 1.0);
    double jaw = wd_clip(c1 * 1.0 + b * 1.0, 0.0, 1.0);
    k[s * K_EYE_SQUINT] = wd_clip(c2 * 1.0, 0.0, 1.0);
    k[s * K_CHEEK_SQUINT] = wd_clip(c2 * 0.5, 0.0, 1.0);
    k[s * K_BLINK] = wd_clip(c2 * 0.3, 0.0, 1.0);
    k[s * K_BROW_DOWN] = wd_clip(bd * BROW_GAIN, 0.0, 1.0);
    k[s * K_SNEER] = wd_clip(bd * 0.5, 0.0, 1.0);
    k[s * K_BROW_INNER_UP] = wd_clip(bu * BROW_GAIN, 0.0, 1.0);
    k[s * K_CHEEK_PUFF] = wd_clip(p * 1.0, 0.0, 1.0);
    k[s * K_FUNNEL] = wd_clip(p * 0.6, 0.0, 1.0);
    k[s * K_PUCKER] = wd_clip(p * 0.3, 0.0, 1.0);
    k[s * K_PRESS] = wd_clip(g * 0.8, 0.0, 1.0);
    k[s * K_ROLL_LOWER] = wd_clip(g * 0.5, 0.0, 1.0);
    double mouth_close = wd_clip(g * 0.5, 0.0, 1.0);
    jaw *= 1.0 - 0.8 * wd_clip(g, 0.0, 1.0); /* GULP_JAW_CLOSE */
    k[s * K_JAW] = jaw;
    k[s * K_MOUTH_CLOSE] = wd_fmin(mouth_close, jaw);
}

/* the 52 weights of one frame from its values k[K s] */
WD_INLINE void arkit_store(const double *k, int s, double *out)
{
    out[A_EYE_BLINK_L] = k[s * K_BLINK]; memset(out + 1, 0, 4 * sizeof(double));
    out[A_EYE_SQUINT_L] = k[s * K_EYE_SQUINT]; out[6] = 0.0; out[A_EYE_BLINK_R] = k[s * K_BLINK];
    memset(out + 8, 0, 4 * sizeof(double)); out[A_EYE_SQUINT_R] = k[s * K_EYE_SQUINT];
    memset(out + 13, 0, 4 * sizeof(double)); out[A_JAW_OPEN] = k[s * K_JAW];
    out[A_MOUTH_CLOSE] = k[s * K_MOUTH_CLOSE]; out[A_FUNNEL] = k[s * K_FUNNEL]; out[A_PUCKER] = k[s * K_PUCKER];
    memset(out + 21, 0, 8 * sizeof(double)); out[A_STRETCH_L] = k[s * K_STRETCH];
    out[A_STRETCH_R] = k[s * K_STRETCH]; out[A_ROLL_LOWER] = k[s * K_ROLL_LOWER];
    memset(out + 32, 0, 3 * sizeof(double)); out[A_PRESS_L] = k[s * K_PRESS]; out[A_PRESS_R] = k[s * K_PRESS];
    memset(out + 37, 0, 2 * sizeof(double)); out[A_UPPER_UP_L] = k[s * K_UPPER_UP];
    out[A_UPPER_UP_R] = k[s * K_UPPER_UP]; out[A_BROW_DOWN_L] = k[s * K_BROW_DOWN];
    out[A_BROW_DOWN_R] = k[s * K_BROW_DOWN]; out[A_BROW_INNER_UP] = k[s * K_BROW_INNER_UP];
    memset(out + 44, 0, 2 * sizeof(double)); out[A_CHEEK_PUFF] = k[s * K_CHEEK_PUFF];
    out[A_CHEEK_SQUINT_L] = k[s * K_CHEEK_SQUINT]; out[A_CHEEK_SQUINT_R] = k[s * K_CHEEK_SQUINT];
    out[A_NOSE_SNEER_L] = k[s * K_SNEER]; out[A_NOSE_SNEER_R] = k[s * K_SNEER]; out[51] = 0.0;
}

WD_CLONES static void arkit_lanes(int n, const double (*restrict c)[WD_LANES], const double *restrict puff,
                                  const double *restrict gulp, const double *restrict breath, double *const *outs)
{
    double k[K_N][WD_LANES];
    WD_SIMD
    for (int l = 0; l < n; l++)
        arkit_values(c[0][l], c[1][l], c[2][l], c[3][l], puff[l], gulp[l], breath[l], &k[0][l], WD_LANES);
    for (int l = 0; l < n; l++) arkit_store(&k[0][l], WD_LANES, outs[l]);
}

void wd_arkit_lanes(int n, const double (*c)[WD_LANES], const double *puff, const double *gulp, const double *breath,
                    double *const *out)
{
    arkit_lanes(n, c, puff, gulp, breath, out);
}

/* one frame's weights (an AVX2 copy too: its zeros go out as 32-byte stores) */
WD_CLONES static void to_arkit(const double *c, double puff, double gulp, double breath, double *out)
{
    double k[K_N];
    arkit_values(c[0], c[1], c[2], c[3], puff, gulp, breath, k, 1);
    arkit_store(k, 1, out);
}

void wd_to_arkit(const double c[4], double puff, double gulp, double breath, double out[52])
{
    to_arkit(c, puff, gulp, breath, out);
}

static const char *const FACS_NAMES[WINDED_N_FACS] = {"AU20", "AU10", "AU26", "AU7",  "AU6",  "AU43",
                                                      "AU4",  "AU9",  "AU1",  "AU34", "AU22", "AU18",
                                                      "AU24", "AU28", "AD80", "AU27", "AU25"};

const char *winded_facs_name(int i) { return i >= 0 && i < WINDED_N_FACS ? FACS_NAMES[i] : NULL; }

int winded_facs(const winded_frame *f, double *out, int n_out)
{
    if (!f || !out || n_out < WINDED_N_FACS) return WINDED_ERR_ARGUMENT;
    const double *c = f->components;
    double bd = wd_fmax(c[3], 0.0), bu = wd_fmax(-c[3], 0.0);
    double v[WINDED_N_FACS] = {c[0] * 1.0, c[0] * 0.3, c[1] * 1.0 + f->breath_cycle * 1.0, c[2] * 1.0, c[2] * 0.5,
                               c[2] * 0.3, bd * BROW_GAIN, bd * 0.5, bu * BROW_GAIN, f->breath_puff * 1.0,
                               f->breath_puff * 0.6, f->breath_puff * 0.3, f->gulp * 0.8, f->gulp * 0.5, f->gulp * 1.0,
                               0, 0};
    double jaw = wd_clip(c[1] + f->breath_cycle, 0.0, 1.0);
    for (int i = 0; i < WINDED_N_FACS - 2; i++) v[i] = wd_clip(v[i], 0.0, 1.0);
    v[WINDED_N_FACS - 2] = wd_clip((jaw - 0.6) / 0.4, 0.0, 1.0); /* AU27 */
    v[WINDED_N_FACS - 1] = wd_clip(jaw * 5.0, 0.0, 1.0);          /* AU25 */
    memcpy(out, v, sizeof v);
    return WINDED_OK;
}
