/* The GPU side of both pipelines: one __global__ kernel per parallel stage, each a thin wrapper
 * over the per-item function in stages.h, plus the scan that the device pipeline's compactions
 * use. Launched in RSA_BLOCK_SIZE-thread blocks. The host loads this file with its headers
 * spliced in (NVRTC takes a single source string). */
#include "stages.h"

#define RSA_ITEM (blockIdx.x * blockDim.x + threadIdx.x)

/* Every kernel is launched in RSA_BLOCK_SIZE-thread blocks: the bound keeps each thread within
 * the registers one such block may have (65536 / 512 = 128), spilling if it must, where an
 * unbounded kernel fails to launch ("too many resources requested"). ptxas then holds stages B
 * and E to 64 registers (sm_90: rsa_reject_voxels spills 36 bytes), two blocks per SM;
 * __launch_bounds__(512, 1) gives them 86-111 registers without spills, one block per SM, and
 * measured slower on an H100 (1000^2 cells 0.242 s against 0.197 s, 3162^2 2.57 s against
 * 2.17 s: results/h100-device-pipeline/2026-12-13-h100-bounds). */
#define RSA_KERNEL extern "C" __global__ void __launch_bounds__(RSA_BLOCK_SIZE)

/* ---- the thesis pipeline: A, B, D, E (C and E-squash run on the host) ---- */

RSA_KERNEL rsa_generate(Params p, const Voxel *voxels, uint32_t voxel_count,
                        uint64_t iteration, uint32_t count, Figure *candidates)
{
    uint32_t item = RSA_ITEM;
    if (item < count) rsa_generate_candidate(&p, voxels, voxel_count, iteration, item, &candidates[item]);
}

RSA_KERNEL rsa_reject_against_existing(Params p, const Figure *figures,
                                       const uint32_t *cell_counts,
                                       const uint32_t *cell_entries,
                                       uint32_t count, const Figure *candidates,
                                       uint32_t *status)
{
    uint32_t item = RSA_ITEM;
    if (item < count)
        status[item] = rsa_reject_candidate(&p, figures, cell_counts, cell_entries, &candidates[item]);
}

RSA_KERNEL rsa_split_voxels(Params p, const Voxel *voxels, uint32_t voxel_count,
                            uint32_t split_begin, uint32_t split_end, Voxel *split)
{
    uint32_t index = RSA_ITEM;
    if (index < voxel_count) rsa_split_voxel(&p, voxels, index, split_begin, split_end, split);
}

/* E twice: the single-figure test, and the union test for p.cover_depth > 0 (rsa_voxel_gone) */
RSA_KERNEL rsa_reject_voxels(Params p, const Voxel *voxels, uint32_t voxel_count,
                             const Figure *figures, const uint32_t *cell_counts,
                             const uint32_t *cell_entries, uint8_t *rejected)
{
    uint32_t index = RSA_ITEM;
    if (index < voxel_count)
        rsa_reject_voxel(&p, voxels, index, figures, cell_counts, cell_entries, 0, rejected);
}

RSA_KERNEL rsa_reject_voxels_covered(Params p, const Voxel *voxels, uint32_t voxel_count,
                                     const Figure *figures, const uint32_t *cell_counts,
                                     const uint32_t *cell_entries, uint8_t *rejected)
{
    uint32_t index = RSA_ITEM;
    if (index < voxel_count)
        rsa_reject_voxel(&p, voxels, index, figures, cell_counts, cell_entries, 1, rejected);
}

/* ---- the device pipeline: stage C, grid insertion and the fused D + E with compaction ---- */

/* bucket_counts (zeroed) gets the number of survivors of B per bucket */
RSA_KERNEL rsa_count_buckets(Params p, const Figure *candidates,
                             const uint32_t *status, uint32_t count,
                             uint32_t bucket_bits, uint32_t *bucket_counts)
{
    uint32_t item = RSA_ITEM;
    if (item < count && status[item] == RSA_CANDIDATE_UNDECIDED)
        RSA_ATOMIC_ADD(&bucket_counts[rsa_candidate_bucket(&p, &candidates[item], bucket_bits)], 1u);
}

/* survivors into their bucket's range of bucket_entries (order inside a bucket is immaterial) */
RSA_KERNEL rsa_fill_buckets(Params p, const Figure *candidates,
                            const uint32_t *status, uint32_t count,
                            uint32_t bucket_bits, const uint32_t *bucket_start,
                            uint32_t *bucket_fill, uint32_t *bucket_entries)
{
    uint32_t item = RSA_ITEM;
    if (item < count && status[item] == RSA_CANDIDATE_UNDECIDED) {
        uint32_t bucket = rsa_candidate_bucket(&p, &candidates[item], bucket_bits);
        bucket_entries[bucket_start[bucket] + RSA_ATOMIC_ADD(&bucket_fill[bucket], 1u)] = item;
    }
}

RSA_KERNEL rsa_resolve_candidates(Params p, const Figure *candidates,
                                  uint32_t *status, uint32_t count,
                                  const uint32_t *bucket_start,
                                  const uint32_t *bucket_entries,
                                  uint32_t bucket_bits, uint32_t *undecided)
{
    uint32_t item = RSA_ITEM;
    if (item < count &&
        rsa_resolve_candidate(&p, candidates, status, bucket_start, bucket_entries, bucket_bits, item))
        RSA_ATOMIC_ADD(undecided, 1u);
}

/* 1 per accepted candidate, and a 0 after the last, for the scan that ranks them */
RSA_KERNEL rsa_accepted_flags(const uint32_t *status, uint32_t count, uint32_t *flags)
{
    uint32_t item = RSA_ITEM;
    if (item < count) flags[item] = status[item] == RSA_CANDIDATE_ACCEPTED;
    else if (item == count) flags[item] = 0;
}

RSA_KERNEL rsa_place_candidates(Params p, const Figure *candidates,
                                const uint32_t *status, uint32_t count,
                                const uint32_t *rank, const uint32_t *bucket_start,
                                const uint32_t *bucket_entries, uint32_t bucket_bits,
                                uint32_t figure_count, Figure *figures,
                                uint32_t *attempts, const uint32_t *cell_counts,
                                uint32_t *cell_entries, uint32_t *error)
{
    uint32_t item = RSA_ITEM;
    if (item < count)
        rsa_place_candidate(&p, candidates, status, rank, bucket_start, bucket_entries, bucket_bits,
                            figure_count, item, figures, attempts, cell_counts, cell_entries, error);
}

RSA_KERNEL rsa_count_placed_figures(Params p, const Figure *candidates,
                                    const uint32_t *status, uint32_t count,
                                    uint32_t *cell_counts)
{
    uint32_t item = RSA_ITEM;
    if (item < count) rsa_count_placed(&p, candidates, status, item, cell_counts);
}

/* keep masks and survivor counts, and the 0 after the last count that the scan needs, over
 * voxel_count + 1 items */
static __device__ void keep_voxels(const Params &p, const Voxel *voxels, uint32_t voxel_count,
                                   uint32_t split_begin, uint32_t split_end,
                                   const Figure *figures, const uint32_t *cell_counts,
                                   const uint32_t *cell_entries, int cover, uint8_t *keep,
                                   uint32_t *kept)
{
    uint32_t index = RSA_ITEM;
    if (index < voxel_count)
        rsa_keep_voxel(&p, voxels, index, split_begin, split_end, figures, cell_counts,
                       cell_entries, cover, keep, kept);
    else if (index == voxel_count)
        kept[index] = 0;
}

/* twice, as E: without and with the union test */
RSA_KERNEL rsa_split_and_reject_voxels(Params p, const Voxel *voxels,
                                       uint32_t voxel_count, uint32_t split_begin,
                                       uint32_t split_end, const Figure *figures,
                                       const uint32_t *cell_counts,
                                       const uint32_t *cell_entries,
                                       uint8_t *keep, uint32_t *kept)
{
    keep_voxels(p, voxels, voxel_count, split_begin, split_end, figures, cell_counts,
                cell_entries, 0, keep, kept);
}

RSA_KERNEL rsa_split_and_reject_voxels_covered(Params p, const Voxel *voxels,
                                               uint32_t voxel_count, uint32_t split_begin,
                                               uint32_t split_end, const Figure *figures,
                                               const uint32_t *cell_counts,
                                               const uint32_t *cell_entries,
                                               uint8_t *keep, uint32_t *kept)
{
    keep_voxels(p, voxels, voxel_count, split_begin, split_end, figures, cell_counts,
                cell_entries, 1, keep, kept);
}

RSA_KERNEL rsa_write_kept_voxels(Params p, const Voxel *voxels,
                                 uint32_t voxel_count, uint32_t split_begin,
                                 uint32_t split_end, const uint8_t *keep,
                                 const uint32_t *offsets, Voxel *out)
{
    uint32_t index = RSA_ITEM;
    if (index < voxel_count)
        rsa_write_voxels(&p, voxels, index, split_begin, split_end, keep[index], offsets[index], out);
}

/* ---- exclusive scan of 32-bit counts, in place (integer sums: any order gives the same) ----
 * rsa_scan_tiles scans each tile of RSA_SCAN_TILE words and writes the tile's total; the host
 * scans the totals the same way and rsa_scan_add adds them back. */
#define RSA_SCAN_ITEMS 4
#define RSA_SCAN_TILE (RSA_BLOCK_SIZE * RSA_SCAN_ITEMS)

RSA_KERNEL rsa_scan_tiles(uint32_t *data, uint32_t count, uint32_t *tile_totals)
{
    __shared__ uint32_t warp_totals[RSA_BLOCK_SIZE / 32];
    uint32_t first = blockIdx.x * RSA_SCAN_TILE + threadIdx.x * RSA_SCAN_ITEMS;
    uint32_t values[RSA_SCAN_ITEMS];
    uint32_t sum = 0;
    for (int i = 0; i < RSA_SCAN_ITEMS; ++i) {
        values[i] = first + i < count ? data[first + i] : 0u;
        sum += values[i];
    }
    uint32_t lane = threadIdx.x & 31u, warp = threadIdx.x >> 5;
    uint32_t inclusive = sum;
    for (uint32_t offset = 1; offset < 32; offset <<= 1) {
        uint32_t up = __shfl_up_sync(0xffffffffu, inclusive, offset);
        if (lane >= offset) inclusive += up;
    }
    if (lane == 31) warp_totals[warp] = inclusive;
    __syncthreads();
    if (warp == 0) {
        uint32_t total = lane < RSA_BLOCK_SIZE / 32 ? warp_totals[lane] : 0u;
        uint32_t scanned = total;
        for (uint32_t offset = 1; offset < 32; offset <<= 1) {
            uint32_t up = __shfl_up_sync(0xffffffffu, scanned, offset);
            if (lane >= offset) scanned += up;
        }
        if (lane < RSA_BLOCK_SIZE / 32) warp_totals[lane] = scanned - total;
    }
    __syncthreads();
    uint32_t running = warp_totals[warp] + inclusive - sum;
    for (int i = 0; i < RSA_SCAN_ITEMS; ++i) {
        if (first + i < count) data[first + i] = running;
        running += values[i];
    }
    if (threadIdx.x == RSA_BLOCK_SIZE - 1) tile_totals[blockIdx.x] = running;
}

RSA_KERNEL rsa_scan_add(uint32_t *data, uint32_t count, const uint32_t *tile_offsets)
{
    uint32_t index = RSA_ITEM;
    if (index < count) data[index] += tile_offsets[index / RSA_SCAN_TILE];
}
