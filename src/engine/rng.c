#include "rng.h"

#include <math.h>

static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

void td_rng_seed(td_rng *r, uint64_t seed)
{
    uint64_t x = seed;
    for (int i = 0; i < 4; i++)
        r->s[i] = splitmix64(&x);
    r->has_spare = 0;
    r->spare = 0.0;
}

void td_rng_seed_stream(td_rng *r, uint64_t key, uint64_t j)
{
    td_rng_seed(r, key + 4 * j * 0x9e3779b97f4a7c15ULL);
}

uint64_t td_rng_next(td_rng *r)
{
    return td_rng_next_inline(r);
}

double td_rng_uniform(td_rng *r)
{
    return (double)(td_rng_next(r) >> 11) * 0x1.0p-53;
}

uint64_t td_rng_below(td_rng *r, uint64_t n)
{
    /* Lemire's multiply-shift with rejection of the biased low range. */
    uint64_t x = td_rng_next(r);
    __uint128_t m = (__uint128_t)x * n;
    uint64_t low = (uint64_t)m;
    if (low < n) {
        uint64_t threshold = -n % n;
        while (low < threshold) {
            x = td_rng_next(r);
            m = (__uint128_t)x * n;
            low = (uint64_t)m;
        }
    }
    return (uint64_t)(m >> 64);
}

double td_rng_normal(td_rng *r)
{
    if (r->has_spare) {
        r->has_spare = 0;
        return r->spare;
    }
    double u, v, q;
    do {
        u = 2.0 * td_rng_uniform(r) - 1.0;
        v = 2.0 * td_rng_uniform(r) - 1.0;
        q = u * u + v * v;
    } while (q >= 1.0 || q == 0.0);
    double f = sqrt(-2.0 * log(q) / q);
    r->spare = v * f;
    r->has_spare = 1;
    return u * f;
}

/* Right edge of the base layer and the common area of the 256 layers. */
static const double ZIG_R = 3.6541528853610088;
static const double ZIG_V = 4.92867323399e-3;

void td_ziggurat_init(td_ziggurat *z)
{
    const double m = 2147483648.0; /* 2^31: values are signed 32-bit draws */
    double dn = ZIG_R, tn = dn;
    double q = ZIG_V / exp(-0.5 * dn * dn);
    z->k[0] = (uint32_t)((dn / q) * m);
    z->k[1] = 0;
    z->w[0] = q / m;
    z->w[255] = dn / m;
    z->f[0] = 1.0;
    z->f[255] = exp(-0.5 * dn * dn);
    for (int i = 254; i >= 1; i--) {
        dn = sqrt(-2.0 * log(ZIG_V / dn + exp(-0.5 * dn * dn)));
        z->k[i + 1] = (uint32_t)((dn / tn) * m);
        tn = dn;
        z->f[i] = exp(-0.5 * dn * dn);
        z->w[i] = dn / m;
    }
}

/* Uniform in (0, 1]: never zero, for logarithms. */
static double uniform_open0(td_rng *r)
{
    return ((double)(td_rng_next(r) >> 11) + 1.0) * 0x1.0p-53;
}

double td_rng_normal_zig(td_rng *r, const td_ziggurat *z)
{
    return td_rng_normal_zig_slow(r, z, td_rng_next(r));
}

double td_rng_normal_zig_slow(td_rng *r, const td_ziggurat *z, uint64_t u)
{
    for (;; u = td_rng_next(r)) {
        int iz = (int)(u & 255);
        int32_t hz = (int32_t)(uint32_t)(u >> 32);
        double x = hz * z->w[iz];
        uint32_t ahz = hz < 0 ? (uint32_t)(-(int64_t)hz) : (uint32_t)hz;
        if (ahz < z->k[iz])
            return x;
        if (iz == 0) { /* the tail beyond ZIG_R */
            double xx, yy;
            do {
                xx = -log(uniform_open0(r)) / ZIG_R;
                yy = -log(uniform_open0(r));
            } while (yy + yy < xx * xx);
            return hz > 0 ? ZIG_R + xx : -(ZIG_R + xx);
        }
        /* the wedge between this layer's rectangle and the curve */
        if (z->f[iz] + td_rng_uniform(r) * (z->f[iz - 1] - z->f[iz]) < exp(-0.5 * x * x))
            return x;
    }
}
