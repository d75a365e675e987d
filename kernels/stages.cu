/* The GPU side of the thesis pipeline: one __global__ kernel per parallel stage, each a thin
 * wrapper over the per-item function in stages.h. Launched in RSA_BLOCK_SIZE-thread blocks. The
 * host loads this file with its headers spliced in (NVRTC takes a single source string). */
#include "stages.h"

extern "C" __global__ void rsa_generate(Params p, const Voxel *voxels, uint32_t voxel_count,
                                        uint64_t iteration, uint32_t count, Figure *candidates)
{
    uint32_t item = blockIdx.x * blockDim.x + threadIdx.x;
    if (item < count) rsa_generate_candidate(&p, voxels, voxel_count, iteration, item, &candidates[item]);
}

extern "C" __global__ void rsa_reject_against_existing(Params p, const Figure *figures,
                                                       const uint32_t *cell_counts,
                                                       const uint32_t *cell_entries,
                                                       uint32_t count, Figure *candidates)
{
    uint32_t item = blockIdx.x * blockDim.x + threadIdx.x;
    if (item < count) rsa_reject_candidate(&p, figures, cell_counts, cell_entries, &candidates[item]);
}

extern "C" __global__ void rsa_split_voxels(Params p, const Voxel *voxels, uint32_t voxel_count,
                                            Voxel *split)
{
    uint32_t index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index < voxel_count) rsa_split_voxel(&p, voxels, index, split);
}

extern "C" __global__ void rsa_reject_voxels(Params p, const Voxel *voxels, uint32_t voxel_count,
                                             const Figure *figures, const uint32_t *cell_counts,
                                             const uint32_t *cell_entries, uint8_t *rejected)
{
    uint32_t index = blockIdx.x * blockDim.x + threadIdx.x;
    if (index < voxel_count)
        rejected[index] = rsa_voxel_rejected(&p, &voxels[index], figures, cell_counts, cell_entries);
}
