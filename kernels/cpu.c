/* The CPU emulation of the GPU kernels: the same per-item bodies (kernels.h over stages.h),
 * compiled by the host compiler with FMA contraction off, over an index range [first, first +
 * count). Rust splits the range across threads (rayon), playing the part of the CUDA grid.
 * Arrays are passed whole (indexed by the global item), so each range function is its kernel. */
#include <math.h>
#include "stages.h"
#include "kernels.h"

/* build.rs compiles this file once per precision: rsa_cpu_* (double) and rsa_cpu32_* (single,
 * RSA_SINGLE), so both live in one binary */
#ifdef RSA_SINGLE
#define RSA_CPU(name) rsa_cpu32_##name
#else
#define RSA_CPU(name) rsa_cpu_##name
#endif

/* Every per-item kernel of kernels.h over the items [first, first + count). The arguments are
 * copied first: the body's writes then cannot alias them. */
#define RSA_DEFINE_RANGE(name, arguments, ...)                                                  \
    void RSA_CPU(name)(const Params *p, const void *arguments_, uint32_t first, uint32_t count) \
    {                                                                                           \
        const rsa_##arguments##_args copy = *(const rsa_##arguments##_args *)arguments_;        \
        const rsa_##arguments##_args *a = &copy;                                                \
        (void)p;                                                                                \
        for (uint32_t item = first; item < first + count; ++item) { __VA_ARGS__; }              \
    }
RSA_KERNEL_LIST(RSA_DEFINE_RANGE)
#undef RSA_DEFINE_RANGE

/* Every kernel over the blocks [first_block, first_block + blocks) of a batched launch
 * (kernels.h, RsaBatchEntry), each block of RSA_BLOCK_SIZE items as the GPU's wrapper
 * (stages.cu, rsa_batch_<name>) runs it: the same search for the block's packing, that
 * packing's Params and arguments. */
#define RSA_DEFINE_BATCH_RANGE(name, arguments, ...)                                            \
    void RSA_CPU(batch_##name)(const RsaBatchEntry *entries, const Params *params,              \
                               const void *arguments_, uint32_t count, uint32_t first_block,    \
                               uint32_t blocks)                                                 \
    {                                                                                           \
        const rsa_##arguments##_args *all = (const rsa_##arguments##_args *)arguments_;         \
        for (uint32_t block = first_block; block < first_block + blocks; ++block) {             \
            uint32_t packing = rsa_batch_entry(entries, count, block);                          \
            const Params *p = &params[packing];                                                 \
            const rsa_##arguments##_args copy = all[packing];                                   \
            const rsa_##arguments##_args *a = &copy;                                            \
            (void)p;                                                                            \
            uint32_t first = (block - entries[packing].first_block) * RSA_BLOCK_SIZE;           \
            for (uint32_t item = first; item < first + RSA_BLOCK_SIZE &&                        \
                                        item < entries[packing].items;                          \
                 ++item) {                                                                      \
                __VA_ARGS__;                                                                    \
            }                                                                                   \
        }                                                                                       \
    }
RSA_KERNEL_LIST(RSA_DEFINE_BATCH_RANGE)
#undef RSA_DEFINE_BATCH_RANGE

/* The sizes of the argument structs in kernels.h's order (at most `capacity` of them written),
 * and how many there are: for the test that the Rust mirrors build.rs makes of them have the
 * same layout. */
uint32_t RSA_CPU(argument_sizes)(uint32_t *sizes, uint32_t capacity)
{
    uint32_t n = 0;
#define RSA_ARGUMENT_SIZE(name, fields)                                                          \
    if (n < capacity) sizes[n] = (uint32_t)sizeof(rsa_##name##_args);                            \
    ++n;
    RSA_ARGUMENT_LISTS(RSA_ARGUMENT_SIZE)
#undef RSA_ARGUMENT_SIZE
    return n;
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

/* Voxels one split makes of one (8, or 4 when the angle is never split). */
uint32_t RSA_CPU(children)(const Params *p) { return rsa_children(p); }

/* The voxel as a box of the fine size, whatever Params.fine_voxels says (the single-voxel entry
 * points below are given one voxel, not the array whose first fine_voxels are fine). */
static VoxelBox fine_box(const Params *p, const Voxel *voxel)
{
    VoxelBox box = rsa_voxel_box(p, voxel, 0);
    box.side = p->voxel_side;
    box.angle_width = p->voxel_angle;
    return box;
}

/* Is the voxel (of the fine size) blocked by this one figure? (the E test without the grid) */
int RSA_CPU(voxel_blocked_by)(const Params *p, const Voxel *voxel, const Figure *figure)
{
    VoxelDisks disks;
    VoxelBox box = fine_box(p, voxel);
    rsa_voxel_disks(p, &box, &disks);
    real fx, fy;
    return rsa_figure_near_voxel(p, &box, figure, &fx, &fy) &&
           rsa_voxel_blocked_by(p, &disks, fx, fy, figure);
}

/* Does stage B reject the figure for the box's walls (a wall boundary; 0 for the others)? */
int RSA_CPU(outside_wall)(const Params *p, const Figure *figure)
{
    return rsa_outside_wall(p, figure);
}

/* Does the wall remove the voxel (of the fine size), as stage E does? */
int RSA_CPU(voxel_outside_wall)(const Params *p, const Voxel *voxel)
{
    VoxelBox box = fine_box(p, voxel);
    return rsa_box_outside_wall(p, &box);
}

/* Does the certificate of stage E's union test remove the voxel (of the fine size)? */
int RSA_CPU(voxel_union_blocked)(const Params *p, const Voxel *voxel, const Figure *figures,
                                 const uint32_t *cell_counts, const uint32_t *cell_entries)
{
    VoxelBox box = fine_box(p, voxel);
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
