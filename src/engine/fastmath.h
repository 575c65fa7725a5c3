/*
 * sin and cos together, for the polarity vectors: one call per cell per
 * step, where libm's general sincos dominated the motility cost. Argument
 * reduction by pi/2 with a two-part constant (exact products for |x| < 1e6),
 * then Taylor series on |r| <= pi/4 truncated after r^17 (sin) and r^16
 * (cos), whose remainders are below 1e-17. Accuracy: a few ulp (tested
 * against libm). Deterministic: plain double arithmetic in a fixed order.
 */
#ifndef TD_FASTMATH_H
#define TD_FASTMATH_H

#include <math.h>

/* |x| < 1e6 only; branch-free (the quadrant is chosen by arithmetic), so a
   loop over cells vectorises. */
static inline void td_sincos_small(double x, double *s, double *c)
{
    const double two_over_pi = 0.63661977236758134308;
    const double pio2_hi = 1.57079632673412561417e+00; /* 33 bits: q * pio2_hi is exact */
    const double pio2_lo = 6.07710050650619224932e-11; /* pi/2 - pio2_hi */
    const double magic = 6755399441055744.0;           /* 1.5 * 2^52: rounds to an integer */
    double q = (x * two_over_pi + magic) - magic;
    double r = (x - q * pio2_hi) - q * pio2_lo;
    double z = r * r;
    /* 1/n! for n = 3, 5, ..., 17 and n = 2, 4, ..., 16 */
    double sr = r + r * z * (-1.0 / 6 + z * (1.0 / 120 + z * (-1.0 / 5040 + z * (1.0 / 362880 +
                z * (-1.0 / 39916800 + z * (1.0 / 6227020800.0 + z * (-1.0 / 1307674368000.0 +
                z * (1.0 / 355687428096000.0))))))));
    double cr = 1.0 + z * (-0.5 + z * (1.0 / 24 + z * (-1.0 / 720 + z * (1.0 / 40320 +
                z * (-1.0 / 3628800 + z * (1.0 / 479001600.0 + z * (-1.0 / 87178291200.0 +
                z * (1.0 / 20922789888000.0))))))));
    /* quadrant k: (sin, cos) = (sr, cr), (cr, -sr), (-sr, -cr), (-cr, sr) */
    int k = (int)q & 3;
    double ss = 1.0 - (double)(k & 2);         /* -1 in quadrants 2, 3 */
    double sc = 1.0 - (double)((k + 1) & 2);   /* -1 in quadrants 1, 2 */
    *s = ss * ((k & 1) ? cr : sr);
    *c = sc * ((k & 1) ? sr : cr);
}

static inline void td_sincos(double x, double *s, double *c)
{
    if (!(fabs(x) < 1e6)) { /* huge or non-finite: leave it to libm */
        *s = sin(x);
        *c = cos(x);
        return;
    }
    td_sincos_small(x, s, c);
}

#endif
