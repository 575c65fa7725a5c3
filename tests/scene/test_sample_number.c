/*
 * td_sample_number prints exactly what it always printed: "%.15g" if that reads back as
 * the same double, else "%.16g" if it does, else "%.17g" (the rule every sample line and
 * stress message was written with). The reference below is that rule written with
 * snprintf and strtod, as the server had it; the printer under test finds the same bytes
 * faster, with td_format_g (printf's "%.<n>g" for any n, also the server's JSON printer's).
 * Compared over deterministic pseudo-random doubles of every kind and the edge
 * cases: zeros, subnormals, powers of ten and two and their neighbours, exact decimal
 * ties at the 15th to 17th digit, values that need all 17 digits, huge and tiny.
 */
#include "tissued/scene.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void reference(double v, char *buf, size_t size)
{
    for (int digits = 15; digits <= 17; digits++) {
        snprintf(buf, size, "%.*g", digits, v);
        if (strtod(buf, NULL) == v)
            break;
    }
}

static uint64_t rng_state = 0x9e3779b97f4a7c15u;

static uint64_t next_u64(void) /* splitmix64 */
{
    uint64_t z = (rng_state += 0x9e3779b97f4a7c15u);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9u;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebu;
    return z ^ (z >> 31);
}

static long n_checked, n_failed, n_by_digits[18];

static void check(double v)
{
    if (!isfinite(v))
        return;
    char want[40];
    reference(v, want, sizeof want);
    cJSON *got = td_sample_number(v);
    n_checked++;
    if (!got || !cJSON_IsRaw(got) || strcmp(got->valuestring, want) != 0) {
        if (n_failed++ < 20)
            fprintf(stderr, "FAIL %a: got %s, want %s\n", v, got && got->valuestring ? got->valuestring : "(null)",
                    want);
    } else {
        /* significant digits of the reference, to show every length was exercised */
        int d = 0;
        bool lead = true;
        for (const char *c = want; *c && *c != 'e'; c++)
            if (*c >= '0' && *c <= '9' && !(lead && *c == '0')) {
                d++;
                lead = false;
            }
        if (d <= 17)
            n_by_digits[d]++;
    }
    cJSON_Delete(got);
}

/* td_format_g, which the server's JSON printer also uses, is printf's "%.<n>g" for every n,
   and says whether that reads back */
static void check_format_g(double v)
{
    for (int n = 1; n <= 17; n++) {
        char want[40], got[TD_FORMAT_G_BYTES];
        snprintf(want, sizeof want, "%.*g", n, v);
        bool back = false;
        int len = td_format_g(v, n, got, &back);
        if (strcmp(want, got) != 0 || len != (int)strlen(want) || back != (strtod(want, NULL) == v)) {
            if (n_failed++ < 20)
                fprintf(stderr, "FAIL td_format_g(%a, %d): got %s (reads back %d), want %s\n", v, n, got, back,
                        want);
        }
    }
}

static void check_both_signs(double v)
{
    check(v);
    check(-v);
}

static void check_neighbours(double v, int n)
{
    double up = v, down = v;
    check_both_signs(v);
    for (int i = 0; i < n; i++) {
        up = nextafter(up, INFINITY);
        down = nextafter(down, 0);
        check_both_signs(up);
        check_both_signs(down);
    }
}

int main(void)
{
    /* zeros, extremes, subnormals */
    check(0.0);
    check(-0.0);
    check_neighbours(DBL_MIN, 3);
    check_neighbours(DBL_MAX, 3);
    check_neighbours(DBL_TRUE_MIN, 3);
    check_neighbours(DBL_EPSILON, 3);
    for (int i = 0; i < 2000; i++) { /* random subnormals */
        uint64_t b = next_u64() & ((UINT64_C(1) << 52) - 1);
        double v;
        memcpy(&v, &b, sizeof v);
        check_both_signs(v);
    }
    /* powers of ten and two, and their neighbours (a power of two has half the gap below) */
    for (int e = -320; e <= 308; e++)
        check_neighbours(pow(10, e), 2);
    for (int e = -1074; e <= 1023; e++)
        check_neighbours(ldexp(1, e), 2);
    /* values that need 17 digits, and familiar ones */
    const double known[] = {0.1, 0.2, 0.3, 0.1 + 0.2, 1.0 / 3, 2.0 / 3, 3.141592653589793, 2.718281828459045, 0.0016681021210511197,
                            5e-324, 1e23, 9007199254740993.0, 9007199254740992.0, 123456789012345678.0,
                            4.35, 0.000123, 1e-5, 1e-4, 0.5, 1.5, 2.5, 1e15, 1e16, 1e17, 3.8, 3.81, 1e-6};
    for (size_t i = 0; i < sizeof known / sizeof known[0]; i++)
        check_neighbours(known[i], 8);
    /* exact decimal ties at the 15th, 16th and 17th significant digit: n + 1/2, n + 1/4, ... */
    for (int i = 0; i < 20000; i++) {
        double base[] = {1e14, 1e15, 1e16 / 8, 4e15, 1e13};
        for (int j = 0; j < 5; j++) {
            double n = base[j] + (double)(next_u64() % 1000000);
            check_both_signs(n + 0.5);
            check_both_signs(n + 0.25);
            check_both_signs(n + 0.75);
            check_both_signs(n + 0.125);
            check_both_signs(ldexp(n + 0.5, -(int)(next_u64() % 60)));
        }
    }
    /* short decimals: what parameters look like */
    for (int j = 0; j <= 12; j++)
        for (int i = 0; i < 3000; i++)
            check_both_signs((double)(next_u64() % 10000000) / pow(10, j));
    /* integers (step, t1_count) */
    for (int i = 0; i < 20000; i++) {
        check((double)(next_u64() % 1000000000));
        check((double)(next_u64() >> (next_u64() % 64)));
    }
    /* what a sample holds: random mantissas, log-uniform magnitudes from 1e-8 to 1e24 */
    for (int i = 0; i < 300000; i++) {
        double mant = 1.0 + (double)(next_u64() >> 11) * 0x1p-53;
        int e = (int)(next_u64() % 108) - 27;
        check_both_signs(ldexp(mant, e));
    }
    /* every precision, for a sample of the kinds above */
    for (int i = 0; i < 30000; i++) {
        double mant = 1.0 + (double)(next_u64() >> 11) * 0x1p-53;
        check_format_g(ldexp(mant, (int)(next_u64() % 108) - 27));
        check_format_g(-(double)(next_u64() % 100000) / pow(10, (int)(next_u64() % 8)));
        check_format_g(ldexp(1, (int)(next_u64() % 200) - 100));
        check_format_g((double)(next_u64() % 1000000) + 0.5);
    }
    check_format_g(0.0);
    check_format_g(-0.0);
    check_format_g(DBL_MIN / 3);
    check_format_g(1e300);
    /* any bit pattern at all */
    for (int i = 0; i < 200000; i++) {
        uint64_t b = next_u64();
        double v;
        memcpy(&v, &b, sizeof v);
        check(v);
    }
    printf("checked %ld doubles; reference digits 1-14: %ld, 15: %ld, 16: %ld, 17: %ld; %ld differ\n", n_checked,
           n_checked - n_failed - n_by_digits[15] - n_by_digits[16] - n_by_digits[17], n_by_digits[15],
           n_by_digits[16], n_by_digits[17], n_failed);
    if (n_by_digits[15] == 0 || n_by_digits[16] == 0 || n_by_digits[17] == 0) {
        fprintf(stderr, "FAIL: not every digit count was exercised\n");
        return 1;
    }
    return n_failed ? 1 : 0;
}
