/* The GPU side of both pipelines: one __global__ kernel per entry of kernels.h, each a thin
 * wrapper over its per-item body, plus the scan that the device pipeline's compactions use (the
 * one block-level kernel pair, so the CPU emulation scans in Rust instead). Launched in
 * RSA_BLOCK_SIZE-thread blocks. The host loads this file with its headers spliced in (NVRTC
 * takes a single source string). */
#include "stages.h"
#include "kernels.h"

#define RSA_ITEM (blockIdx.x * blockDim.x + threadIdx.x)

/* Every kernel is launched in RSA_BLOCK_SIZE-thread blocks: the bound keeps each thread within
 * the registers one such block may have (65536 / 512 = 128), spilling if it must, where an
 * unbounded kernel fails to launch ("too many resources requested"). Until issue 27's stage E
 * (03ece70, sm_90) ptxas held stages B and E to 64 registers, two blocks per SM, and
 * __launch_bounds__(512, 1), one block per SM, measured slower on an H100 (1000^2 cells 0.242 s
 * against 0.197 s: results/h100-device-pipeline/2026-12-13-h100-bounds). Since its windows and
 * shared parent figures the dimer's fused D + E takes 128 registers and stage E 98 (one block per
 * SM; results/kernel-resources/2026-12-24-split-and-reject-by-commit.txt), and the device
 * pipeline is 4-15% slower than 03ece70 at 1000^2 and more (results/gpu-2026-12-24).
 * RSA_MIN_BLOCKS=2 (POLYRSA_NVRTC_DEFINES, src/backend/nvrtc.rs) asks for two blocks per SM
 * again, at 64 registers and more spills, so that one binary can time both on a GPU. */
#ifdef RSA_MIN_BLOCKS
#define RSA_KERNEL extern "C" __global__ void __launch_bounds__(RSA_BLOCK_SIZE, RSA_MIN_BLOCKS)
#else
#define RSA_KERNEL extern "C" __global__ void __launch_bounds__(RSA_BLOCK_SIZE)
#endif

/* Every per-item kernel of kernels.h: thread `item` of the launch runs its body. */
#define RSA_DEFINE_KERNEL(name, arguments, ...)                                                 \
    RSA_KERNEL rsa_##name(Params params, rsa_##arguments##_args arguments_, uint32_t items)     \
    {                                                                                           \
        const Params *p = &params;                                                              \
        const rsa_##arguments##_args *a = &arguments_;                                          \
        (void)p;                                                                                \
        uint32_t item = RSA_ITEM;                                                               \
        if (item < items) { __VA_ARGS__; }                                                      \
    }
RSA_KERNEL_LIST(RSA_DEFINE_KERNEL)
#undef RSA_DEFINE_KERNEL

/* The same bodies over the packings of a batch (kernels.h, RsaBatchEntry): `count` entries, and
 * each packing's Params and arguments side by side in device memory. */
#define RSA_DEFINE_BATCH_KERNEL(name, arguments, ...)                                           \
    RSA_KERNEL rsa_batch_##name(const RsaBatchEntry *entries, const Params *params,             \
                                const rsa_##arguments##_args *arguments_, uint32_t count)       \
    {                                                                                           \
        uint32_t packing = rsa_batch_entry(entries, count, blockIdx.x);                         \
        const Params *p = &params[packing];                                                     \
        const rsa_##arguments##_args *a = &arguments_[packing];                                 \
        (void)p;                                                                                \
        uint32_t item = (blockIdx.x - entries[packing].first_block) * blockDim.x + threadIdx.x; \
        if (item < entries[packing].items) { __VA_ARGS__; }                                     \
    }
RSA_KERNEL_LIST(RSA_DEFINE_BATCH_KERNEL)
#undef RSA_DEFINE_BATCH_KERNEL

/* ---- exclusive scan of 32-bit counts, in place (integer sums: any order gives the same) ----
 * rsa_scan_tiles scans each tile of RSA_SCAN_TILE words and writes the tile's total; the host
 * scans the totals the same way and rsa_scan_add adds them back. */
#define RSA_SCAN_ITEMS 4
#define RSA_SCAN_TILE (RSA_BLOCK_SIZE * RSA_SCAN_ITEMS)

/* tile `tile` of data[..count]: the block's part of rsa_scan_tiles */
static __device__ void rsa_scan_tile(uint32_t *data, uint32_t count, uint32_t *tile_totals, uint32_t tile)
{
    __shared__ uint32_t warp_totals[RSA_BLOCK_SIZE / 32];
    uint32_t first = tile * RSA_SCAN_TILE + threadIdx.x * RSA_SCAN_ITEMS;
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
    if (threadIdx.x == RSA_BLOCK_SIZE - 1) tile_totals[tile] = running;
}

RSA_KERNEL rsa_scan_tiles(uint32_t *data, uint32_t count, uint32_t *tile_totals)
{
    rsa_scan_tile(data, count, tile_totals, blockIdx.x);
}

RSA_KERNEL rsa_scan_add(uint32_t *data, uint32_t count, const uint32_t *tile_offsets)
{
    uint32_t index = RSA_ITEM;
    if (index < count) data[index] += tile_offsets[index / RSA_SCAN_TILE];
}

/* The scans of several packings side by side in one launch each (lanes, src/kernel/lanes.rs):
 * scan k's tiles, or its items for the add, are the blocks from entries[k].first_block on, found
 * as the table's batched kernels find theirs (kernels.h, rsa_batch_entry). */
typedef struct RsaScanArgs {
    uint32_t *data;
    uint32_t count;
    uint32_t *tile_totals;
} RsaScanArgs;

RSA_KERNEL rsa_batch_scan_tiles(const RsaBatchEntry *entries, const RsaScanArgs *scans, uint32_t n)
{
    uint32_t k = rsa_batch_entry(entries, n, blockIdx.x);
    rsa_scan_tile(scans[k].data, scans[k].count, scans[k].tile_totals,
                  blockIdx.x - entries[k].first_block);
}

RSA_KERNEL rsa_batch_scan_add(const RsaBatchEntry *entries, const RsaScanArgs *scans, uint32_t n)
{
    uint32_t k = rsa_batch_entry(entries, n, blockIdx.x);
    uint32_t index = (blockIdx.x - entries[k].first_block) * blockDim.x + threadIdx.x;
    if (index < scans[k].count)
        scans[k].data[index] += scans[k].tile_totals[index / RSA_SCAN_TILE];
}
