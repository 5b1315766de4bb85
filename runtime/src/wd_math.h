/* exp and cos for the lane kernels (physiology, rules, events): branch-free inline code of
 * plain IEEE operations, so a loop over the lanes of a crowd block vectorizes (libm's are calls)
 * and a character alone, which runs the same code, gets the same bits.  Written by hand because
 * C has no vectorizable libm (glibc's libmvec needs -ffast-math and differs from its scalar
 * functions); the methods are the classic ones (Cody & Waite 1980 range reduction, fdlibm's
 * kernels):
 * - wd_exp: x = n ln2 + r, |r| <= ln2/2 (ln2 in two parts, n ln2_hi exact), exp(r) by its Taylor
 *   series to degree 13 (truncation < 4e-18 relative), 2^n applied as two halves so that the
 *   whole range to the overflow and the subnormals comes out right.  wd_exp_mid: the same for
 *   |x| <= 700 without the clamp and the split (bit for bit wd_exp's value there).
 * - wd_exp_near(x, d): exp's Taylor series to degree d near 0 (|x| <= wd_exp_near_max(d)), for
 *   the decays exp(-dt / tau); wd_exp_near_any picks it or wd_exp by the argument.
 * - wd_cos: x = n pi/2 + r (pi/2 in three parts: r good to ~1e-25 absolute for |x| < 1e5),
 *   fdlibm's k_cos.c / k_sin.c polynomials on |r| <= pi/4, picked by the quadrant.
 * - wd_one_minus_exp_neg_over(x) = (1 - exp(-x)) / x (= -expm1(-x) / x), x >= 0: its series for
 *   x < 0.25 (truncation < 2e-19 relative), else through wd_exp.
 * Errors against glibc's libm (itself within an ulp of the exact values), asserted by
 * runtime/tests/test_winded.c over the ranges the kernels use (docs/runtime.md): wd_exp <= 1
 * ulp on [-745, 709.7] (subnormal results too, in their ulps), wd_exp_near <= 1 ulp on its
 * ranges, wd_cos <= 2.3e-16 absolute on [-1e3, 1e3], the EPOC factor <= 4 ulp.  (The rules' decays need no log: see decay_of.)
 * No NaN or infinite argument reaches them (inputs are checked at the API). */
#ifndef WD_MATH_H
#define WD_MATH_H

#include <stdint.h>
#include <string.h>

#if defined(__GNUC__)
#define WD_MATH_INLINE static inline __attribute__((always_inline))
#else
#define WD_MATH_INLINE static inline
#endif

WD_MATH_INLINE uint64_t wd_bits(double x)
{
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}
WD_MATH_INLINE double wd_from_bits(uint64_t u)
{
    double x;
    memcpy(&x, &u, sizeof x);
    return x;
}

#define WD_SHIFTER 6755399441055744.0 /* 1.5 * 2^52: x + it rounds x to an integer held in the low bits */

/* exp(r) for x = n ln2 + r (Cody & Waite), *k: x log2e + WD_SHIFTER, n in its low bits */
WD_MATH_INLINE double wd_exp_reduced(double x, double *k)
{
    const double log2e = 1.4426950408889634, ln2_hi = 6.93147180369123816490e-01, ln2_lo = 1.90821492927058770002e-10;
    *k = x * log2e + WD_SHIFTER;
    double n = *k - WD_SHIFTER;
    double r = (x - n * ln2_hi) - n * ln2_lo;
    double p = 1.0 / 6227020800.0;
    p = p * r + 1.0 / 479001600.0;
    p = p * r + 1.0 / 39916800.0;
    p = p * r + 1.0 / 3628800.0;
    p = p * r + 1.0 / 362880.0;
    p = p * r + 1.0 / 40320.0;
    p = p * r + 1.0 / 5040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    return p;
}

WD_MATH_INLINE double wd_exp(double x)
{
    x = x < -746.0 ? -746.0 : (x > 710.0 ? 710.0 : x); /* beyond: 0 and inf all the same */
    double k, p = wd_exp_reduced(x, &k), n = k - WD_SHIFTER;
    /* 2^n = 2^h 2^(n - h), h ~ n / 2: both factors normal for |n| <= 1077 */
    double kh = n * 0.5 + WD_SHIFTER, h = kh - WD_SHIFTER;
    double kl = (n - h) + WD_SHIFTER;
    double s1 = wd_from_bits((wd_bits(kh) + 1023u) << 52), s2 = wd_from_bits((wd_bits(kl) + 1023u) << 52);
    return (p * s1) * s2;
}

/* wd_exp for |x| <= WD_EXP_MID_MAX only, bit for bit (the result is normal: 2^n applied as one
 * factor is exact, as wd_exp's two are), without the clamp and the split of 2^n (~8 operations
 * fewer) */
#define WD_EXP_MID_MAX 700.0
WD_MATH_INLINE double wd_exp_mid(double x)
{
    double k, p = wd_exp_reduced(x, &k);
    return p * wd_from_bits((wd_bits(k) + 1023u) << 52);
}

WD_MATH_INLINE double wd_cos(double x)
{
    /* pi/2 in three parts of 33 bits each (fdlibm's pio2_1, pio2_2, pio2_3): n pio2_1 and
     * n pio2_2 are exact for |n| < 2^20 */
    const double invpio2 = 6.36619772367581382433e-01, pio2_1 = 1.57079632673412561417e+00,
                 pio2_2 = 6.07710050630396597660e-11, pio2_3 = 2.02226624871116645580e-21;
    const double C1 = 4.16666666666666019037e-02, C2 = -1.38888888888741095749e-03, C3 = 2.48015872894767294178e-05,
                 C4 = -2.75573143513906633035e-07, C5 = 2.08757232129817482790e-09, C6 = -1.13596475577881948265e-11;
    const double S1 = -1.66666666666666324348e-01, S2 = 8.33333333332248946124e-03, S3 = -1.98412698298579493134e-04,
                 S4 = 2.75573137070700676789e-06, S5 = -2.50507602534068634195e-08, S6 = 1.58969099521155010221e-10;
    double k = x * invpio2 + WD_SHIFTER, n = k - WD_SHIFTER;
    double r = ((x - n * pio2_1) - n * pio2_2) - n * pio2_3;
    uint64_t q = wd_bits(k) & 3u; /* n mod 4 (2^51 + n in the low bits) */
    double z = r * r;
    double rc = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))), hz = 0.5 * z, w = 1.0 - hz;
    double c = w + (((1.0 - w) - hz) + z * rc);
    double sn = r + (z * r) * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    /* cos(n pi/2 + r): cos r, -sin r, -cos r, sin r */
    double v = (q & 1u) ? sn : c;
    return ((q + 1u) & 2u) ? -v : v;
}

/* 1 / k!, k = 0..13 (a switch, not an array: a header's unused static array is a warning) */
WD_MATH_INLINE double wd_inv_fact(int k)
{
    switch (k) {
    case 0: case 1: return 1.0;
    case 2: return 0.5;
    case 3: return 1.0 / 6.0;
    case 4: return 1.0 / 24.0;
    case 5: return 1.0 / 120.0;
    case 6: return 1.0 / 720.0;
    case 7: return 1.0 / 5040.0;
    case 8: return 1.0 / 40320.0;
    case 9: return 1.0 / 362880.0;
    case 10: return 1.0 / 3628800.0;
    case 11: return 1.0 / 39916800.0;
    case 12: return 1.0 / 479001600.0;
    default: return 1.0 / 6227020800.0;
    }
}

/* exp(x) near 0: its Taylor series to degree d (4..10; a constant, so the loop unrolls), no
 * range reduction and no scaling, 2 d operations instead of wd_exp's ~50, for |x| <=
 * wd_exp_near_max(d) only (there the truncation is below 3e-18 relative and the result within 1
 * ulp of libm: test_winded.c).  The decays exp(-dt / tau) of the lane kernels have such arguments
 * at any usual frame rate, each site with the degree its smallest tau needs; wd_exp_near_any
 * picks it per argument, so a lane's result depends on its own argument only (a crowd member's
 * equals its character's alone). */
WD_MATH_INLINE double wd_exp_near(double x, int d)
{
    double p = wd_inv_fact(d);
    for (int k = d - 1; k >= 0; k--) p = p * x + wd_inv_fact(k);
    return p;
}
WD_MATH_INLINE double wd_exp_near_max(int d)
{
    switch (d) {
    case 4: return 4.8828125e-4; /* 2^-11 */
    case 5: return 1.953125e-3;  /* 2^-9 */
    case 6: return 7.8125e-3;    /* 2^-7 */
    case 7: return 1.5625e-2;    /* 2^-6 */
    case 8: return 3.125e-2;     /* 2^-5 */
    case 9: return 6.25e-2;      /* 2^-4 */
    default: return 0.125;       /* 2^-3, d = 10 */
    }
}
/* exp(x): wd_exp_near(x, d) where it holds, else wd_exp (both computed where a loop vectorizes:
 * the kernels call wd_exp_near directly when every lane's argument is known to be near 0) */
WD_MATH_INLINE double wd_exp_near_any(double x, int d)
{
    double near = wd_exp_near(x, d), far = wd_exp(x);
    return (x >= -wd_exp_near_max(d) && x <= wd_exp_near_max(d)) ? near : far;
}
/* a lane kernel's decay: wd_exp_near where the caller knows every lane's argument is in range
 * (near, a constant of the kernel's copy), else wd_exp_near_any (the same bits for a lane either way) */
WD_MATH_INLINE double wd_exp_decay(double x, int d, int near) { return near ? wd_exp_near(x, d) : wd_exp_near_any(x, d); }

/* (1 - exp(-x)) / x for 0 <= x: its series to degree d, sum over n of (-x)^n / (n + 1)!
 * (d = 12: x < 0.25, truncation < 2e-19 relative; d = 4: x <= 2^-11, 1 ulp: test_winded.c) */
WD_MATH_INLINE double wd_one_minus_exp_neg_over_series(double x, int d)
{
    double p = wd_inv_fact(d + 1);
    for (int n = d - 1; n >= 0; n--) p = -x * p + wd_inv_fact(n + 1);
    return p;
}

/* (1 - exp(-x)) / x for x >= 0 (the EPOC gain's -expm1(-x) / x) */
WD_MATH_INLINE double wd_one_minus_exp_neg_over(double x)
{
    double p = wd_one_minus_exp_neg_over_series(x, 12);
    double big = (1.0 - wd_exp(-x)) / (x >= 0.25 ? x : 1.0);
    return x < 0.25 ? p : big;
}

#endif
