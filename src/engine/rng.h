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
uint64_t td_rng_next(td_rng *r);
/* Uniform in [0, 1) with 53 random bits. */
double td_rng_uniform(td_rng *r);
/* Uniform integer in [0, n), unbiased (Lemire's method). */
uint64_t td_rng_below(td_rng *r, uint64_t n);
/* Standard normal deviate. */
double td_rng_normal(td_rng *r);

#endif
