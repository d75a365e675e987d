/* The CPU emulation of the GPU kernels: the same per-item stage functions (stages.h), compiled by
 * the host compiler with FMA contraction off, over an index range [begin, end). Rust splits the
 * range across threads (rayon), playing the part of the CUDA grid. */
#include <math.h>
#include "stages.h"

/* Each range function works on one chunk: `count` items starting at global item `first`, with the
 * output pointers already at the chunk's start. */
void rsa_cpu_generate(const Params *p, const Voxel *voxels, uint32_t voxel_count,
                      uint64_t iteration, uint32_t first, uint32_t count, Figure *candidates)
{
    for (uint32_t k = 0; k < count; ++k)
        rsa_generate_candidate(p, voxels, voxel_count, iteration, first + k, &candidates[k]);
}

void rsa_cpu_reject_against_existing(const Params *p, const Figure *figures,
                                     const uint32_t *cell_counts, const uint32_t *cell_entries,
                                     uint32_t count, Figure *candidates)
{
    for (uint32_t k = 0; k < count; ++k)
        rsa_reject_candidate(p, figures, cell_counts, cell_entries, &candidates[k]);
}

/* `voxels` and `split` point at the chunk's first parent and its first child (8 per parent). */
void rsa_cpu_split_voxels(const Params *p, const Voxel *voxels, uint32_t count, Voxel *split)
{
    for (uint32_t k = 0; k < count; ++k) rsa_split_voxel(p, voxels, k, split);
}

void rsa_cpu_reject_voxels(const Params *p, const Voxel *voxels, const Figure *figures,
                           const uint32_t *cell_counts, const uint32_t *cell_entries,
                           uint32_t count, uint8_t *rejected)
{
    for (uint32_t k = 0; k < count; ++k)
        rejected[k] = rsa_voxel_rejected(p, &voxels[k], figures, cell_counts, cell_entries);
}

/* Single-item entry points for the host stage C and for tests. */
int rsa_cpu_figures_overlap(const Params *p, const Figure *a, const Figure *b)
{
    return rsa_figures_overlap(p, a, b);
}

/* Is the voxel blocked by this one figure? (the E test without the neighbour grid) */
int rsa_cpu_voxel_blocked_by(const Params *p, const Voxel *voxel, const Figure *figure)
{
    DiskRange ranges[RSA_MAX_DISKS];
    uint32_t usable[RSA_MAX_DISKS];
    for (uint32_t i = 0; i < p->disk_count; ++i) ranges[i] = rsa_disk_range(p, voxel, i);
    uint32_t usable_count = rsa_usable_disks(p, ranges, usable);
    real fx, fy;
    return rsa_figure_near_voxel(p, voxel, figure, &fx, &fy) &&
           rsa_voxel_blocked_at(p, ranges, usable, usable_count, fx, fy, figure->angle);
}

void rsa_cpu_sincos(real angle, real *sine, real *cosine) { rsa_sincos(angle, sine, cosine); }

/* Philox4x32-10 of one counter block, for the known-answer test. */
void rsa_cpu_philox(const uint32_t counter[4], const uint32_t key[2], uint32_t out[4])
{
    PhiloxBlock block;
    for (int i = 0; i < 4; ++i) block.v[i] = counter[i];
    block = rsa_philox4x32_10(block, key[0], key[1]);
    for (int i = 0; i < 4; ++i) out[i] = block.v[i];
}
