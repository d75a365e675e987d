/* Philox4x32-10 (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC'11): a
 * counter-based generator. Keyed by the run's seed and counted by (item, iteration, block), so
 * every candidate's random numbers depend only on where it sits in the run, never on thread
 * scheduling: the GPU and the CPU emulation draw bit-identical streams. */
#ifndef POLYRSA_PHILOX_H
#define POLYRSA_PHILOX_H

#include "rsa.h"

typedef struct PhiloxBlock {
    uint32_t v[4];
} PhiloxBlock;

#define RSA_PHILOX_M0 0xD2511F53u
#define RSA_PHILOX_M1 0xCD9E8D57u
#define RSA_PHILOX_W0 0x9E3779B9u
#define RSA_PHILOX_W1 0xBB67AE85u

RSA_HOSTDEVICE PhiloxBlock rsa_philox4x32_10(PhiloxBlock counter, uint32_t key0, uint32_t key1)
{
    for (int round = 0; round < 10; ++round) {
        uint64_t p0 = (uint64_t)RSA_PHILOX_M0 * counter.v[0];
        uint64_t p1 = (uint64_t)RSA_PHILOX_M1 * counter.v[2];
        PhiloxBlock next;
        next.v[0] = (uint32_t)(p1 >> 32) ^ counter.v[1] ^ key0;
        next.v[1] = (uint32_t)p1;
        next.v[2] = (uint32_t)(p0 >> 32) ^ counter.v[3] ^ key1;
        next.v[3] = (uint32_t)p0;
        counter = next;
        key0 += RSA_PHILOX_W0;
        key1 += RSA_PHILOX_W1;
    }
    return counter;
}

/* The `block`-th group of four 32-bit words for `item` of `iteration`. */
RSA_HOSTDEVICE PhiloxBlock rsa_random_block(uint64_t seed, uint64_t iteration, uint32_t item,
                                            uint32_t block)
{
    PhiloxBlock counter;
    counter.v[0] = item;
    counter.v[1] = (uint32_t)iteration;
    counter.v[2] = (uint32_t)(iteration >> 32);
    counter.v[3] = block;
    return rsa_philox4x32_10(counter, (uint32_t)seed, (uint32_t)(seed >> 32));
}

/* A uniform in [0, 1) in the build's precision, exact in binary: from two words, 27 + 26 = 53
 * random bits (double), or 24 bits of the first (float). */
RSA_HOSTDEVICE real rsa_uniform(uint32_t high, uint32_t low)
{
#if RSA_CELL_RELATIVE
    (void)low;
    return (real)(high >> 8) * RSA_R(1.0 / 16777216.0);
#else
    return ((real)(high >> 5) * 67108864.0 + (real)(low >> 6)) * (1.0 / 9007199254740992.0);
#endif
}

#if RSA_CELL_RELATIVE
/* The single build's positions lie on a lattice: fractions k 2^-24 of a cell (and of the angle
 * range). A voxel of side 2^-m holds 2^(24-m) lattice points per axis, and this draws one of
 * them from a word: floor(r 2^-m) 2^-24 for r = the word's top 24 bits, every step exact. So a
 * voxel of the finest side, 2^-24, holds exactly one position, its corner, which stage E then
 * decides exactly (rsa_voxel_rejected). */
RSA_HOSTDEVICE real rsa_lattice_offset(uint32_t word, real side)
{
    return floorf((real)(word >> 8) * side) * RSA_LATTICE;
}
#endif

/* A uniform integer in [0, n) from two words. The double build scales its uniform (as it always
 * has); the single build multiplies in integers (the high half of 64 x 64 bits), since 24 bits
 * of a float cannot tell apart more than 2^24 voxels. */
RSA_HOSTDEVICE uint64_t rsa_uniform_below(uint32_t high, uint32_t low, uint64_t n)
{
#if RSA_CELL_RELATIVE
    uint64_t r = ((uint64_t)high << 32) | low;
#if defined(__CUDACC__) || defined(__CUDACC_RTC__)
    return __umul64hi(r, n);
#else
    return (uint64_t)(((unsigned __int128)r * n) >> 64);
#endif
#else
    uint64_t drawn = (uint64_t)(rsa_uniform(high, low) * (real)n);
    return drawn < n ? drawn : n - 1;
#endif
}

#endif
