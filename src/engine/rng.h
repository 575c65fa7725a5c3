/*
 * The engine's random generator: xoshiro256** (Blackman & Vigna, 2018), a
 * 256-bit-state generator with excellent statistical quality (passes BigCrush
 * and PractRand) and a period of 2^256 - 1. Seeded by expanding a 64-bit seed
 * with splitmix64, as its authors recommend. Normal deviates use the Marsaglia
 * polar method, which yields two per acceptance; the spare is part of the state
 * so a checkpoint restores the stream exactly.
 */
#ifndef TD_RNG_H
#define TD_RNG_H

#include <stdint.h>

typedef struct {
    uint64_t s[4];
    int has_spare;
    double spare;
} td_rng;

void td_rng_seed(td_rng *r, uint64_t seed);
/* Generator number j of a family keyed by key: its state is splitmix64
   outputs 4j+1 .. 4j+4 from key, so two members never share a state word
   (the engine's noise blocks; td_rng_seed(r, s) is member 0 of key s). */
void td_rng_seed_stream(td_rng *r, uint64_t key, uint64_t j);
uint64_t td_rng_next(td_rng *r);
/* Uniform in [0, 1) with 53 random bits. */
double td_rng_uniform(td_rng *r);
/* Uniform integer in [0, n), unbiased (Lemire's method). */
uint64_t td_rng_below(td_rng *r, uint64_t n);
/* Standard normal deviate (polar method; kept for callers without tables). */
double td_rng_normal(td_rng *r);

/*
 * Ziggurat tables (Marsaglia & Tsang 2000, 256 layers) for fast normal
 * deviates: most draws cost one 64-bit number, a table look-up and a compare.
 * The layer index and the value take separate bits of the draw (Doornik's
 * fix for the original's correlation). Computed once per simulation; they
 * are constants, not state, so checkpoints need not hold them.
 */
typedef struct {
    uint32_t k[256];
    double w[256], f[256];
} td_ziggurat;

void td_ziggurat_init(td_ziggurat *z);
double td_rng_normal_zig(td_rng *r, const td_ziggurat *z);
/* The rare rest of a draw (tail and wedges) after a first 64-bit number u
   that fell outside its layer's rectangle. */
double td_rng_normal_zig_slow(td_rng *r, const td_ziggurat *z, uint64_t u);

/* xoshiro256** inline, for loops that draw many numbers. */
static inline uint64_t td_rng_next_inline(td_rng *r)
{
    uint64_t *s = r->s;
    const uint64_t x = s[1] * 5;
    const uint64_t result = ((x << 7) | (x >> 57)) * 9;
    const uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = (s[3] << 45) | (s[3] >> 19);
    return result;
}

/* td_rng_normal_zig's common case inline (the same numbers): one draw, a
   table look-up and a compare. */
static inline double td_rng_normal_zig_inline(td_rng *r, const td_ziggurat *z)
{
    uint64_t u = td_rng_next_inline(r);
    int iz = (int)(u & 255);
    int32_t hz = (int32_t)(uint32_t)(u >> 32);
    uint32_t ahz = hz < 0 ? (uint32_t)(-(int64_t)hz) : (uint32_t)hz;
    if (ahz < z->k[iz])
        return hz * z->w[iz];
    return td_rng_normal_zig_slow(r, z, u);
}

#endif
