/* The sample object: one line of `tissued run` output, one message of the server's stream. */
#include "tissued/scene.h"

#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/*
 * A number printed with the fewest digits that read back as exactly the
 * same double. cJSON's own printing stops at 15 digits when that is merely
 * close (0.0016681021210511197 became 0.00166810212105112), which loses the
 * last bits of every sample.
 *
 * The rule (the output format of every sample ever written): "%.15g" if it reads back
 * exactly, else "%.16g" if it does, else "%.17g". With snprintf and strtod (up to three
 * of each) that was most of a stress message's cost to the server; td_format_g gets the
 * same bytes with integer arithmetic where it can (the server's JSON printer uses it too).
 */
#ifdef __SIZEOF_INT128__
__extension__ typedef unsigned __int128 u128;

static u128 pow10_u128(int k) /* 10^k, 0 <= k <= 38 */
{
    static const uint64_t p[20] = {1, 10, 100, 1000, 10000, 100000, 1000000, 10000000, 100000000,
                                   1000000000, 10000000000, 100000000000, 1000000000000,
                                   10000000000000, 100000000000000, 1000000000000000,
                                   10000000000000000, 100000000000000000, 1000000000000000000,
                                   10000000000000000000u};
    return k < 20 ? p[k] : (u128)p[19] * p[k - 19];
}

/* "%.<n>g" of the n-digit decimal d (d < 10^n, or d == 10^n after a carry) times
   10^(x10 - n + 1): the leading digit's decimal exponent is x10. Trailing zeros dropped. */
static int format_g(char *out, bool neg, uint64_t d, int n, int x10)
{
    char dig[24];
    for (int i = n - 1; i >= 0; i--, d /= 10)
        dig[i] = (char)('0' + d % 10);
    if (d) { /* rounding carried into a new digit: 10^n, one exponent up */
        dig[0] = '1';
        for (int i = 1; i < n; i++)
            dig[i] = '0';
        x10++;
    }
    int nd = n;
    while (nd > 1 && dig[nd - 1] == '0')
        nd--;
    char *o = out;
    if (neg)
        *o++ = '-';
    if (x10 < -4 || x10 >= n) {
        *o++ = dig[0];
        if (nd > 1) {
            *o++ = '.';
            for (int i = 1; i < nd; i++)
                *o++ = dig[i];
        }
        o += sprintf(o, "e%c%02d", x10 < 0 ? '-' : '+', x10 < 0 ? -x10 : x10);
    } else if (x10 >= 0) {
        for (int i = 0; i <= x10; i++)
            *o++ = i < nd ? dig[i] : '0';
        if (nd > x10 + 1) {
            *o++ = '.';
            for (int i = x10 + 1; i < nd; i++)
                *o++ = dig[i];
        }
    } else {
        *o++ = '0';
        *o++ = '.';
        for (int i = 0; i < -x10 - 1; i++)
            *o++ = '0';
        for (int i = 0; i < nd; i++)
            *o++ = dig[i];
    }
    *o = '\0';
    return (int)(o - out);
}

/*
 * |v| = m 2^e scaled exactly to A / 2^s = |v| 10^k (A < 2^125), so that q = floor(|v| 10^k)
 * has L >= 17 digits; U is one ulp of v in the units of A. For normal doubles from about
 * 1e-5 to 1e20 (all a sample holds in practice); false elsewhere.
 */
typedef struct {
    bool neg, m_even, low_gap_half;
    int L, k, s;
    u128 A, q, rem, U;
} exact_double;

static bool exact_scale(double v, exact_double *x)
{
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    x->neg = bits >> 63;
    int be = (int)((bits >> 52) & 0x7ff);
    uint64_t frac = bits & ((UINT64_C(1) << 52) - 1);
    if (be == 0 || be == 0x7ff) /* zero, subnormal, inf, nan */
        return false;
    uint64_t m = frac | (UINT64_C(1) << 52);
    int e = be - 1075;
    int epos = e > 0 ? e : 0;
    x->s = e < 0 ? -e : 0;
    if (epos > 70 || x->s > 124)
        return false;
    /* floor(log10 |v|) >= floor((e + 52) log10 2) =: d, so k = 16 - d gives q >= 10^16 */
    int k = 16 - (int)floor((e + 52) * 0.30102999566398114);
    if (k < 0)
        k = 0;
    if (k > 38)
        return false;
    u128 scale = pow10_u128(k);
    if (__builtin_mul_overflow((u128)m << epos, scale, &x->A) || (x->A >> 125) != 0)
        return false;
    x->q = x->A >> x->s;
    x->rem = x->A - (x->q << x->s);
    if (x->q < pow10_u128(16))
        return false;
    x->L = 17;
    while (x->L < 38 && x->q >= pow10_u128(x->L))
        x->L++;
    x->k = k;
    x->U = scale << epos;
    x->m_even = (m & 1) == 0;
    x->low_gap_half = frac == 0 && be > 1;
    return true;
}

/* "%.<n>g" of x (n <= 17), rounded as printf does (to nearest, ties to even); *reads_back:
   whether that reads back as x, i.e. lies inside x's rounding interval (half an ulp each
   side, a quarter below a power of two; its ends included when m is even: strtod's ties
   to even). */
static int exact_format(const exact_double *x, int n, char *out, bool *reads_back)
{
    int t = x->L - n;
    u128 unit = pow10_u128(t), hi, lo;
    if ((x->q >> 64) == 0) { /* the usual case (L <= 19): a 64-bit division */
        hi = (uint64_t)x->q / (uint64_t)unit;
        lo = (uint64_t)x->q - (uint64_t)hi * (uint64_t)unit;
    } else {
        hi = x->q / unit;
        lo = x->q - hi * unit;
    }
    bool up;
    if (t == 0) { /* the tail is rem / 2^s against 1/2 */
        u128 twice = x->rem << 1, one = (u128)1 << x->s;
        up = x->s && (twice > one || (twice == one && (hi & 1)));
    } else {
        u128 half = unit / 2;
        up = lo > half || (lo == half && (x->rem > 0 || (hi & 1)));
    }
    u128 d = hi + (up ? 1 : 0);
    if (reads_back) {
        u128 cand = (d * unit) << x->s;
        bool below = cand < x->A;
        u128 diff = below ? x->A - cand : cand - x->A;
        u128 gap = below && x->low_gap_half ? diff << 2 : diff << 1;
        *reads_back = gap < x->U || (gap == x->U && x->m_even);
    }
    return format_g(out, x->neg, (uint64_t)d, n, x->L - 1 - x->k);
}
#endif

int td_format_g(double v, int digits, char *out, bool *reads_back)
{
    if (v == 0 && digits >= 1 && digits <= 17) {
        if (reads_back)
            *reads_back = true;
        strcpy(out, signbit(v) ? "-0" : "0");
        return signbit(v) ? 2 : 1;
    }
#ifdef __SIZEOF_INT128__
    exact_double x;
    if (digits >= 1 && digits <= 17 && exact_scale(v, &x))
        return exact_format(&x, digits, out, reads_back);
#endif
    int n = snprintf(out, TD_FORMAT_G_BYTES, "%.*g", digits, v);
    if (reads_back)
        *reads_back = strtod(out, NULL) == v;
    return n;
}

cJSON *td_sample_number(double v)
{
    if (!isfinite(v)) /* JSON has no NaN/inf; the engine never hands them out */
        return cJSON_CreateNull();
    char buf[TD_FORMAT_G_BYTES];
    bool ok = false;
#ifdef __SIZEOF_INT128__
    exact_double x; /* scaled once for the three tries */
    if (v != 0 && exact_scale(v, &x)) {
        for (int digits = 15; digits <= 17 && !ok; digits++)
            exact_format(&x, digits, buf, &ok);
        return cJSON_CreateRaw(buf);
    }
#endif
    for (int digits = 15; digits <= 17 && !ok; digits++)
        td_format_g(v, digits, buf, &ok);
    return cJSON_CreateRaw(buf);
}

void td_sample_add_number(cJSON *o, const char *name, double v)
{
    cJSON_AddItemToObject(o, name, td_sample_number(v));
}

/* The observables of a sample, in output order: the engine's td_observables, then the
   T1 count from the view. The ensemble's statistics walk the same table. */
static const struct {
    const char *name;
    ptrdiff_t offset; /* into td_observables; -1: t1_count, from the view */
} quantities[TD_SAMPLE_N_QUANTITIES] = {
    {"sxx", offsetof(td_observables, sxx)},
    {"sxy", offsetof(td_observables, sxy)},
    {"syy", offsetof(td_observables, syy)},
    {"sxx_aw", offsetof(td_observables, sxx_aw)},
    {"sxy_aw", offsetof(td_observables, sxy_aw)},
    {"syy_aw", offsetof(td_observables, syy_aw)},
    {"energy", offsetof(td_observables, energy)},
    {"shape_index", offsetof(td_observables, shape_index)},
    /* area_sum equals Lx*Ly in a valid tissue and min_area > 0: a live check of
       the tissue for anyone reading the stream, without a snapshot */
    {"area_sum", offsetof(td_observables, area_sum)},
    {"min_area", offsetof(td_observables, min_area)},
    {"t1_count", -1},
};

const char *td_sample_quantity_name(int q)
{
    return q >= 0 && q < TD_SAMPLE_N_QUANTITIES ? quantities[q].name : NULL;
}

double td_sample_quantity(const td_observables *obs, const td_view *v, int q)
{
    if (q == TD_SAMPLE_N_QUANTITIES - 1)
        return (double)v->t1_count;
    return *(const double *)((const char *)obs + quantities[q].offset);
}

void td_sample_quantity_put(td_observables *obs, int q, double x)
{
    if (q >= 0 && q < TD_SAMPLE_N_QUANTITIES - 1)
        *(double *)((char *)obs + quantities[q].offset) = x;
}

cJSON *td_sample_json(const td_sim *sim, const td_observables *obs,
                      const td_schedule_cursor *cur)
{
    td_view v;
    td_params p;
    td_sim_view(sim, &v);
    td_sim_get_params(sim, &p);
    cJSON *o = cJSON_CreateObject();
    if (!o)
        return NULL;
    /* Fixed key order so that the output of a run is byte-for-byte reproducible. */
    td_sample_add_number(o, "step", (double)v.step);
    td_sample_add_number(o, "time", v.time);
    td_sample_add_number(o, "strain", v.gamma);
    if (cur)
        td_sample_add_number(o, "stage", cur->stage);
    td_sample_add_number(o, "shear_rate", p.shear_rate);
    td_sample_add_number(o, "v", p.v);
    td_sample_add_number(o, "p0", p.p0);
    /* the observables if measured; t1_count (the last) always */
    for (int q = obs ? 0 : TD_SAMPLE_N_QUANTITIES - 1; q < TD_SAMPLE_N_QUANTITIES; q++)
        td_sample_add_number(o, quantities[q].name, td_sample_quantity(obs, &v, q));
    return o;
}
