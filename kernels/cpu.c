/* The CPU emulation of the GPU kernels: the same per-item stage functions (stages.h), compiled by
 * the host compiler with FMA contraction off, over an index range [first, first + count). Rust
 * splits the range across threads (rayon), playing the part of the CUDA grid. Arrays are passed
 * whole (indexed by the global item), so each range function matches its kernel line for line. */
#include <math.h>
#include "stages.h"

#define RSA_RANGE for (uint32_t item = first; item < first + count; ++item)

/* build.rs compiles this file once per precision: rsa_cpu_* (double) and rsa_cpu32_* (single,
 * RSA_SINGLE), so both live in one binary */
#ifdef RSA_SINGLE
#define RSA_CPU(name) rsa_cpu32_##name
#else
#define RSA_CPU(name) rsa_cpu_##name
#endif

/* ---- both pipelines ---- */

void RSA_CPU(initial_voxels)(const Params *p, uint32_t first, uint32_t count, Voxel *voxels)
{
    RSA_RANGE voxels[item] = rsa_initial_voxel(p, item);
}

/* ---- the thesis pipeline ---- */

void RSA_CPU(generate)(const Params *p, const Voxel *voxels, uint32_t voxel_count,
                      uint64_t iteration, uint32_t first, uint32_t count, Figure *candidates)
{
    RSA_RANGE rsa_generate_candidate(p, voxels, voxel_count, iteration, item, &candidates[item]);
}

void RSA_CPU(reject_against_existing)(const Params *p, const Figure *figures,
                                     const uint32_t *cell_counts, const uint32_t *cell_entries,
                                     const Figure *candidates, uint32_t first, uint32_t count,
                                     uint32_t *status)
{
    RSA_RANGE status[item] = rsa_reject_candidate(p, figures, cell_counts, cell_entries, &candidates[item]);
}

void RSA_CPU(split_voxels)(const Params *p, const Voxel *voxels, uint32_t split_begin,
                          uint32_t split_end, uint32_t first, uint32_t count, Voxel *split)
{
    RSA_RANGE rsa_split_voxel(p, voxels, item, split_begin, split_end, split);
}

void RSA_CPU(reject_voxels)(const Params *p, const Voxel *voxels, const Figure *figures,
                           const uint32_t *cell_counts, const uint32_t *cell_entries,
                           uint32_t first, uint32_t count, uint8_t *rejected)
{
    /* the GPU's choice of kernel (stages.cu), which gives the same verdicts either way */
    int cover = p->cover_depth != 0;
    RSA_RANGE rsa_reject_voxel(p, voxels, item, figures, cell_counts, cell_entries, cover, rejected);
}

/* ---- the device pipeline ---- */

void RSA_CPU(count_buckets)(const Params *p, const Figure *candidates, const uint32_t *status,
                           uint32_t bucket_bits, uint32_t first, uint32_t count,
                           uint32_t *bucket_counts)
{
    RSA_RANGE if (status[item] == RSA_CANDIDATE_UNDECIDED)
        RSA_ATOMIC_ADD(&bucket_counts[rsa_candidate_bucket(p, &candidates[item], bucket_bits)], 1u);
}

void RSA_CPU(fill_buckets)(const Params *p, const Figure *candidates, const uint32_t *status,
                          uint32_t bucket_bits, const uint32_t *bucket_start,
                          uint32_t first, uint32_t count, uint32_t *bucket_fill,
                          uint32_t *bucket_entries)
{
    RSA_RANGE if (status[item] == RSA_CANDIDATE_UNDECIDED) {
        uint32_t bucket = rsa_candidate_bucket(p, &candidates[item], bucket_bits);
        bucket_entries[bucket_start[bucket] + RSA_ATOMIC_ADD(&bucket_fill[bucket], 1u)] = item;
    }
}

/* returns how many of the range stay undecided */
uint32_t RSA_CPU(resolve_candidates)(const Params *p, const Figure *candidates, uint32_t *status,
                                    const uint32_t *bucket_start, const uint32_t *bucket_entries,
                                    uint32_t bucket_bits, uint32_t first, uint32_t count)
{
    uint32_t undecided = 0;
    RSA_RANGE undecided += rsa_resolve_candidate(p, candidates, status, bucket_start,
                                                 bucket_entries, bucket_bits, item);
    return undecided;
}

void RSA_CPU(place_candidates)(const Params *p, const Figure *candidates, const uint32_t *status,
                              const uint32_t *rank, const uint32_t *bucket_start,
                              const uint32_t *bucket_entries, uint32_t bucket_bits,
                              uint32_t figure_count, uint32_t first, uint32_t count,
                              Figure *figures, uint32_t *attempts, const uint32_t *cell_counts,
                              uint32_t *cell_entries, uint32_t *error)
{
    RSA_RANGE rsa_place_candidate(p, candidates, status, rank, bucket_start, bucket_entries,
                                  bucket_bits, figure_count, item, figures, attempts, cell_counts,
                                  cell_entries, error);
}

void RSA_CPU(count_placed)(const Params *p, const Figure *candidates, const uint32_t *status,
                          uint32_t first, uint32_t count, uint32_t *cell_counts)
{
    RSA_RANGE rsa_count_placed(p, candidates, status, item, cell_counts);
}

void RSA_CPU(split_and_reject_voxels)(const Params *p, const Voxel *voxels, uint32_t split_begin,
                                     uint32_t split_end, const Figure *figures,
                                     const uint32_t *cell_counts, const uint32_t *cell_entries,
                                     uint32_t first, uint32_t count, uint8_t *keep, uint32_t *kept)
{
    RSA_RANGE rsa_keep_voxel(p, voxels, item, split_begin, split_end, figures, cell_counts,
                             cell_entries, p->cover_depth != 0, keep, kept);
}

void RSA_CPU(write_kept_voxels)(const Params *p, const Voxel *voxels, uint32_t split_begin,
                               uint32_t split_end, const uint8_t *keep, const uint32_t *offsets,
                               uint32_t first, uint32_t count, Voxel *out)
{
    RSA_RANGE rsa_write_voxels(p, voxels, item, split_begin, split_end, keep[item], offsets[item], out);
}

/* ---- single items, for host stage C, the grid, pictures and tests ---- */

int RSA_CPU(figures_overlap)(const Params *p, const Figure *a, const Figure *b)
{
    return rsa_figures_overlap(p, a, b);
}

int RSA_CPU(overlaps_placed)(const Params *p, const Figure *figures, const uint32_t *cell_counts,
                             const uint32_t *cell_entries, const Figure *candidate,
                             uint32_t first_figure)
{
    return rsa_overlaps_placed(p, figures, cell_counts, cell_entries, candidate, first_figure);
}

uint32_t RSA_CPU(figure_cell)(const Params *p, const Figure *f) { return rsa_figure_cell(p, f); }

/* Is the voxel (of the fine size) blocked by this one figure? (the E test without the grid) */
int RSA_CPU(voxel_blocked_by)(const Params *p, const Voxel *voxel, const Figure *figure)
{
    DiskRange ranges[RSA_MAX_DISKS];
    uint32_t usable[RSA_MAX_DISKS];
    VoxelBox box = rsa_voxel_box(p, voxel, 0);
    box.side = p->voxel_side;
    box.angle_width = p->voxel_angle;
    for (uint32_t i = 0; i < p->disk_count; ++i) ranges[i] = rsa_disk_range(p, &box, i);
    uint32_t usable_count = rsa_usable_disks(p, ranges, usable);
    real fx, fy;
    return rsa_figure_near_voxel(p, &box, figure, &fx, &fy) &&
           rsa_voxel_blocked_at(p, ranges, usable, usable_count, fx, fy, figure);
}

/* Does the certificate of stage E's union test remove the voxel (of the fine size)? */
int RSA_CPU(voxel_union_blocked)(const Params *p, const Voxel *voxel, const Figure *figures,
                                 const uint32_t *cell_counts, const uint32_t *cell_entries)
{
    VoxelBox box = rsa_voxel_box(p, voxel, 0);
    box.side = p->voxel_side;
    box.angle_width = p->voxel_angle;
    return rsa_voxel_union_blocked(p, &box, figures, cell_counts, cell_entries);
}

void RSA_CPU(sincos)(real angle, real *sine, real *cosine) { rsa_sincos(angle, sine, cosine); }

/* Philox4x32-10 of one counter block, for the known-answer test. */
void RSA_CPU(philox)(const uint32_t counter[4], const uint32_t key[2], uint32_t out[4])
{
    PhiloxBlock block;
    for (int i = 0; i < 4; ++i) block.v[i] = counter[i];
    block = rsa_philox4x32_10(block, key[0], key[1]);
    for (int i = 0; i < 4; ++i) out[i] = block.v[i];
}
