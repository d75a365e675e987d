/* The one list of the per-item kernels. Everything that names a kernel or its arguments follows
 * from it:
 *  - the argument structs below (rsa_<arguments>_args), one per argument list;
 *  - the CUDA __global__ wrappers (stages.cu): rsa_<name>(Params p, rsa_<arguments>_args a,
 *    uint32_t items), one thread per item;
 *  - the CPU range functions (cpu.c): RSA_CPU(<name>)(const Params *p, const void *a,
 *    uint32_t first, uint32_t count), one loop index per item;
 *  - in Rust (build.rs reads this file): a typed argument struct per list, its raw C layout,
 *    and a kernel constant per kernel, loaded by name on the GPU and by symbol on the CPU.
 * So an argument is named, typed and ordered in one place; the pipeline fills the arguments by
 * name, and two kernels of one argument list differ only in their bodies.
 *
 * The format is read by build.rs as well as by the preprocessor, so keep to it: one
 * RSA_ARGUMENTS(name, fields) per argument list, fields as `type name;` with types among
 * uint8_t, uint32_t, uint64_t, Figure, Voxel and pointers to them (`const` for inputs); one
 * RSA_KERNEL_ITEM(name, arguments, body) per kernel, its body one statement over `p` (the
 * Params), `a` (the arguments) and `item` (the item's index, below the launch's item count). */
#ifndef POLYRSA_KERNELS_H
#define POLYRSA_KERNELS_H

#include "rsa.h"

#define RSA_ARGUMENT_LISTS(RSA_ARGUMENTS)                                                        \
    RSA_ARGUMENTS(initial_voxels, Voxel *voxels;)                                                \
    RSA_ARGUMENTS(generate, const Voxel *voxels; uint32_t voxel_count; uint64_t iteration;       \
                  Figure *candidates;)                                                           \
    RSA_ARGUMENTS(reject_against_existing, const Figure *figures; const uint32_t *cell_counts;   \
                  const uint32_t *cell_entries; const Figure *candidates; uint32_t *status;)     \
    RSA_ARGUMENTS(split_voxels, const Voxel *voxels; uint32_t split_begin; uint32_t split_end;   \
                  Voxel *split;)                                                                 \
    RSA_ARGUMENTS(reject_voxels, const Voxel *voxels; const Figure *figures;                     \
                  const uint32_t *cell_counts; const uint32_t *cell_entries; uint8_t *rejected;) \
    RSA_ARGUMENTS(clear_buckets, uint32_t buckets; uint32_t *bucket_start; uint32_t *bucket_fill;  \
                  uint32_t *counters;)                                                           \
    RSA_ARGUMENTS(count_buckets, const Figure *candidates; const uint32_t *status;               \
                  uint32_t bucket_bits; uint32_t *bucket_counts;)                                \
    RSA_ARGUMENTS(fill_buckets, const Figure *candidates; const uint32_t *status;                \
                  uint32_t bucket_bits; const uint32_t *bucket_start; uint32_t *bucket_fill;     \
                  uint32_t *bucket_entries;)                                                     \
    RSA_ARGUMENTS(resolve_candidates, const Figure *candidates; uint32_t *status;                \
                  const uint32_t *bucket_start; const uint32_t *bucket_entries;                  \
                  uint32_t bucket_bits; uint32_t *counters;)                                     \
    RSA_ARGUMENTS(clear_undecided, uint32_t *counters;)                                          \
    RSA_ARGUMENTS(accepted_flags, const uint32_t *status; uint32_t count; uint32_t *flags;)      \
    RSA_ARGUMENTS(place_candidates, const Figure *candidates; const uint32_t *status;            \
                  const uint32_t *rank; const uint32_t *bucket_start;                            \
                  const uint32_t *bucket_entries; uint32_t bucket_bits; uint32_t figure_count;   \
                  Figure *figures; uint32_t *attempts; const uint32_t *cell_counts;              \
                  uint32_t *cell_entries; uint32_t *counters;)                                   \
    RSA_ARGUMENTS(count_placed, const Figure *candidates; const uint32_t *status;                \
                  const uint32_t *counters; uint32_t *cell_counts;)                              \
    RSA_ARGUMENTS(decide_split, const uint32_t *rank; uint32_t count; uint32_t split_below;     \
                  uint32_t candidate_begin; uint32_t candidate_end;                              \
                  uint32_t cover_asked_placed; uint32_t cover_asked_empty;                       \
                  uint32_t cover_not_asked; uint32_t *counters;)                                 \
    RSA_ARGUMENTS(split_and_reject_voxels, const Voxel *voxels; uint32_t voxel_count;            \
                  const uint32_t *counters; const Figure *figures; const uint32_t *cell_counts;  \
                  const uint32_t *cell_entries; uint8_t *keep; uint32_t *kept;)                  \
    RSA_ARGUMENTS(write_kept_voxels, const Voxel *voxels; uint32_t voxel_count;                  \
                  uint32_t fine_voxels; uint32_t *counters; const uint8_t *keep;                 \
                  const uint32_t *offsets; Voxel *out;)

/* Stage E comes twice, without and with the union test (a cover depth above 0, rsa_voxel_gone):
 * the union test has kernels of its own so that the common case does not carry its registers.
 * In the device pipeline everything after stage C's rounds does nothing until stage C has
 * settled (rsa_stage_c_settled), and the split and the cover depth are the device's
 * (rsa_decide_split): the host waits once per iteration, at its end. The list keeps each
 * pipeline's kernels in the order an iteration launches them: the lanes of packings side by side
 * (src/kernel/lanes.rs) fall in step by issuing the kernel first in it. */
#define RSA_KERNEL_LIST(RSA_KERNEL_ITEM)                                                         \
    /* both pipelines: the voxels of a fresh packing, one per cell */                            \
    RSA_KERNEL_ITEM(initial_voxels, initial_voxels, a->voxels[item] = rsa_initial_voxel(p, item)) \
    /* ---- the thesis pipeline: A, B, D, E (C and E-squash run on the host) ---- */             \
    RSA_KERNEL_ITEM(generate, generate,                                                          \
                    rsa_generate_candidate(p, a->voxels, a->voxel_count, a->iteration, item,     \
                                           &a->candidates[item]))                                \
    RSA_KERNEL_ITEM(reject_against_existing, reject_against_existing,                            \
                    a->status[item] = rsa_reject_candidate(p, a->figures, a->cell_counts,        \
                                                           a->cell_entries,                      \
                                                           &a->candidates[item]))                \
    RSA_KERNEL_ITEM(split_voxels, split_voxels,                                                  \
                    rsa_split_voxel(p, a->voxels, item, a->split_begin, a->split_end, a->split)) \
    RSA_KERNEL_ITEM(reject_voxels, reject_voxels,                                                \
                    rsa_reject_voxel(p, a->voxels, item, a->figures, a->cell_counts,             \
                                     a->cell_entries, 0, a->rejected))                           \
    RSA_KERNEL_ITEM(reject_voxels_covered, reject_voxels,                                        \
                    rsa_reject_voxel(p, a->voxels, item, a->figures, a->cell_counts,             \
                                     a->cell_entries, p->cover_depth, a->rejected))              \
    /* ---- the device pipeline: stage C, grid insertion, the fused D + E and compaction ---- */ \
    /* over buckets + 1 items: the buckets' counts (and the 0 after the last, for the scan) and \
     * fill levels start at 0 (kernels, not memsets: packings side by side batch them), and so \
     * do stage C's counters of the undecided and of the rounds needed */                       \
    RSA_KERNEL_ITEM(clear_buckets, clear_buckets, {                                              \
        a->bucket_start[item] = 0u;                                                              \
        if (item < a->buckets) a->bucket_fill[item] = 0u;                                        \
        if (item == 0u) {                                                                        \
            a->counters[RSA_COUNTER_UNDECIDED] = 0u;                                             \
            a->counters[RSA_COUNTER_ROUNDS_MORE] = 0u;                                           \
        }                                                                                        \
    })                                                                                           \
    /* bucket_counts (zeroed) gets the number of survivors of B per bucket */                    \
    RSA_KERNEL_ITEM(count_buckets, count_buckets,                                                \
                    if (a->status[item] == RSA_CANDIDATE_UNDECIDED)                              \
                        RSA_ATOMIC_ADD(&a->bucket_counts[rsa_candidate_bucket(                   \
                                           p, &a->candidates[item], a->bucket_bits)],            \
                                       1u))                                                      \
    /* survivors into their bucket's range of bucket_entries (order inside a bucket is           \
     * immaterial) */                                                                            \
    RSA_KERNEL_ITEM(fill_buckets, fill_buckets,                                                  \
                    if (a->status[item] == RSA_CANDIDATE_UNDECIDED) {                            \
                        uint32_t bucket =                                                        \
                            rsa_candidate_bucket(p, &a->candidates[item], a->bucket_bits);       \
                        a->bucket_entries[a->bucket_start[bucket] +                              \
                                          RSA_ATOMIC_ADD(&a->bucket_fill[bucket], 1u)] = item;   \
                    })                                                                           \
    /* one item, before each round: a round after one that left candidates undecided is one    \
     * more the iteration needed (the host launches as many ahead next time) */                 \
    RSA_KERNEL_ITEM(clear_undecided, clear_undecided, {                                          \
        if (a->counters[RSA_COUNTER_UNDECIDED] != 0u) a->counters[RSA_COUNTER_ROUNDS_MORE] += 1u; \
        a->counters[RSA_COUNTER_UNDECIDED] = 0u;                                                 \
    })                                                                                           \
    /* one round; counters[RSA_COUNTER_UNDECIDED] (zeroed) counts who stays undecided */          \
    RSA_KERNEL_ITEM(resolve_candidates, resolve_candidates,                                      \
                    if (rsa_resolve_candidate(p, a->candidates, a->status, a->bucket_start,      \
                                              a->bucket_entries, a->bucket_bits, item))          \
                        RSA_ATOMIC_ADD(&a->counters[RSA_COUNTER_UNDECIDED], 1u))                  \
    /* over count + 1 items: 1 per accepted candidate, and a 0 after the last, for the scan      \
     * that ranks them */                                                                        \
    RSA_KERNEL_ITEM(accepted_flags, accepted_flags,                                              \
                    a->flags[item] =                                                             \
                        item < a->count && a->status[item] == RSA_CANDIDATE_ACCEPTED)            \
    RSA_KERNEL_ITEM(place_candidates, place_candidates,                                          \
                    if (rsa_stage_c_settled(a->counters))                                        \
                        rsa_place_candidate(p, a->candidates, a->status, a->rank,                \
                                            a->bucket_start, a->bucket_entries, a->bucket_bits,  \
                                            a->figure_count, item, a->figures, a->attempts,      \
                                            a->cell_counts, a->cell_entries,                     \
                                            &a->counters[RSA_COUNTER_ERROR]))                    \
    RSA_KERNEL_ITEM(count_placed, count_placed,                                                  \
                    if (rsa_stage_c_settled(a->counters))                                        \
                        rsa_count_placed(p, a->candidates, a->status, item, a->cell_counts))     \
    /* one item: the accepted count (the total of the scan that ranked them), then the split */ \
    RSA_KERNEL_ITEM(decide_split, decide_split,                                                  \
                    if (rsa_stage_c_settled(a->counters)) {                                      \
                        a->counters[RSA_COUNTER_ACCEPTED] = a->rank[a->count];                   \
                        rsa_decide_split(a->counters, a->split_below, a->candidate_begin,        \
                                         a->candidate_end, a->cover_asked_placed,                \
                                         a->cover_asked_empty, a->cover_not_asked);              \
                    })                                                                           \
    /* over voxel_count + 1 items: keep masks and survivor counts, and the 0 after the last      \
     * count that the scan needs; twice, as stage E, each doing its work only at the cover      \
     * depth the device chose (0, or above) */                                                   \
    RSA_KERNEL_ITEM(split_and_reject_voxels, split_and_reject_voxels,                            \
                    if (rsa_stage_c_settled(a->counters) &&                                      \
                        a->counters[RSA_COUNTER_COVER_DEPTH] == 0u) {                            \
                        if (item < a->voxel_count)                                               \
                            rsa_keep_voxel(p, a->voxels, item,                                   \
                                           a->counters[RSA_COUNTER_SPLIT_BEGIN],                 \
                                           a->counters[RSA_COUNTER_SPLIT_END], a->figures,       \
                                           a->cell_counts, a->cell_entries, 0u, a->keep,         \
                                           a->kept);                                             \
                        else a->kept[item] = 0;                                                  \
                    })                                                                           \
    RSA_KERNEL_ITEM(split_and_reject_voxels_covered, split_and_reject_voxels,                    \
                    if (rsa_stage_c_settled(a->counters) &&                                      \
                        a->counters[RSA_COUNTER_COVER_DEPTH] > 0u) {                             \
                        if (item < a->voxel_count)                                               \
                            rsa_keep_voxel(p, a->voxels, item,                                   \
                                           a->counters[RSA_COUNTER_SPLIT_BEGIN],                 \
                                           a->counters[RSA_COUNTER_SPLIT_END], a->figures,       \
                                           a->cell_counts, a->cell_entries,                      \
                                           a->counters[RSA_COUNTER_COVER_DEPTH], a->keep,        \
                                           a->kept);                                             \
                        else a->kept[item] = 0;                                                  \
                    })                                                                           \
    /* over voxel_count + 1 items, after the scan of the survivor counts (`offsets`): the        \
     * survivors into `out`, and the extra last item records how many there are */              \
    RSA_KERNEL_ITEM(write_kept_voxels, write_kept_voxels,                                        \
                    if (rsa_stage_c_settled(a->counters)) {                                      \
                        if (item < a->voxel_count)                                               \
                            rsa_write_voxels(p, a->voxels, item,                                 \
                                             a->counters[RSA_COUNTER_SPLIT_BEGIN],               \
                                             a->counters[RSA_COUNTER_SPLIT_END], a->keep[item],  \
                                             a->offsets[item], a->out);                          \
                        else rsa_record_kept(a->offsets, a->voxel_count, a->fine_voxels,          \
                                             a->counters);                                       \
                    })

/* The argument structs. Passed by value to a CUDA kernel (pointers are device addresses) and by
 * pointer to a CPU range function (host addresses). */
#define RSA_DECLARE_ARGUMENTS(name, fields) typedef struct rsa_##name##_args { fields } rsa_##name##_args;
RSA_ARGUMENT_LISTS(RSA_DECLARE_ARGUMENTS)
#undef RSA_DECLARE_ARGUMENTS

/* A batched launch: one kernel over the items of several packings at once (a series' packings
 * side by side), each with its own Params and arguments. Packing k has `items` items in the
 * blocks from `first_block` on (each packing starts a block of its own, so a block never mixes
 * two); the entries are in the order of their first blocks. The CUDA wrappers (rsa_batch_<name>,
 * stages.cu) and the CPU's (cpu.c) find a block's packing by this one search, then run the
 * kernel's per-item body unchanged. */
typedef struct RsaBatchEntry {
    uint32_t first_block;
    uint32_t items;
} RsaBatchEntry;

/* The entry whose blocks hold `block`: the last of the `count` entries that starts at or before
 * it. */
RSA_HOSTDEVICE uint32_t rsa_batch_entry(const RsaBatchEntry *entries, uint32_t count,
                                        uint32_t block)
{
    uint32_t low = 0, high = count;
    while (high - low > 1) {
        uint32_t middle = low + (high - low) / 2;
        if (entries[middle].first_block <= block) low = middle;
        else high = middle;
    }
    return low;
}

#endif
