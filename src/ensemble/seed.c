/* Replica seeds: the documented rule of docs/SCENE.md ("Ensembles"). */
#include "tissued/ensemble.h"

uint64_t td_ens_replica_seed(uint64_t seed, int r)
{
    if (r == 0)
        return seed; /* a 1-replica ensemble is the single run */
    /* splitmix64 (Steele, Lea, Flood 2014) at state seed + r * golden gamma: consecutive r
       give unrelated seeds, and seeds s and s + 1 give unrelated families */
    uint64_t z = seed + (uint64_t)r * 0x9E3779B97F4A7C15ull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return z >> 11; /* [0, 2^53): a JSON integer, as tissue.seed must be */
}
